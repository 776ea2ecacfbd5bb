"""Parse rule-language text into the syntax tree of `stlkit.lang.syntax`.

The grammar lives in `stl.lark`; this module only builds nodes and turns lark's exceptions into
`StlSyntaxError`s that name the file, line and column and show the line with a caret.
"""

from __future__ import annotations

import json
import math
from functools import cache, lru_cache
from typing import Any

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from stlkit.errors import StlError, StlSyntaxError, StlTypeError
from stlkit.lang import syntax as s
from stlkit.lang.units import TIME, dim_of, to_si


@cache
def _lark() -> Lark:
    return Lark.open("stl.lark", rel_to=__file__, parser="lalr", start=["start", "formula_only"],
                     propagate_positions=True, maybe_placeholders=True)


def _span(meta_or_token: Any) -> s.Span | None:
    line = getattr(meta_or_token, "line", None)
    return s.Span(line, meta_or_token.column) if line is not None else None


def _float(token: Token) -> float:
    value = float(str(token))
    if not math.isfinite(value):  # 1e999: the text is a number, but no float holds it
        raise StlTypeError(f"the number {str(token)} is too large to be represented; write inf for no bound",
                           line=token.line, column=token.column)
    return value


@v_args(inline=True, meta=True)
class _ToAst(Transformer):
    """One method per grammar alias; each returns the node of `stlkit.lang.syntax` it names."""

    # --- declarations
    def start(self, meta, *decls):
        return list(decls)

    def formula_only(self, meta, f):
        return _formula(f)

    def param(self, meta, name, value, unit):
        return s.Param(str(name), value, str(unit) if unit is not None else None, _span(meta))

    def def_(self, meta, name, *rest):
        *params, body = rest
        return s.Def(str(name), tuple(str(p) for p in params if p is not None), _formula(body), _span(meta))

    def rule(self, meta, name, title, law, body):
        return s.Rule(str(name), json.loads(str(title)), str(law)[1:-1].strip(), _formula(body), _span(meta))

    def rulebook(self, meta, name, *ranks):
        return s.RuleBookDecl(str(name), tuple(ranks), _span(meta))

    def rank(self, meta, *names):
        return tuple(str(n) for n in names)

    def include(self, meta, path):
        return s.Include(json.loads(str(path)), _span(meta))

    # --- numbers and bounds
    def signed_number(self, meta, token):
        return _float(token)

    def negative(self, meta, token):
        return -_float(token)

    def interval(self, meta, lo, hi):
        return (lo, hi)

    def num_bound(self, meta, value, unit):
        if unit is not None and dim_of(str(unit)) != TIME:
            raise StlTypeError(f"an interval bound is a time, got {s.number(value)} {unit}; use s or ms",
                               line=meta.line, column=meta.column)
        return to_si(value, str(unit) if unit is not None else None)

    def param_bound(self, meta, name):
        return str(name)

    def inf_bound(self, meta):
        return math.inf

    # --- expressions
    def num(self, meta, token, unit):
        return s.Num(_float(token), str(unit) if unit is not None else None, _span(meta))

    def negnum(self, meta, token, unit):
        return s.Num(-_float(token), str(unit) if unit is not None else None, _span(meta))

    def signal(self, meta, name):
        return s.Signal(str(name), None, _span(meta))

    def member(self, meta, vehicle, name):
        return s.Signal(str(name), str(vehicle), _span(meta))

    def call(self, meta, name, *args):
        # A call is a function of the arithmetic until `bare` finds it standing as a formula.
        return s.Func(str(name), tuple(_expr(a) for a in args if a is not None), _span(meta))

    def group(self, meta, inner):
        return inner

    def neg(self, meta, child):
        return s.Neg(_expr(child), _span(meta))

    def _bin(op):
        def build(self, meta, left, right):
            return s.BinOp(op, _expr(left), _expr(right), _span(meta))
        return build

    add, sub, mul, div = _bin("+"), _bin("-"), _bin("*"), _bin("/")

    # --- formulas
    def bare(self, meta, node):
        return node  # an expression until a formula operator (or the end) takes it: see `_formula`

    def comparison(self, meta, left, op, right):
        return s.Compare(_expr(left), str(op), _expr(right), _span(op))

    def true(self, meta):
        return s.Const(True, _span(meta))

    def false(self, meta):
        return s.Const(False, _span(meta))

    def not_(self, meta, child):
        return s.Not(_formula(child), _span(meta))

    def and_(self, meta, left, right):
        return s.And(_formula(left), _formula(right), _span(meta))

    def or_(self, meta, left, right):
        return s.Or(_formula(left), _formula(right), _span(meta))

    def implies(self, meta, left, right):
        return s.Implies(_formula(left), _formula(right), _span(meta))

    def iff(self, meta, left, right):
        return s.Iff(_formula(left), _formula(right), _span(meta))

    def _windowed(cls):
        def build(self, meta, interval, child):
            lo, hi = interval if interval is not None else (0.0, math.inf)
            return cls(lo, hi, _formula(child), _span(meta))
        return build

    always = _windowed(s.Always)
    eventually = _windowed(s.Eventually)
    historically = _windowed(s.Historically)
    once = _windowed(s.Once)

    def previous(self, meta, child):
        return s.Previous(_formula(child), _span(meta))

    def next_(self, meta, child):
        return s.Next(_formula(child), _span(meta))

    def _binary_temporal(cls):
        def build(self, meta, left, interval, right):
            lo, hi = interval if interval is not None else (0.0, math.inf)
            return cls(lo, hi, _formula(left), _formula(right), _span(meta))
        return build

    until = _binary_temporal(s.Until)
    since = _binary_temporal(s.Since)

    def forall(self, meta, var, body):
        return s.Forall(str(var), _formula(body), _span(var))

    def exists(self, meta, var, body):
        return s.Exists(str(var), _formula(body), 1, _span(var))

    def exists_at_least(self, meta, count, var, body):
        return s.Exists(str(var), _formula(body), int(str(count)), _span(var))


