"""Rule files as a whole: params, defs, rules and rule books, with includes resolved.

`load_rules(path)` reads a file (or every `.stl` file of a folder, or several of either), follows
`include`s relative to the including file, and checks every declaration before anything is
evaluated, reporting every error of every file at once, in file order. The result, a `RuleSet`,
remembers the registry it was checked against and compiles any of its rules for a given dt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from stlkit.errors import RuleBookError, StlError, StlNameError, StlTypeError
from stlkit.lang import syntax as s
from stlkit.lang.compile import Evaluator, compile_formula
from stlkit.lang.parser import parse_declarations
from stlkit.lang.registry import Registry
from stlkit.lang.semantics import Names, check_recursion, def_errors, formula_errors, raise_all, suggest

__all__ = ["RuleBook", "RuleSet", "judged_body", "load_rules"]


@dataclass(frozen=True)
class RuleBook:
    """Rules in priority order: `ranks[0]` holds the most important rule(s); rules in one rank are equal."""

    name: str
    ranks: tuple[tuple[str, ...], ...]
    span: s.Span | None = field(default=None, compare=False, repr=False)  # where it was declared

    @property
    def rules(self) -> tuple[str, ...]:
        return tuple(r for rank in self.ranks for r in rank)

    def __str__(self) -> str:
        return s.unparse_decl(s.RuleBookDecl(self.name, self.ranks))


@dataclass
class RuleSet:
    params: dict[str, s.Param] = field(default_factory=dict)
    defs: dict[str, s.Def] = field(default_factory=dict)
    rules: dict[str, s.Rule] = field(default_factory=dict)
    rulebooks: dict[str, RuleBook] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)  # as given, in the order read
    resolved: set[Path] = field(default_factory=set, repr=False)  # the same files, to read each once
    origin: dict[str, str] = field(default_factory=dict)  # declaration name -> file it came from
    groups: list[list[str]] = field(default_factory=list)  # per path loaded: its rules and rule books
    registry: Registry = field(default_factory=Registry)  # what the rules were checked against

    def param_values(self, overrides: Mapping[str, float] | None = None) -> dict[str, float]:
        """Every param's value in SI units; overrides are SI values too."""
        values = {name: p.si for name, p in self.params.items()}
        for name, value in (overrides or {}).items():
            if name not in values:
                raise StlNameError(f"unknown param {name!r}{suggest(name, values)}")
            values[name] = float(value)
        return values

    def names(self, registry: Registry, overrides: Mapping[str, float] | None = None,
              signals: Iterable[str] | None = None) -> Names:
        return Names(registry, {**registry.default_params(), **self.param_values(overrides)}, self.defs, signals,
                     {name: p.unit for name, p in self.params.items()})

    def check(self, registry: Registry, signals: Iterable[str] | None = None) -> None:
        """Check every def and rule against `registry` and the input's own `signals`, when known.

        Raises every error of every file together, in file order, each located in its file.
        """
        names = self.names(registry, signals=signals)
        errors = []
        for d in self.defs.values():
            errors += self._locate(_shallow(d, lambda: def_errors(d, names)), d.name)
        for r in self.rules.values():
            errors += self._locate(_shallow(r, lambda: formula_errors(r.body, names)), r.name)
        order = {f: i for i, f in enumerate(self.files)}
        errors.sort(key=lambda e: (order.get(e.file, len(order)), e.line or 0, e.column or 0))
        raise_all(errors)
        self._located(lambda: check_recursion(names), next(iter(self.defs), ""))
        self.registry = registry

    def _locate(self, errors: list[StlError], name: str) -> list[StlError]:
        file = self.origin.get(name)
        text = _read(file) if file else None
        return [e.located(file=file, text=text) for e in errors]

    def default_rules(self) -> list[str]:
        """The rules checked when none is named: for each path loaded, the rules of its first rule
        book when it declares one, else all of its rules."""
        out: list[str] = []
        for group in self.groups:
            books = [n for n in group if n in self.rulebooks]
            mine = list(self.rulebooks[books[0]].rules) if books else [n for n in group if n in self.rules]
            out += [r for r in mine if r not in out]
        return out

    def _located(self, run, name: str) -> None:
        try:
            run()
        except StlError as err:
            file = self.origin.get(name)
            raise err.located(file=file, text=_read(file) if file else None) from None

    def compile(self, rule: str, dt: float, registry: Registry | None = None,
                overrides: Mapping[str, float] | None = None, part: s.Formula | None = None,
                end: str = "observed") -> Evaluator:
        """The evaluator of a rule's formula (or of `part` of it) for traces sampled every dt seconds,
        with the registry the rules were checked against unless told otherwise."""
        registry = registry or self.registry
        if rule not in self.rules:
            raise StlNameError(f"unknown rule {rule!r} (the rules are {', '.join(self.rules) or 'none'})"
                               f"{suggest(rule, self.rules)}")
        names = self.names(registry, overrides)
        body = self.rules[rule].body if part is None else part
        result: list[Evaluator] = []
        self._located(lambda: result.append(compile_formula(body, dt, registry=registry, params=names.params,
                                                            defs=self.defs, check=False, end=end)), rule)
        return result[0]

    def rulebook(self, name: str | None = None) -> RuleBook:
        if name is None:
            if not self.rulebooks:
                raise RuleBookError("the rule files declare no rule book")
            return next(iter(self.rulebooks.values()))
        if name not in self.rulebooks:
            raise RuleBookError(f"unknown rule book {name!r}{suggest(name, self.rulebooks)}")
        return self.rulebooks[name]

    def unparse(self) -> str:
        """The normalised text of every declaration, includes resolved."""
        decls = list(self.params.values()) + list(self.defs.values()) + list(self.rules.values())
        text = [s.unparse_decl(d) for d in decls] + [str(b) for b in self.rulebooks.values()]
        return "\n".join(text) + "\n"


