"""The `stlkit` command: a group of subcommands, one module each.

The commands of the language and the traffic world are in `stlkit.commands`; the layers above
(the planner's `simulate`, learning's `train`, `experiment`, `demo`) register theirs in the
entry-point group `stlkit.commands`, so the CLI finds them without importing those layers. A
command module defines HELP, add_arguments(parser) and run(args), and may name the install extra
it needs (EXTRA) and the modules that extra brings (REQUIRES): without them the command says
what to install. Command modules import only the standard library at top level (heavy imports
happen inside `run`), so `stlkit --help` answers at once. Every input error becomes one line on
stderr and exit status 2; a violated rule is exit status 1.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import warnings

from stlkit.errors import StlError, UsageError

#: The commands of stlkit.commands; the others come from the entry-point group GROUP.
COMMANDS = ("parse", "eval", "check", "generate", "convert")
GROUP = "stlkit.commands"


def _available() -> list[tuple[str, object]]:
    from importlib.metadata import entry_points

    found = [(name, importlib.import_module(f"stlkit.commands.{name}")) for name in COMMANDS]
    for ep in sorted(entry_points(group=GROUP), key=lambda ep: ep.name):
        if ep.name not in COMMANDS:
            found.append((ep.name, ep.load()))
    return found


def _missing(module) -> str | None:
    """What to install for a command whose extra is missing, or None when it is all there."""
    absent = [name for name in getattr(module, "REQUIRES", ()) if importlib.util.find_spec(name) is None]
    if not absent:
        return None
    extra = getattr(module, "EXTRA", None)
    how = f"pip install 'stlkit[{extra}]'" if extra else f"pip install {' '.join(absent)}"
    verb = "is" if len(absent) == 1 else "are"
    return f"this command needs {' and '.join(absent)}, which {verb} not installed: {how}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stlkit", description="Signal temporal logic for traffic rules: check recordings, plan, learn.")
    parser.add_argument("--version", action="version", version=f"stlkit {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in _available():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run, _module=module)
    return parser


def _version() -> str:
    from stlkit import __version__

    return __version__


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    # Rule files nest formulas as deep as their authors write them; Python 3.11 keeps deep Python
    # recursion off the C stack, so a higher limit is safe, and what still exceeds it is an error.
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 20000))
    warnings.showwarning = lambda message, *_: print(f"stlkit {args.command}: warning: {message}", file=sys.stderr)
    try:
        missing = _missing(args._module)
        if missing:
            raise UsageError(missing)
        return int(args._run(args) or 0)
    except StlError as err:
        print(f"stlkit {args.command}: error: {err}", file=sys.stderr)
        return 2
    except RecursionError:
        print(f"stlkit {args.command}: error: the input nests too deeply to be read (a formula with many "
              "thousands of operators inside each other?)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"stlkit {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