def _expr(node: Any) -> s.Expr:
    """An operand of arithmetic; a formula there (`(a > 0) + 1`) is an error at its position."""
    if isinstance(node, _EXPRS):
        return node
    span = getattr(node, "span", None)
    raise StlTypeError(f"{s.unparse(node)!r} is a formula, not a number; arithmetic and comparisons take "
                       "signals, numbers and functions", line=span and span.line, column=span and span.column)


def _formula(node: Any) -> s.Formula:
    """A formula where a bare expression stands: a call there is a predicate; anything else is an error."""
    if not isinstance(node, _EXPRS):
        return node
    span = node.span
    if not isinstance(node, s.Func):
        raise StlTypeError(f"{s.unparse_expr(node)!r} is a number, not a formula; compare it, e.g. "
                           f"{s.unparse_expr(node)} > 0", line=span and span.line, column=span and span.column)
    args = []
    for a in node.args:
        if isinstance(a, s.Signal) and a.vehicle is None:
            args.append(s.Var(a.name, a.span))
        elif isinstance(a, s.Num):
            args.append(a)
        else:
            where = a.span or span
            raise StlTypeError(f"argument {s.unparse_expr(a)!r} of predicate {node.name}: a predicate takes "
                               "vehicles and numbers", line=where and where.line, column=where and where.column)
    return s.Call(node.name, tuple(args), span)


_EXPRS = (s.Num, s.Signal, s.Neg, s.BinOp, s.Func)

# `def` is a Python keyword, so the grammar rule `def` maps to the method `def_`.
setattr(_ToAst, "def", _ToAst.def_)

_TERMINAL_TEXT = {"$END": "end of input", "NAME": "a name", "NUMBER": "a number", "INT": "a whole number",
                  "ESCAPED_STRING": "a quoted string", "LAW": "a legal reference in parentheses",
                  "CMP": "a comparison (<, <=, >, >=)",
                  "UNIT": "a unit (m, km, s, ms, m/s, km/h, m/s^2, deg, rad)"}


