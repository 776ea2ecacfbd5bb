"""Predicates and signals of your own: plugin files, plugin modules and installed entry points.

A plugin is a Python file or an importable module that makes a `Registry` at module level and
decorates its functions::

    import stlkit

    REGISTRY = stlkit.Registry()

    @REGISTRY.predicate("vehicle", "vehicle", "number")
    def ttc_at_least(ctx, a, b, t_min): ...

    @REGISTRY.signal("m/s")
    def closing_speed(ctx, v): ...

`load_plugins(specs, base)` imports each plugin, collects every `Registry` instance defined at
module level in it, and merges them into a copy of `base` (the traffic `stlkit.traffic.predicates.REGISTRY`
for `stlkit check --plugin`); `base` itself is left as it was. Installed packages add theirs
through the entry-point group `stlkit.traffic.predicates`, whose entries name a Registry
(`"mypkg.rules:REGISTRY"`) or a module (`"mypkg.rules"`).

Every problem is a `PluginError` that names the plugin's file (or module, or entry point) and,
where the plugin itself failed, the line: a missing file, a name that is neither a `.py` file nor
an importable module, an exception while importing the plugin (its type, message and the
plugin's own line that led to it; no traceback), a plugin without a Registry, and a name
registered twice, by two plugins or by a plugin and the built-ins.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib
import importlib.util
import os
import re
import sys
import traceback
import types
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Iterable, Sequence

from stlkit.errors import StlError
from stlkit.lang.registry import Registry

__all__ = ["GROUP", "PluginError", "load_plugins"]

#: The entry-point group installed packages register their Registry (or module) under.
GROUP = "stlkit.traffic.predicates"

_MAKE_ONE = ("a plugin makes its own registry at module level, `REGISTRY = stlkit.Registry()`, and "
             "decorates its functions with @REGISTRY.predicate(...) or @REGISTRY.signal(...)")


class PluginError(StlError):
    """A plugin cannot be found, fails to import, defines no Registry or registers a name twice."""

    #: the exception the plugin raised, when it raised one (kept for debugging; never printed)
    original: BaseException | None = None


@dataclass
class _Plugin:
    """Where a plugin comes from, for messages: `label` names it, `file` is its source file,
    `roots` are the files or folders whose frames belong to it in a traceback."""

    label: str
    file: str | None = None  # as displayed
    path: Path | None = None  # resolved, for reading its text and matching traceback frames
    roots: tuple[Path, ...] = ()
    me: str = ""  # how its own messages, which start with its file, call it

    def __post_init__(self) -> None:
        self.me = self.me or self.label


def load_plugins(specs: Sequence[str], base: Registry, *, entry_points: bool = True) -> Registry:
    """`base` and the predicates and signals of every plugin, as a new registry.

    Each spec is a path to a `.py` file or the name of an importable module (a file is imported
    under a private module name, with its folder on `sys.path` only while it is imported, so it
    may import the modules beside it). With `entry_points`, the installed packages' entry points
    of the group `stlkit.traffic.predicates` are loaded too, after the specs. The same plugin named twice
    is loaded once.
    """
    merged = base.merged(Registry())
    origin = {name: _BUILT_IN for name in (*base.predicates, *base.signals)}
    seen: set[Any] = set()
    for spec in specs:
        module, plugin = _import_spec(spec, base)
        key = plugin.path or module.__name__
        if key in seen:
            continue
        seen.add(key)
        merged = _merge(merged, _registries_of(module, plugin, base), plugin, origin)
    if entry_points:
        for ep in _entry_points():
            registries, plugin = _load_entry_point(ep, base)
            merged = _merge(merged, registries, plugin, origin)
    return merged


# --------------------------------------------------------------------------- finding and importing


def _import_spec(spec: str, base: Registry) -> tuple[types.ModuleType, _Plugin]:
    spec = str(spec)
    path = Path(spec).expanduser()
    if path.is_dir():
        found = sorted(p.name for p in path.glob("*.py"))[:5]
        hint = f"; its Python files are {', '.join(found)}" if found else ""
        raise PluginError(f"plugin {spec!r} is a folder: a plugin is a .py file or an importable module "
                          f"name{hint}", file=spec)
    if path.is_file():
        if path.suffix != ".py":
            raise PluginError(f"plugin {path.name!r} is not a Python file (.py){_not_python_hint(path)}",
                              file=spec)
        return _import_file(spec, path, base)
    if path.suffix == ".py" or "/" in spec or os.sep in spec or spec.startswith((".", "~")):
        raise PluginError(f"plugin file not found{_file_hint(path)}", file=spec)
    if not all(part.isidentifier() for part in spec.split(".")):
        raise PluginError(f"plugin {spec!r} is neither a .py file nor an importable module name"
                          f"{_file_hint(path)}", file=spec)
    return _import_module(spec, base)


def _not_python_hint(path: Path) -> str:
    rule = "; a rule file goes to --rules, not --plugin" if path.suffix == ".stl" else ""
    close = _close_py(path.parent, path.stem)
    return rule + (f"; did you mean {_shown(path.parent / close[0])!r}?" if close else "")


def _file_hint(path: Path) -> str:
    """'; did you mean ...?' for a plugin file that is not there."""
    if path.suffix != ".py" and path.with_name(path.name + ".py").is_file():
        return f"; did you mean {_shown(path.with_name(path.name + '.py'))!r}?"
    if not path.parent.is_dir():
        return f" (there is no folder {_shown(path.parent)!r})"
    close = _close_py(path.parent, path.stem)
    return f"; did you mean {_shown(path.parent / close[0])!r}?" if close else ""


def _close_py(folder: Path, stem: str) -> list[str]:
    """The .py files of `folder` whose name is close to `stem`, best first."""
    try:
        files = {p.stem: p.name for p in folder.glob("*.py")}
    except OSError:
        return []
    close = difflib.get_close_matches(stem, list(files), n=1, cutoff=0.6)
    close += sorted(s for s in files if stem and (s.startswith(stem) or stem.startswith(s)) and s not in close)
    return [files[s] for s in close]


def _shown(path: Path) -> str:
    return str(path) if str(path) != "." else path.name


def _module_name(path: Path) -> str:
    stem = re.sub(r"\W", "_", path.stem)
    return f"_stlkit_plugin_{stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:10]}"


def _import_file(spec: str, path: Path, base: Registry) -> tuple[types.ModuleType, _Plugin]:
    resolved = path.resolve()
    plugin = _Plugin(f"plugin {spec}", spec, resolved, (resolved,), me="the plugin")
    name = _module_name(resolved)
    module_spec = importlib.util.spec_from_file_location(name, resolved)
    if module_spec is None or module_spec.loader is None:
        raise PluginError("cannot import the plugin file", file=spec)
    module = importlib.util.module_from_spec(module_spec)
    folder = str(resolved.parent)
    added = folder not in sys.path
    if added:
        sys.path.insert(0, folder)  # as `python plugin.py` would: the plugin may import its neighbours
    sys.modules[name] = module  # dataclasses, pickling and the like look a module up by its name
    try:
        _guarded(lambda: module_spec.loader.exec_module(module), plugin, base)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    finally:
        if added:
            try:
                sys.path.remove(folder)
            except ValueError:
                pass
    return module, plugin


def _import_module(name: str, base: Registry) -> tuple[types.ModuleType, _Plugin]:
    plugin = _Plugin(f"plugin module {name}")
    try:
        found = _guarded(lambda: importlib.util.find_spec(name), plugin, base, missing=name)
    except ModuleNotFoundError:
        found = None
    if found is None:
        raise PluginError(f"plugin {name!r} is neither a .py file nor an importable module"
                          f"{_module_hint(name)}", file=name)
    _locate(plugin, found)
    module = _guarded(lambda: importlib.import_module(name), plugin, base)
    return module, plugin


def _module_hint(name: str) -> str:
    parts = name.split(".")
    folder, stem = Path(*parts[:-1]) if len(parts) > 1 else Path("."), parts[-1]
    if (folder / f"{stem}.py").is_file():  # `examples.ttc_plugin` for examples/ttc_plugin.py
        return f"; did you mean the file {str(folder / f'{stem}.py')!r}?"
    close = _close_py(folder, stem) if folder.is_dir() else []
    if not close and len(parts) == 1:  # `ttc_plugin` for examples/ttc_plugin.py
        close = [str(p) for p in sorted(Path(".").glob(f"*/{stem}.py"))[:1]]
    if close:
        return f"; did you mean the file {str(folder / close[0]) if len(parts) > 1 else close[0]!r}?"
    top = name.split(".")[0]
    try:
        import pkgutil

        modules = {m.name for m in pkgutil.iter_modules()}
    except Exception:  # a broken path entry must not hide the real error
        modules = set()
    close = difflib.get_close_matches(top, modules, n=1, cutoff=0.8)
    if close:
        return f"; did you mean the module {close[0]!r}?"
    return " (a module must be installed or on the Python path; a file is named by its path, e.g. ./plugin.py)"


def _locate(plugin: _Plugin, found) -> None:
    """Fill in a module plugin's file and the roots of its traceback frames from its spec."""
    if found is None or not found.origin or not os.path.isfile(found.origin):
        return
    origin = Path(found.origin).resolve()
    plugin.file, plugin.path = found.origin, origin
    plugin.roots = tuple(Path(p).resolve() for p in (found.submodule_search_locations or ())) or (origin,)


