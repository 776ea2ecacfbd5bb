"""Semantic checks of formulas before any evaluation: every name resolves, every call fits.

Each mistake has its own error class and message, positioned at the node that made it:
unknown signal or predicate (with a suggestion), wrong number or kind of arguments, unbound or
shadowed variables, `ego` quantified, malformed intervals, recursive defs. Bounds that are not a
whole number of samples can only be found once dt is known, so the compiler reports those.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Iterable, Mapping

from stlkit import syntax as s
from stlkit.errors import StlError, StlNameError, StlTypeError
from stlkit.registry import NUMBER, VEHICLE, Registry

EGO = "ego"


def suggest(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _at(node, message: str, cls: type[StlError] = StlNameError) -> StlError:
    span = getattr(node, "span", None)
    return cls(message, line=span.line if span else None, column=span.column if span else None)


@dataclass
class Names:
    """What a formula may refer to: params, defs, registered predicates and signals."""

    registry: Registry
    params: Mapping[str, float] = field(default_factory=dict)  # values in SI units (seconds)
    defs: Mapping[str, s.Def] = field(default_factory=dict)
    signals: Iterable[str] | None = None  # the signal names a trace offers, when known

    def known_signals(self) -> frozenset[str] | None:
        if self.signals is not None:
            return frozenset(self.signals)
        return self.registry.signals

    def callables(self) -> list[str]:
        return list(self.defs) + list(self.registry.predicates)


def bound_value(b: s.Bound, names: Names, node) -> float:
    """An interval bound in seconds; a param name is looked up."""
    if isinstance(b, str):
        if b not in names.params:
            raise _at(node, f"unknown param {b!r} in an interval{suggest(b, names.params)}")
        return float(names.params[b])
    return float(b)


def check_interval(node, names: Names) -> tuple[float, float]:
    lo, hi = bound_value(node.lo, names, node), bound_value(node.hi, names, node)
    if math.isinf(lo):
        raise _at(node, "an interval cannot start at inf", StlTypeError)
    if lo < 0 or hi < 0:
        raise _at(node, f"interval bounds must not be negative, got [{s.number(lo)}, {s.number(hi)}]", StlTypeError)
    if lo > hi:
        raise _at(node, f"interval [{s.number(lo)}, {s.number(hi)}] is empty: its start is after its end", StlTypeError)
    return lo, hi


def check_formula(f: s.Formula, names: Names, bound: tuple[str, ...] = (EGO,), *, has_ego: bool = True) -> None:
    """Raise the first semantic error in `f`; `bound` are the variables in scope (outermost first)."""
    _check(f, names, bound)
    _check_recursion(names)


def _check(f: s.Formula, names: Names, bound: tuple[str, ...]) -> None:
    match f:
        case s.Const():
            return
        case s.Compare(left, _, right):
            _check_expr(left, names)
            _check_expr(right, names)
        case s.Call():
            _check_call(f, names, bound)
        case s.Not(child) | s.Previous(child) | s.Next(child):
            _check(child, names, bound)
        case s.And(l, r) | s.Or(l, r) | s.Implies(l, r) | s.Iff(l, r):
            _check(l, names, bound)
            _check(r, names, bound)
        case s.Always() | s.Eventually() | s.Historically() | s.Once():
            check_interval(f, names)
            _check(f.child, names, bound)
        case s.Until() | s.Since():
            check_interval(f, names)
            _check(f.left, names, bound)
            _check(f.right, names, bound)
        case s.Forall(var, body) | s.Exists(var, body):
            if var == EGO:
                raise _at(f, "'ego' is the vehicle the rule is about and cannot be a quantified variable")
            if var in bound:
                raise _at(f, f"variable {var!r} shadows the {var!r} bound outside it; choose another name")
            if isinstance(f, s.Exists) and f.at_least < 1:
                raise _at(f, f"exists>={f.at_least} needs a count of at least 1", StlTypeError)
            _check(body, names, bound + (var,))
        case _:
            raise TypeError(f"not a formula: {f!r}")


def _check_expr(e: s.Expr, names: Names) -> None:
    match e:
        case s.Num():
            return
        case s.Signal(name):
            if name in names.params:
                return
            known = names.known_signals()
            if known is not None and name not in known:
                pool = list(known) + list(names.params)
                raise _at(e, f"unknown signal {name!r}{suggest(name, pool)}")
        case s.Neg(child):
            _check_expr(child, names)
        case s.BinOp(_, left, right):
            _check_expr(left, names)
            _check_expr(right, names)


def signature(name: str, names: Names) -> tuple[str, ...] | None:
    """Argument kinds of a def or predicate, or None when the name is unknown."""
    if name in names.defs:
        return (VEHICLE,) * len(names.defs[name].params)
    spec = names.registry.predicates.get(name)
    return spec.kinds if spec else None


def _check_call(f: s.Call, names: Names, bound: tuple[str, ...]) -> None:
    kinds = signature(f.name, names)
    if kinds is None:
        raise _at(f, f"unknown predicate {f.name!r}{suggest(f.name, names.callables())}")
    if len(kinds) != len(f.args):
        plural = "argument" if len(kinds) == 1 else "arguments"
        raise _at(f, f"{f.name} takes {len(kinds)} {plural}, got {len(f.args)}", StlTypeError)
    for i, (kind, arg) in enumerate(zip(kinds, f.args), start=1):
        if kind == VEHICLE:
            if isinstance(arg, s.Num):
                raise _at(arg, f"argument {i} of {f.name} must be a vehicle, got the number {s.number(arg.value)}",
                          StlTypeError)
            if arg.name not in bound:
                hint = suggest(arg.name, bound)
                raise _at(arg, f"variable {arg.name!r} is not bound here{hint or '; bind it with forall or exists'}")
        elif kind == NUMBER:
            if isinstance(arg, s.Var) and arg.name not in names.params:
                raise _at(arg, f"argument {i} of {f.name} must be a number or a param, got {arg.name!r}",
                          StlTypeError)


def check_def(d: s.Def, names: Names) -> None:
    if len(set(d.params)) != len(d.params):
        raise _at(d, f"def {d.name} names a parameter twice")
    for p in d.params:
        if p == EGO:
            raise _at(d, f"def {d.name}: 'ego' cannot be a parameter name; it is always in scope")
    _check(d.body, names, (EGO,) + d.params)


def _check_recursion(names: Names) -> None:
    """Defs are expanded at compile time, so a def that reaches itself would never finish."""
    calls = {name: _called(d.body) & set(names.defs) for name, d in names.defs.items()}
    state: dict[str, int] = {}

    def visit(name: str, path: list[str]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            loop = path[path.index(name):] + [name]
            raise _at(names.defs[name], f"def {name} is recursive: {' -> '.join(loop)}; defs are expanded and "
                      "cannot call themselves")
        state[name] = 1
        for callee in sorted(calls[name]):
            visit(callee, path + [name])
        state[name] = 2

    for name in names.defs:
        visit(name, [])


def _called(f: s.Formula) -> set[str]:
    match f:
        case s.Call(name):
            return {name}
        case s.Not(c) | s.Previous(c) | s.Next(c) | s.Always(_, _, c) | s.Eventually(_, _, c) \
                | s.Historically(_, _, c) | s.Once(_, _, c) | s.Forall(_, c) | s.Exists(_, c):
            return _called(c)
        case s.And(l, r) | s.Or(l, r) | s.Implies(l, r) | s.Iff(l, r) | s.Until(_, _, l, r) | s.Since(_, _, l, r):
            return _called(l) | _called(r)
    return set()
