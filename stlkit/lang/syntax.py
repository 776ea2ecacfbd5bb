"""The typed syntax tree of the rule language, and `unparse`, which prints it back.

Nodes are frozen dataclasses, so they are values: `parse_formula("G(a > 0)") == Always(0.0, inf,
...)` holds, and nodes serve as cache keys. Each node keeps the source position it came from in
`span`, which is excluded from equality and hashing: two formulas are equal when they mean the
same tree, wherever they were written.

Interval bounds are seconds: a number, `inf` (upper bound only), or the name of a `param`.
They become sample counts only at compile time, when dt is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union

from stlkit.lang.units import to_si

__all__ = ["Span", "Num", "Signal", "Func", "Neg", "BinOp", "Const", "Compare", "Var", "Call", "Not",
           "Previous", "Next", "And", "Or", "Implies", "Iff", "Always", "Eventually", "Historically", "Once",
           "Until", "Since", "Forall", "Exists", "WINDOWED", "BINARY", "Param", "Def", "Rule",
           "RuleBookDecl", "Include", "number", "unparse_expr", "unparse", "unparse_decl"]


@dataclass(frozen=True, slots=True)
class Span:
    """Where a node was written: 1-based line and column."""

    line: int
    column: int


def _span() -> Span | None:
    return field(default=None, compare=False, repr=False)


Bound = Union[float, str]  # seconds (converted from the unit written), math.inf, or the name of a param

# ---------------------------------------------------------------- arithmetic expressions


@dataclass(frozen=True, slots=True)
class Num:
    """A number as written, with its unit (`120 km/h`); `si` is its value in SI units."""

    value: float
    unit: str | None = None  # one of stlkit.lang.units.UNITS, or None for a plain number
    span: Span | None = _span()

    @property
    def si(self) -> float:
        return to_si(self.value, self.unit)


@dataclass(frozen=True, slots=True)
class Signal:
    """`name` (a signal of the ego, or a `param`, resolved at check time) or `vehicle.name`.

    `vehicle` is `ego` or a quantified variable (or a def parameter); None means the bare name.
    """

    name: str
    vehicle: str | None = None
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Func:
    """A function of the arithmetic: abs, min, max, sqrt, clip."""

    name: str
    args: tuple[Expr, ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Neg:
    child: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class BinOp:
    op: str  # one of + - * /
    left: Expr
    right: Expr
    span: Span | None = _span()


Expr = Union[Num, Signal, Neg, BinOp, Func]

# ---------------------------------------------------------------- formulas


@dataclass(frozen=True, slots=True)
class Const:
    value: bool  # true: robustness +inf, false: -inf
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Compare:
    """`left op right`; robustness left - right for > and >=, right - left for < and <=."""

    left: Expr
    op: str  # one of < <= > >=
    right: Expr
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Var:
    """A vehicle argument of a call: `ego` or a quantified variable."""

    name: str
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Call:
    """A predicate or `def` applied to vehicle variables and numbers."""

    name: str
    args: tuple[Var | Num, ...]
    span: Span | None = _span()


# Operators of one shape share one dataclass; the subclasses only name them. Equality compares
# classes first, so `And(a, b) != Or(a, b)`, and `match` sees the shared fields.


@dataclass(frozen=True, slots=True)
class _Unary:
    child: Formula
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class _Binary:
    left: Formula
    right: Formula
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class _Window:
    lo: Bound  # window start [s] (a number or a param), turned into samples at compile time
    hi: Bound  # window end [s], inclusive; may be inf
    child: Formula
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class _BinaryWindow:
    lo: Bound
    hi: Bound
    left: Formula
    right: Formula
    span: Span | None = _span()


class Not(_Unary):
    __slots__ = ()


class Previous(_Unary):
    """`P child`: child held at the previous sample (+inf at the first)."""

    __slots__ = ()


class Next(_Unary):
    """`X child`: child holds at the next sample (+inf at the last)."""

    __slots__ = ()


class And(_Binary):
    __slots__ = ()


class Or(_Binary):
    __slots__ = ()


class Implies(_Binary):
    __slots__ = ()


class Iff(_Binary):
    __slots__ = ()


class Always(_Window):
    """`G[lo, hi] child`: child holds at every sample of [t + lo, t + hi]."""

    __slots__ = ()


class Eventually(_Window):
    """`F[lo, hi] child`: child holds at some sample of [t + lo, t + hi]."""

    __slots__ = ()


class Historically(_Window):
    """`H[lo, hi] child`: child held at every sample of [t - hi, t - lo]."""

    __slots__ = ()


class Once(_Window):
    """`O[lo, hi] child`: child held at some sample of [t - hi, t - lo]."""

    __slots__ = ()


class Until(_BinaryWindow):
    """`left U[lo, hi] right`: right holds at some t' in [t + lo, t + hi], left at every sample before."""

    __slots__ = ()