def _guarded(run, plugin: _Plugin, base: Registry, missing: str | None = None):
    """run(), with an exception of the plugin turned into a PluginError at the plugin's line; and
    with names the plugin put into `base` itself taken out again, and reported."""
    before = (dict(base.predicates), dict(base.signals))
    changed: list[str] = []
    try:
        result = run()
    except ModuleNotFoundError as err:
        if missing is not None and err.name is not None and (missing == err.name
                                                             or missing.startswith(err.name + ".")):
            raise  # the module itself is not there: the caller says so
        raise _raised(err, plugin) from None
    except (Exception, SystemExit) as err:
        raise _raised(err, plugin) from None
    finally:
        for table, old in zip((base.predicates, base.signals), before):
            touched = [n for n in {**table, **old} if table.get(n) is not old.get(n)]
            if touched:
                table.clear()
                table.update(old)
                changed += touched
    if changed:
        raise PluginError(f"{plugin.me} registers {', '.join(map(repr, changed))} into the built-in registry "
                          f"itself, which is left as it was; {_MAKE_ONE}", file=plugin.file)
    return result


def _raised(err: BaseException, plugin: _Plugin) -> PluginError:
    """The PluginError for an exception raised while importing a plugin: its type and message at
    the plugin's own line that led to it (the innermost frame in the plugin's files)."""
    what = type(err).__name__
    if isinstance(err, SyntaxError) and err.filename and _belongs(err.filename, plugin):
        file = plugin.file if plugin.path == Path(err.filename).resolve() else err.filename
        kind = "" if what == "SyntaxError" else f" ({what})"
        out = PluginError(f"{plugin.me} has a syntax error{kind}: {err.msg}", file=file, line=err.lineno,
                          column=err.offset, text=_text(err.filename))
        out.original = err
        return out
    message = str(err) if not isinstance(err, StlError) else err.message
    frames = traceback.extract_tb(err.__traceback__)
    mine = [f for f in frames if _belongs(f.filename, plugin)]
    deepest = next((f for f in reversed(frames) if not _is_machinery(f.filename)), None)
    line = column = None
    file, text, where = plugin.file, None, ""
    if mine:
        frame = mine[-1]
        line = frame.lineno
        column = frame.colno + 1 if getattr(frame, "colno", None) is not None else None
        file = plugin.file if plugin.path == Path(frame.filename).resolve() else frame.filename
        text = _text(frame.filename)
        if deepest is not None and deepest is not frame:
            where = f" (raised in {Path(deepest.filename).name}:{deepest.lineno}, in {deepest.name})"
    elif deepest is not None:
        where = f" (raised in {deepest.filename}:{deepest.lineno}, in {deepest.name})"
    out = PluginError(f"{plugin.me} raised {what} while it was imported: {message}{where}",
                      file=file, line=line, column=column, text=text)
    out.original = err
    return out