#: Words of the language that no param, def, rule, signal or variable may be called.
RESERVED = ("G", "F", "H", "O", "P", "X", "U", "S", "forall", "exists", "true", "false", "inf", "param", "def",
            "rule", "rulebook", "include")

_DECLARATION_KEYWORDS = {"PARAM", "DEF", "RULE", "RULEBOOK", "INCLUDE"}


def _expected(terminals: set[str], start: str) -> str:
    lark = _lark()
    names = []
    for t in sorted(terminals):
        if start == "formula_only" and t in _DECLARATION_KEYWORDS:
            continue
        if t in _TERMINAL_TEXT:
            names.append(_TERMINAL_TEXT[t])
            continue
        try:
            pattern = lark.get_terminal(t).pattern
        except KeyError:
            names.append(t)
            continue
        names.append(f"'{pattern.value}'" if pattern.type == "str" else t)
    return ", ".join(sorted(set(names)))


def _syntax_error(err: UnexpectedInput, text: str, file: str | None, start: str) -> StlSyntaxError:
    line, column = getattr(err, "line", None), getattr(err, "column", None)
    if line is None or line < 0:
        lines = text.splitlines() or [""]
        line, column = len(lines), len(lines[-1]) + 1
    if isinstance(err, UnexpectedEOF) or (isinstance(err, UnexpectedToken) and err.token.type == "$END"):
        message = f"the text ends too early; expected {_expected(set(err.expected), start)}"
    elif isinstance(err, UnexpectedToken) and "NAME" in err.expected and str(err.token) in RESERVED:
        message = f"{str(err.token)!r} is a reserved word and cannot be a name; the reserved words are " \
                  f"{' '.join(RESERVED)}"
    elif isinstance(err, UnexpectedToken):
        message = f"unexpected {str(err.token)!r}; expected {_expected(set(err.expected), start)}"
    elif isinstance(err, UnexpectedCharacters):
        message = f"unexpected character {text[err.pos_in_stream]!r}"
        if err.allowed:
            message += f"; expected {_expected(set(err.allowed), start)}"
    else:  # pragma: no cover - lark has no other kinds today
        message = str(err).splitlines()[0]
    return StlSyntaxError(message, file=file, line=line, column=column, text=text)


def _parse(text: str, start: str, file: str | None) -> Any:
    too_deep = StlSyntaxError("the text nests too deeply to be read (thousands of operators inside each other); "
                              "split it with defs", file=file, line=1, column=1, text=text)
    try:
        tree = _lark().parse(text, start=start)
    except UnexpectedInput as err:
        raise _syntax_error(err, text, file, start) from None
    except RecursionError:
        raise too_deep from None
    try:
        return _ToAst().transform(tree)
    except RecursionError:
        raise too_deep from None
    except VisitError as err:  # a node was built from parts that do not fit (a formula in arithmetic, ...)
        if isinstance(err.orig_exc, RecursionError):
            raise too_deep from None
        if isinstance(err.orig_exc, StlError):
            raise err.orig_exc.located(file=file, text=text) from None
        raise StlSyntaxError(str(err.orig_exc), file=file, text=text) from None


def parse_formula(text: str, *, file: str | None = None) -> s.Formula:
    """Parse one formula, e.g. ``"G[0, 2](speed < 30)"``."""
    if not isinstance(text, str):
        raise StlSyntaxError(f"a formula must be text, got {type(text).__name__}")
    return _parse(text, "formula_only", file)


def parse_declarations(text: str, *, file: str | None = None) -> list[s.Decl]:
    """Parse the declarations of a rule file, without resolving includes or names."""
    return list(_declarations(text, file))


@lru_cache(maxsize=256)
def _declarations(text: str, file: str | None) -> tuple[s.Decl, ...]:
    """The declarations of one text, parsed once: the same rule files are read again by every
    check, planner and training run of a process, and the nodes are immutable values."""
    return tuple(_parse(text, "start", file))


def parse(text: str) -> s.Formula:
    """Alias of `parse_formula` for the round-trip law ``parse(unparse(f)) == f``."""
    return parse_formula(text)


__all__ = ["parse", "parse_formula", "parse_declarations", "StlError", "StlSyntaxError"]