def _shallow(decl, check) -> list[StlError]:
    """The errors `check` finds in a declaration, or one error when it nests too deeply for Python
    to walk (hundreds of operators inside each other)."""
    try:
        return check()
    except RecursionError:
        span = decl.span
        return [StlTypeError(f"{decl.name} nests too deeply to be checked; split it into defs",
                             line=span and span.line, column=span and span.column)]


def judged_body(f: s.Formula) -> s.Formula:
    """What a rule is judged by at every sample: the body of G(body); any other rule as it is
    (judged at its first sample)."""
    return f.child if isinstance(f, s.Always) and f.lo == 0 and f.hi == math.inf else f


def _read(path: str) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError:
        return ""


MAX_RULE_FILE = 8 * 2**20  # [bytes] rule files are text written by people; anything larger is not one


def _load_file(given: Path, rs: RuleSet, stack: tuple[Path, ...]) -> None:
    """Read one file into `rs`; errors name it as it was given (includes: relative to their file)."""
    path = given.resolve()
    display = str(given)
    if path in stack:
        chain = " -> ".join(p.name for p in stack + (path,))
        raise StlNameError(f"include cycle: {chain}", file=display)
    if path in rs.resolved:
        return  # already included through another file
    try:
        if path.is_file() and path.stat().st_size > MAX_RULE_FILE:
            raise StlNameError(f"a rule file holds at most {MAX_RULE_FILE // 2**20} MiB of text; this one is "
                               f"{path.stat().st_size / 2**20:.0f} MiB", file=display)
        if not path.is_file() and path.exists():
            raise StlNameError("not a rule file (a folder or a device?)", file=display)
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is no part of the text
    except FileNotFoundError:
        raise StlNameError("rule file not found", file=display) from None
    except (OSError, UnicodeDecodeError) as err:
        raise StlNameError(f"cannot read rule file: {err}", file=display) from None
    rs.files.append(display)
    rs.resolved.add(path)
    for decl in parse_declarations(text, file=display):
        def fail(message: str, node=decl, cls=StlNameError) -> StlError:
            span = node.span
            return cls(message, file=display, line=span and span.line, column=span and span.column, text=text)

        match decl:
            case s.Include(target):
                try:
                    _load_file(given.parent / target, rs, stack + (path,))
                except StlError as err:
                    if err.line is not None:  # an error inside the included file, located there
                        raise
                    raise fail(f"include {target!r}: {err.message}", cls=type(err)) from None
                continue
            case s.Param(name, value):
                table = rs.params
                if not math.isfinite(value):
                    raise fail(f"param {name} must be a finite number")
            case s.Def(name):
                table = rs.defs
            case s.Rule(name):
                table = rs.rules
            case s.RuleBookDecl(name):
                table = rs.rulebooks
                decl = _rulebook(decl, fail)
        if name in rs.params or name in rs.defs or name in rs.rules or name in rs.rulebooks:
            where = rs.origin.get(name, display)
            raise fail(f"{name!r} is declared twice (first in {Path(where).name})")
        table[name] = decl
        rs.origin[name] = display


def _rulebook(decl: s.RuleBookDecl, fail) -> RuleBook:
    seen: dict[str, int] = {}
    for i, rank in enumerate(decl.ranks):
        for rule in rank:
            if rule in seen:
                how = "twice in one rank" if seen[rule] == i else f"at rank {seen[rule] + 1} and at rank {i + 1}"
                raise fail(f"rule book {decl.name} has a cycle: {rule} appears {how}, so it would rank "
                           "above itself", cls=RuleBookError)
            seen[rule] = i
    return RuleBook(decl.name, decl.ranks, decl.span)


def _check_rulebooks(rs: RuleSet) -> None:
    for book in rs.rulebooks.values():
        for rule in book.rules:
            if rule not in rs.rules:
                file = rs.origin[book.name]
                span = book.span
                raise RuleBookError(f"rule book {book.name} names unknown rule {rule!r}"
                                    f"{suggest(rule, rs.rules)}", file=file, line=span and span.line,
                                    column=span and span.column, text=_read(file))


def load_rules(paths: str | Path | Sequence[str | Path], registry: Registry | None = None,
               signals: Iterable[str] | None = None) -> RuleSet:
    """Read and check a rule file, a folder of them, or several of either, against `registry`
    (the bare core language by default: no predicates, any signal name).

    `signals` names the input's own columns, which rules may read as signals too. The traffic
    world's `stlkit.traffic.rulefiles.load_rules` reads the built-in rules with the traffic
    predicates.
    """
    paths = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
    rs = RuleSet()
    for path in paths:
        before = set(rs.origin)
        if path.is_dir():
            files = sorted(path.glob("*.stl"))
            if not files:
                raise StlNameError("the folder holds no .stl rule files", file=str(path))
            for f in files:
                _load_file(f, rs, ())
        else:
            _load_file(path, rs, ())
        rs.groups.append([n for n in rs.origin if n not in before])
    _check_rulebooks(rs)
    rs.check(registry if registry is not None else Registry(), signals)
    return rs