def _belongs(filename: str, plugin: _Plugin) -> bool:
    if not plugin.roots or filename.startswith("<"):
        return False
    try:
        path = Path(filename).resolve()
    except (OSError, ValueError):
        return False
    return any(path == root or root in path.parents for root in plugin.roots)


def _is_machinery(filename: str) -> bool:
    """Frames of the import system and of this module, which say nothing about the plugin."""
    return (filename.startswith("<") or filename == __file__
            or f"{os.sep}importlib{os.sep}" in filename)


def _text(filename: str) -> str | None:
    try:
        return Path(filename).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


# --------------------------------------------------------------------------- entry points


def _entry_points() -> Iterable:
    return entry_points(group=GROUP)


def _load_entry_point(ep, base: Registry) -> tuple[list[Registry], _Plugin]:
    dist = getattr(getattr(ep, "dist", None), "name", None)
    of = f" of {dist}" if dist else ""
    plugin = _Plugin(f"entry point {ep.name!r} = {ep.value!r}{of} (group {GROUP})", file=ep.module)
    try:
        found = importlib.util.find_spec(ep.module)
    except Exception:  # a parent package that fails to import: reported when it is imported below
        found = None
    _locate(plugin, found)
    try:
        module = _guarded(lambda: importlib.import_module(ep.module), plugin, base, missing=ep.module)
    except ModuleNotFoundError as err:
        raise PluginError(f"{plugin.label}: its module {ep.module!r} cannot be imported ({err}); is the "
                          f"package{(' ' + dist) if dist else ''} installed in this environment?",
                          file=ep.module) from None
    obj: Any = module
    for part in (ep.attr or "").split(".") if ep.attr else ():
        if not hasattr(obj, part):
            names = [n for n, v in vars(module).items() if isinstance(v, Registry)]
            hint = f"; did you mean {names[0]!r}?" if len(names) == 1 else ""
            raise PluginError(f"{plugin.label}: module {ep.module!r} has no attribute {ep.attr!r}{hint}",
                              file=plugin.file)
        obj = getattr(obj, part)
    if isinstance(obj, Registry):
        return [obj], plugin
    if isinstance(obj, types.ModuleType):
        return _registries_of(obj, plugin, base), plugin
    raise PluginError(f"{plugin.label} names a {type(obj).__name__}, not a Registry or a module", file=plugin.file)


