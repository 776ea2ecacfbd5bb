"""Semantic checks of formulas before any evaluation: every name resolves, every call fits, units agree.

Each mistake has its own error class and message, positioned at the node that made it: unknown
signal, predicate, function or param (with a suggestion), wrong number or kind of arguments,
unbound or shadowed variables, `ego` quantified, malformed intervals, units that do not fit
together (`x.x - ego.x > 2 s`), recursive defs. The checker collects every error of a formula
rather than stopping at the first, so that a rule file is fixed in one round. Bounds that are not
a whole number of samples can only be found once dt is known, so the compiler reports those.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Iterable, Mapping

from stlkit.errors import StlError, StlErrors, StlNameError, StlTypeError
from stlkit.lang import syntax as s
from stlkit.lang import units as u
from stlkit.lang.functions import FUNCTIONS, result_unit
from stlkit.lang.registry import NUMBER, VEHICLE, Registry

__all__ = ["EGO", "suggest", "Names", "bound_value", "check_interval", "raise_all", "check_formula",
           "formula_errors", "signature", "def_errors", "check_def", "check_recursion"]

EGO = "ego"


def suggest(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _at(node, message: str, cls: type[StlError] = StlNameError) -> StlError:
    span = getattr(node, "span", None)
    return cls(message, line=span.line if span else None, column=span.column if span else None)


@dataclass
class Names:
    """What a formula may refer to: params, defs, registered predicates and signals.

    `signals` are the names a trace offers beyond the registry's (the input's own columns, or the
    columns of a CSV of signals), when known; their units are unknown.
    """

    registry: Registry
    params: Mapping[str, float] = field(default_factory=dict)  # values in SI units
    defs: Mapping[str, s.Def] = field(default_factory=dict)
    signals: Iterable[str] | None = None
    param_units: Mapping[str, str | None] = field(default_factory=dict)

    def known_signals(self) -> frozenset[str] | None:
        """Every signal name a trace will offer, or None when any name may turn out to be one."""
        if self.signals is None and not self.registry.closed:
            return None
        return frozenset(self.registry.signals) | frozenset(self.signals or ())

    def signal_kind(self, name: str) -> u.Kind:
        spec = self.registry.signals.get(name)
        return u.UNKNOWN if spec is None or spec.unit is None else u.dim_of(spec.unit)

    def callables(self) -> list[str]:
        return list(self.defs) + list(self.registry.predicates)


def bound_value(b: s.Bound, names: Names, node) -> float:
    """An interval bound in seconds; a param name is looked up."""
    if isinstance(b, str):
        if b not in names.params:
            raise _at(node, f"unknown param {b!r} in an interval{suggest(b, names.params)}")
        unit = names.param_units.get(b)
        if unit is not None and u.dim_of(unit) != u.TIME:
            raise _at(node, f"param {b!r} is in {unit}, but an interval bound is a time [s]", StlTypeError)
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


def raise_all(errors: list[StlError]) -> None:
    """Raise nothing, the one error, or all of them together, in source order."""
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise StlErrors(errors)


def check_formula(f: s.Formula, names: Names, bound: tuple[str, ...] = (EGO,)) -> None:
    """Raise every semantic error in `f`; `bound` are the variables in scope (outermost first)."""
    errors = formula_errors(f, names, bound)
    if not errors:
        _check_recursion(names)
    raise_all(errors)


def formula_errors(f: s.Formula, names: Names, bound: tuple[str, ...] = (EGO,)) -> list[StlError]:
    """Every semantic error of `f`, in source order."""
    checker = _Checker(names)
    checker.formula(f, bound)
    return sorted(checker.errors, key=lambda e: (e.line or 0, e.column or 0))


class _Checker:
    """Walks a formula and collects its errors; expressions return their unit (stlkit.lang.units)."""

    def __init__(self, names: Names) -> None:
        self.names, self.errors = names, []

    def fail(self, node, message: str, cls: type[StlError] = StlNameError) -> None:
        self.errors.append(_at(node, message, cls))

    def formula(self, f: s.Formula, bound: tuple[str, ...]) -> None:
        match f:
            case s.Const():
                return
            case s.Compare(left, op, right):
                a, b = self.expr(left, bound), self.expr(right, bound)
                if a is not None and b is not None and u.unify(a, b) is None:
                    self.fail(f, f"the sides of {op!r} have different units: {s.unparse_expr(left)} is in "
                              f"{u.describe(a)}, {s.unparse_expr(right)} in {u.describe(b)}", StlTypeError)
            case s.Call():
                self.call(f, bound)
            case s.Not(child) | s.Previous(child) | s.Next(child):
                self.formula(child, bound)
            case s.And(l, r) | s.Or(l, r) | s.Implies(l, r) | s.Iff(l, r):
                self.formula(l, bound)
                self.formula(r, bound)
            case s.Always() | s.Eventually() | s.Historically() | s.Once():
                self.interval(f)
                self.formula(f.child, bound)
            case s.Until() | s.Since():
                self.interval(f)
                self.formula(f.left, bound)
                self.formula(f.right, bound)
            case s.Forall(var, body) | s.Exists(var, body):
                if var == EGO:
                    self.fail(f, "'ego' is the vehicle the rule is about and cannot be a quantified variable")
                elif var in bound:
                    self.fail(f, f"variable {var!r} shadows the {var!r} bound outside it; choose another name")
                if isinstance(f, s.Exists) and f.at_least < 1:
                    self.fail(f, f"exists>={f.at_least} needs a count of at least 1", StlTypeError)
                self.formula(body, bound + (var,))
            case _:
                raise TypeError(f"not a formula: {f!r}")

    def interval(self, f) -> None:
        try:
            check_interval(f, self.names)
        except StlError as err:
            self.errors.append(err)

    def expr(self, e: s.Expr, bound: tuple[str, ...]) -> u.Kind | None:
        """The unit of `e`, or None when an error inside it already makes it unknowable."""
        match e:
            case s.Num(_, unit):
                return u.dim_of(unit)
            case s.Signal(name, None) if name in self.names.params:
                return u.dim_of(self.names.param_units.get(name))
            case s.Signal(name, vehicle):
                if vehicle is not None and vehicle not in bound:
                    hint = suggest(vehicle, bound)
                    self.fail(e, f"variable {vehicle!r} is not bound here{hint or '; bind it with forall or exists'}")
                    return None
                known = self.names.known_signals()
                if known is not None and name not in known:
                    pool = list(known) + (list(self.names.params) if vehicle is None else [])
                    self.fail(e, f"unknown signal {name!r}{suggest(name, pool)}")
                    return None
                return self.names.signal_kind(name)
            case s.Neg(child):
                return self.expr(child, bound)
            case s.BinOp(op, left, right):
                a, b = self.expr(left, bound), self.expr(right, bound)
                if a is None or b is None:
                    return None
                if op in "+-":
                    out = u.unify(a, b)
                    if out is None:
                        self.fail(e, f"{op!r} joins different units: {s.unparse_expr(left)} is in {u.describe(a)}, "
                                  f"{s.unparse_expr(right)} in {u.describe(b)}", StlTypeError)
                    return out
                return u.multiply(a, b, 1 if op == "*" else -1)
            case s.Func(name, args):
                kinds = [self.expr(a, bound) for a in args]
                fn = FUNCTIONS.get(name)
                if fn is None:
                    if name in self.names.registry.predicates or name in self.names.defs:
                        self.fail(e, f"{name} is a predicate, not a function: it stands as a formula of its own, "
                                  "not inside arithmetic")
                    else:
                        self.fail(e, f"unknown function {name!r}{suggest(name, FUNCTIONS)}; the functions are "
                                  f"{', '.join(FUNCTIONS)}")
                    return None
                if len(args) < fn.min_args or (fn.max_args is not None and len(args) > fn.max_args):
                    self.fail(e, f"{name} takes {fn.arity()}, got {len(args)}", StlTypeError)
                    return None
                if any(k is None for k in kinds):
                    return None
                out = result_unit(fn, kinds)
                if out is None:
                    units = ", ".join(u.describe(k) for k in kinds)
                    self.fail(e, f"the arguments of {name} have different units: {units}", StlTypeError)
                return out
        raise TypeError(f"not an expression: {e!r}")

    def call(self, f: s.Call, bound: tuple[str, ...]) -> None:
        names = self.names
        kinds = signature(f.name, names)
        if kinds is None:
            if f.name in FUNCTIONS:
                self.fail(f, f"{f.name} is a function of arithmetic, not a formula; compare it, e.g. "
                          f"{s.unparse(f)} > 0")
            else:
                self.fail(f, f"unknown predicate {f.name!r}{suggest(f.name, names.callables())}")
            return
        if len(kinds) != len(f.args):
            plural = "argument" if len(kinds) == 1 else "arguments"
            self.fail(f, f"{f.name} takes {len(kinds)} {plural}, got {len(f.args)}", StlTypeError)
            return
        for i, (kind, arg) in enumerate(zip(kinds, f.args), start=1):
            if kind == VEHICLE:
                if isinstance(arg, s.Num):
                    self.fail(arg, f"argument {i} of {f.name} must be a vehicle, got the number "
                              f"{s.unparse_expr(arg)}", StlTypeError)
                elif arg.name not in bound:
                    hint = suggest(arg.name, bound)
                    self.fail(arg, f"variable {arg.name!r} is not bound here{hint or '; bind it with forall or exists'}")
            elif kind == NUMBER:
                if isinstance(arg, s.Var) and arg.name not in names.params:
                    self.fail(arg, f"argument {i} of {f.name} must be a number or a param, got {arg.name!r}"
                              f"{suggest(arg.name, names.params)}", StlTypeError)


def signature(name: str, names: Names) -> tuple[str, ...] | None:
    """Argument kinds of a def or predicate, or None when the name is unknown."""
    if name in names.defs:
        return (VEHICLE,) * len(names.defs[name].params)
    spec = names.registry.predicates.get(name)
    return spec.kinds if spec else None


def def_errors(d: s.Def, names: Names) -> list[StlError]:
    """Every error of a def: its parameter list, then its body with the parameters bound."""
    errors = []
    if len(set(d.params)) != len(d.params):
        errors.append(_at(d, f"def {d.name} names a parameter twice"))
    if EGO in d.params:
        errors.append(_at(d, f"def {d.name}: 'ego' cannot be a parameter name; it is always in scope"))
    return errors + formula_errors(d.body, names, (EGO,) + tuple(p for p in d.params if p != EGO))


def check_def(d: s.Def, names: Names) -> None:
    raise_all(def_errors(d, names))


def check_recursion(names: Names) -> None:
    _check_recursion(names)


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