class Since(_BinaryWindow):
    """`left S[lo, hi] right`: right held at some t' in [t - hi, t - lo], left at every sample after."""

    __slots__ = ()


@dataclass(frozen=True, slots=True)
class Forall:
    var: str
    body: Formula
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Exists:
    """`exists x:` (at_least 1) or `exists>=n x:`: the n-th largest value over the vehicles."""

    var: str
    body: Formula
    at_least: int = 1
    span: Span | None = _span()


Formula = Union[Const, Compare, Call, Not, And, Or, Implies, Iff, Always, Eventually, Historically, Once,
                Previous, Next, Until, Since, Forall, Exists]

WINDOWED = (Always, Eventually, Historically, Once)
BINARY = (And, Or, Implies, Iff)

# ---------------------------------------------------------------- declarations


@dataclass(frozen=True, slots=True)
class Param:
    name: str
    value: float  # as written, in `unit`
    unit: str | None = None  # one of stlkit.lang.units.UNITS, or None
    span: Span | None = _span()

    @property
    def si(self) -> float:
        return to_si(self.value, self.unit)


@dataclass(frozen=True, slots=True)
class Def:
    name: str
    params: tuple[str, ...]
    body: Formula
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Rule:
    name: str
    title: str
    law: str  # the legal reference, without its parentheses
    body: Formula
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class RuleBookDecl:
    """`rulebook NAME: A > {B, C} > D` — ranks from highest priority down; a rank may hold equals."""

    name: str
    ranks: tuple[tuple[str, ...], ...]
    span: Span | None = _span()


@dataclass(frozen=True, slots=True)
class Include:
    path: str
    span: Span | None = _span()


Decl = Union[Param, Def, Rule, RuleBookDecl, Include]

# ---------------------------------------------------------------- printing

# Binding strength, loosest first. Quantifiers are loosest: they reach as far right as possible.
_LEVEL = {Forall: 0, Exists: 0, Implies: 1, Iff: 1, Or: 2, And: 3, Until: 4, Since: 4}
_UNARY_LEVEL = 5
_OPS = {And: "&", Or: "|", Implies: "->", Iff: "<->"}
_RIGHT_ASSOC = (Implies, Iff)
_EXPR_LEVEL = {"+": 1, "-": 1, "*": 2, "/": 2}


def number(value: float) -> str:
    """A number as the shortest text that reads back to the same float."""
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def _bound(b: Bound) -> str:
    return b if isinstance(b, str) else number(b)


def _interval(lo: Bound, hi: Bound) -> str:
    if lo == 0.0 and hi == math.inf:
        return ""
    return f"[{_bound(lo)}, {_bound(hi)}]"


def unparse_expr(e: Expr, level: int = 0) -> str:
    match e:
        case Num(value, unit):
            return number(value) + (f" {unit}" if unit else "")
        case Signal(name, vehicle):
            return f"{vehicle}.{name}" if vehicle else name
        case Func(name, args):
            return f"{name}({', '.join(unparse_expr(a) for a in args)})"
        case Neg(child):
            inner = unparse_expr(child, 3)
            # `-3` would read back as the literal -3, and `--` is fine, so parenthesise numbers only.
            return f"-({inner})" if isinstance(child, Num) else f"-{inner}"
        case BinOp(op, left, right):
            mine = _EXPR_LEVEL[op]
            text = f"{unparse_expr(left, mine)} {op} {unparse_expr(right, mine + 1)}"
            return f"({text})" if mine < level else text
    raise TypeError(f"not an expression: {e!r}")


