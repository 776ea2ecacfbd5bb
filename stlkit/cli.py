"""The `stlkit` command: a group of subcommands, one module each in `stlkit.commands`.

Command modules import only the standard library at top level (heavy imports happen inside
`run`), so `stlkit --help` answers at once. Every input error becomes one line on stderr and
exit status 2; a violated rule is exit status 1.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from stlkit.errors import StlError

#: subcommand name -> module in stlkit.commands; each defines HELP, add_arguments(parser), run(args).
COMMANDS = ("parse", "eval", "check", "generate", "simulate", "train", "experiment", "demo")


def _available() -> list[tuple[str, object]]:
    found = []
    for name in COMMANDS:
        try:
            found.append((name, importlib.import_module(f"stlkit.commands.{name}")))
        except ModuleNotFoundError as err:
            if err.name != f"stlkit.commands.{name}":
                raise
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stlkit", description="Signal temporal logic for traffic rules: check recordings, plan, learn.")
    parser.add_argument("--version", action="version", version=f"stlkit {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in _available():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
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
    try:
        return int(args._run(args) or 0)
    except StlError as err:
        print(f"stlkit {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"stlkit {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