# --------------------------------------------------------------------------- merging


_BUILT_IN = "built-in"


def _registries_of(module: types.ModuleType, plugin: _Plugin, base: Registry) -> list[Registry]:
    """Every Registry instance at the module's top level, each once, in definition order; the base
    registry, which a plugin may import for its helpers, is not one of them."""
    out: list[Registry] = []
    for value in vars(module).values():
        if isinstance(value, Registry) and value is not base and all(value is not r for r in out):
            out.append(value)
    if not out:
        raise PluginError(f"{plugin.me} defines no Registry; {_MAKE_ONE}", file=plugin.file)
    return out


def _merge(merged: Registry, registries: list[Registry], plugin: _Plugin, origin: dict[str, str]) -> Registry:
    """`merged` and the registries of one plugin; `origin` says who registered each name so far."""
    for registry in registries:
        new = Registry(closed=registry.closed)
        for table, kind in ((registry.predicates, "predicate"), (registry.signals, "signal")):
            for name, spec in table.items():
                old = merged.predicates.get(name) or merged.signals.get(name)
                if old is spec:
                    continue  # the same registration, reached twice (a plugin imports another's Registry)
                if old is not None:
                    raise _clash(name, kind, spec, old, plugin, origin[name], merged)
                (new.predicates if kind == "predicate" else new.signals)[name] = spec
        merged = merged.merged(new)
        origin.update({name: plugin.label for name in (*new.predicates, *new.signals)})
    return merged


def _clash(name: str, kind: str, spec, old, plugin: _Plugin, first: str, merged: Registry) -> PluginError:
    was = "predicate" if name in merged.predicates else "signal"
    already = f"a built-in {was}" if first == _BUILT_IN else f"already a {was} of {first}"
    message = f"{plugin.me} registers the {kind} {name!r}, but {name!r} is {already}; rename one of them"
    line = text = None
    code = getattr(getattr(spec, "fn", None), "__code__", None)
    if code is not None and plugin.path is not None and _belongs(code.co_filename, plugin):
        line, text = code.co_firstlineno, _text(code.co_filename)
    return PluginError(message, file=plugin.file, line=line, text=text)