def _level(f: Formula) -> int:
    return _LEVEL.get(type(f), _UNARY_LEVEL + 1)


def unparse(f: Formula, level: int = 0) -> str:
    """Print a formula with the fewest parentheses that keep `parse(unparse(f)) == f`."""
    text = _unparse(f)
    mine = _level(f)
    return f"({text})" if mine < level else text


def _unparse(f: Formula) -> str:
    match f:
        case Const(value):
            return "true" if value else "false"
        case Compare(left, op, right):
            return f"{unparse_expr(left)} {op} {unparse_expr(right)}"
        case Call(name, args):
            return f"{name}({', '.join(a.name if isinstance(a, Var) else unparse_expr(a) for a in args)})"
        case Not(child):
            return f"!{_operand(child)}"
        case Always(lo, hi, child):
            return _prefix("G" + _interval(lo, hi), child)
        case Eventually(lo, hi, child):
            return _prefix("F" + _interval(lo, hi), child)
        case Historically(lo, hi, child):
            return _prefix("H" + _interval(lo, hi), child)
        case Once(lo, hi, child):
            return _prefix("O" + _interval(lo, hi), child)
        case Previous(child):
            return _prefix("P", child)
        case Next(child):
            return _prefix("X", child)
        case Until(lo, hi, left, right):
            return f"{_operand(left)} U{_interval(lo, hi)} {unparse(right, 4)}"
        case Since(lo, hi, left, right):
            return f"{_operand(left)} S{_interval(lo, hi)} {unparse(right, 4)}"
        case And() | Or() | Implies() | Iff():
            mine = _LEVEL[type(f)]
            left_level, right_level = (mine + 1, mine) if isinstance(f, _RIGHT_ASSOC) else (mine, mine + 1)
            return f"{unparse(f.left, left_level)} {_OPS[type(f)]} {unparse(f.right, right_level)}"
        case Forall(var, body):
            return f"forall {var}: {unparse(body)}"
        case Exists(var, body, at_least):
            count = f">={at_least}" if at_least != 1 else ""
            return f"exists{count} {var}: {unparse(body)}"
    raise TypeError(f"not a formula: {f!r}")


def _prefix(op: str, child: Formula) -> str:
    """A unary operator and its operand, separated by a space unless the operand is parenthesised."""
    operand = _operand(child)
    glue = "" if operand.startswith("(") else " "
    return f"{op}{glue}{operand}"


def _operand(f: Formula) -> str:
    """The operand of a unary operator: atoms, calls and other unary forms go bare."""
    if isinstance(f, (Call, Const)) or (_level(f) > _UNARY_LEVEL and not isinstance(f, Compare)):
        return _unparse(f)
    if isinstance(f, (Not, Previous, Next) + WINDOWED):
        return _unparse(f)
    return f"({_unparse(f)})"


def unparse_decl(d: Decl) -> str:
    match d:
        case Param(name, value, unit):
            return f"param {name} = {number(value)}" + (f" {unit}" if unit else "")
        case Def(name, params, body):
            return f"def {name}({', '.join(params)}) := {unparse(body)}"
        case Rule(name, title, law, body):
            import json

            return f"rule {name} {json.dumps(title, ensure_ascii=False)} ({law}):\n    {unparse(body)}"
        case RuleBookDecl(name, ranks):
            return f"rulebook {name}: " + " > ".join(r[0] if len(r) == 1 else "{" + ", ".join(r) + "}" for r in ranks)
        case Include(path):
            import json

            return f"include {json.dumps(path)}"
    raise TypeError(f"not a declaration: {d!r}")
