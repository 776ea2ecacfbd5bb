"""Hypothesis strategies for property-testing formulas: formulas, signals and traces of the core language.

    from hypothesis import given
    from stlkit.testing import formulas, traces

    @given(formulas(["speed", "gap"], dt=0.1), traces(["speed", "gap"]))
    def test_my_identity(phi, trace): ...

Generated formulas are canonical: they are exactly what the parser produces for their
`unparse`, so ``parse(unparse(f)) == f`` holds for all of them. By default they use the core
language (bare signals, plain numbers, + - *); options add the rest of it: signals of vehicles
(`ego.v`, and `x.v` under quantifiers), numbers with units (`3 km/h`), the functions abs, min,
max, sqrt, clip, and division:

    formulas(["a"], 0.1, quantifiers=True, vehicle_signals=["x", "v"], units=UNITS, functions=True)
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from hypothesis import strategies as st

from stlkit.lang import syntax as s
from stlkit.lang.functions import FUNCTIONS as _FUNCTION_TABLE
from stlkit.lang.units import UNITS as _UNIT_TABLE

__all__ = ["FUNCTIONS", "UNITS", "numbers", "expressions", "atoms", "intervals", "formulas", "signal_arrays",
           "traces", "vehicle_traces"]

_CMP = ("<", "<=", ">", ">=")

#: Every unit a number may carry (`120 km/h`) and every function of the arithmetic, for the
#: `units=` and `functions=` options below.
UNITS: tuple[str, ...] = tuple(_UNIT_TABLE)
FUNCTIONS: tuple[str, ...] = tuple(_FUNCTION_TABLE)


def numbers(lo: float = -50.0, hi: float = 50.0, units: Sequence[str] = ()) -> st.SearchStrategy[s.Num]:
    """Literals with a short decimal text (as a user writes them); with `units`, some carry one."""
    plain = st.integers(int(lo * 4), int(hi * 4)).map(lambda k: s.Num(k / 4))
    if not units:
        return plain
    return st.one_of(plain, st.builds(lambda k, unit: s.Num(k / 4, unit), st.integers(int(lo * 4), int(hi * 4)),
                                      st.sampled_from(list(units))))


def _functions(functions: bool | Sequence[str]) -> tuple[str, ...]:
    names = FUNCTIONS if functions is True else tuple(functions or ())
    unknown = sorted(set(names) - set(FUNCTIONS))
    if unknown:
        raise ValueError(f"unknown functions {unknown}; the functions are {', '.join(FUNCTIONS)}")
    return names


def _qualified(signals: Sequence[str], vehicles: Sequence[str], vehicle_signals: Sequence[str]) -> list[s.Signal]:
    """`v.name` for every vehicle variable v: the ego has its own signals and the vehicles' ones."""
    out = []
    for v in vehicles:
        names = dict.fromkeys([*vehicle_signals, *signals]) if v == "ego" else vehicle_signals
        out += [s.Signal(n, v) for n in names]
    return out if vehicle_signals else []


def _raw_expressions(signals, vehicles, vehicle_signals, units, functions, division, max_leaves):
    """Expressions whose numbers carry any of `units`; `_fit` makes their units agree."""
    leaves = [st.sampled_from(list(signals)).map(s.Signal)] if signals else []
    leaves.append(numbers(units=units))
    qualified = _qualified(signals, vehicles, vehicle_signals)
    if qualified:
        leaves.append(st.sampled_from(qualified))
    ops = "+-*/" if division else "+-*"

    def extend(sub):
        choices = [
            st.builds(s.BinOp, st.sampled_from(ops), sub, sub),
            sub.filter(lambda e: not isinstance(e, s.Num)).map(s.Neg),
        ]
        for name in functions:
            if name in ("abs", "sqrt"):
                choices.append(sub.map(lambda e, name=name: s.Func(name, (e,))))
            elif name in ("min", "max"):
                choices.append(st.lists(sub, min_size=2, max_size=3).map(lambda a, name=name: s.Func(name, tuple(a))))
            else:  # clip
                choices.append(st.builds(lambda e, lo, hi: s.Func("clip", (e, lo, hi)), sub, sub, sub))
        return st.one_of(*choices)

    return st.recursive(st.one_of(*leaves), extend, max_leaves=max_leaves)


def _fit(e: s.Expr, dim, units: Sequence[str]) -> s.Expr:
    """`e` with the units of its numbers made to fit together for the semantic checks.

    Signals of the strategies have no declared unit, so they fit anything; the numbers of a sum,
    a comparison or a min, max, clip take units of one dimension `dim` (None: no unit); the right
    side of * and / and the argument of sqrt are plain. A number whose unit does not fit takes a
    unit of `dim` instead (chosen by its old unit, so that shrinking stays stable).
    """
    match e:
        case s.Num(value, unit):
            if unit is None:
                return e
            if dim is None:
                return s.Num(value)
            if _UNIT_TABLE[unit][1] == dim:
                return e
            fitting = [u for u in units if _UNIT_TABLE[u][1] == dim]
            return s.Num(value, fitting[list(units).index(unit) % len(fitting)])
        case s.Neg(child):
            return s.Neg(_fit(child, dim, units))
        case s.BinOp(op, left, right):
            return s.BinOp(op, _fit(left, dim, units), _fit(right, dim if op in "+-" else None, units))
        case s.Func(name, args):
            inner = None if name == "sqrt" else dim
            return s.Func(name, tuple(_fit(a, inner, units) for a in args))
    return e


def _dimensions(units: Sequence[str]) -> st.SearchStrategy:
    """The dimension one comparison's numbers share: that of one of `units`, or none (plain numbers)."""
    dims = list(dict.fromkeys(_UNIT_TABLE[u][1] for u in units))
    return st.sampled_from([None] + dims)


def expressions(signals: Sequence[str], *, vehicles: Sequence[str] = (), vehicle_signals: Sequence[str] = (),
                units: Sequence[str] = (), functions: bool | Sequence[str] = False, division: bool = False,
                max_leaves: int = 4) -> st.SearchStrategy[s.Expr]:
    """Arithmetic over `signals` (the ego's, bare) and numbers: + - * (and / with `division`), unary minus.

    With `vehicle_signals` and `vehicles` (variable names, `ego` among them), expressions also
    read `v.name` for those variables; the ego has `signals` and `vehicle_signals`, the others
    `vehicle_signals`. `functions` (True for all, or names) adds abs, min, max, sqrt, clip;
    `units` lets numbers carry units (`3 km/h`), chosen so that the semantic checks accept them
    when the signals' units are not declared.
    """
    units = tuple(units)
    raw = _raw_expressions(signals, vehicles, vehicle_signals, units, _functions(functions), division, max_leaves)
    if not units:
        return raw
    return st.builds(lambda e, dim: _fit(e, dim, units), raw, _dimensions(units))


def atoms(signals: Sequence[str], *, vehicles: Sequence[str] = (), vehicle_signals: Sequence[str] = (),
          units: Sequence[str] = (), functions: bool | Sequence[str] = False,
          division: bool = False) -> st.SearchStrategy[s.Formula]:
    """Comparisons of a signal against a number, and occasionally of two expressions.

    The options are those of `expressions`; with vehicle signals, the simple comparisons also
    read `v.name` and differences `v.name - w.name` (the speed of x relative to the ego, say).
    """
    units = tuple(units)
    signal = st.sampled_from(list(signals)).map(s.Signal) if signals else None
    qualified = _qualified(signals, vehicles, vehicle_signals)
    if qualified:
        one = st.sampled_from(qualified)
        difference = st.builds(lambda a, b: s.BinOp("-", a, b), one, one)
        lhs = st.one_of(*([signal] if signal is not None else []), one, difference)
    else:
        lhs = signal
    simple = st.builds(lambda left, op, c: s.Compare(left, op, c), lhs, st.sampled_from(_CMP), numbers(-5, 5, units))
    raw = _raw_expressions(signals, vehicles, vehicle_signals, units, _functions(functions), division, 4)
    if not units:
        general = st.builds(s.Compare, raw, st.sampled_from(_CMP), raw)
    else:
        general = st.builds(lambda a, op, b, dim: s.Compare(_fit(a, dim, units), op, _fit(b, dim, units)),
                            raw, st.sampled_from(_CMP), raw, _dimensions(units))
    return st.one_of(simple, simple, general)


def intervals(dt: float, max_samples: int = 12, unbounded: bool = True) -> st.SearchStrategy[tuple]:
    """(lo, hi) in seconds, whole multiples of dt; hi may be inf."""

    def build(a: int, width: int, inf: bool):
        lo = round(a * dt, 10)
        return (lo, math.inf) if inf else (lo, round((a + width) * dt, 10))

    return st.builds(build, st.integers(0, max_samples), st.integers(0, max_samples),
                     st.booleans() if unbounded else st.just(False))


def formulas(signals: Sequence[str], dt: float = 1.0, *, max_leaves: int = 6, max_samples: int = 12,
             unbounded: bool = True, predicates: Sequence[tuple[str, int]] = (),
             quantifiers: bool = False, vehicle_signals: Sequence[str] = (), units: Sequence[str] = (),
             functions: bool | Sequence[str] = False, division: bool = False) -> st.SearchStrategy[s.Formula]:
    """Random formulas over `signals` with intervals that fit `dt`.

    `predicates` are (name, arity) pairs of vehicle predicates; with `quantifiers`, formulas
    quantify over other vehicles (`forall x`, `exists x`, `exists>=n x`) and call them.
    `vehicle_signals` are signals every vehicle has, the ego too: atoms read them as `ego.name`
    and, under quantifiers (which they enable as predicates do), as `x.name` of the bound
    variables. `units`, `functions` and `division` are the options of `expressions`. Signals are
    taken to have no declared unit, so that every generated formula passes the semantic checks.
    """
    ivs = intervals(dt, max_samples, unbounded)
    options = dict(vehicle_signals=tuple(vehicle_signals), units=tuple(units), functions=functions,
                   division=division)
    leaves = atoms(signals, vehicles=("ego",), **options)
    if predicates:
        calls = st.sampled_from(list(predicates)).map(lambda p: s.Call(p[0], (s.Var("ego"),) * p[1]))
        leaves = st.one_of(leaves, calls)

    def extend(sub):
        choices = [
            sub.map(s.Not),
            st.builds(s.And, sub, sub),
            st.builds(s.Or, sub, sub),
            st.builds(s.Implies, sub, sub),
            st.builds(s.Iff, sub, sub),
            st.builds(lambda i, c: s.Always(*i, c), ivs, sub),
            st.builds(lambda i, c: s.Eventually(*i, c), ivs, sub),
            st.builds(lambda i, c: s.Historically(*i, c), ivs, sub),
            st.builds(lambda i, c: s.Once(*i, c), ivs, sub),
            sub.map(s.Previous),
            sub.map(s.Next),
            st.builds(lambda i, a, b: s.Until(*i, a, b), ivs, sub, sub),
            st.builds(lambda i, a, b: s.Since(*i, a, b), ivs, sub, sub),
        ]
        return st.one_of(*choices)

    plain = st.recursive(leaves, extend, max_leaves=max_leaves)
    if not (quantifiers and (predicates or vehicle_signals)):
        return plain
    return st.deferred(lambda: _quantified(signals, predicates, dt, max_leaves, ivs, options))


def _quantified(signals, predicates, dt, max_leaves, ivs, options):
    """Formulas with up to two nested quantifiers over the other vehicles."""
    names = ("x", "y")
    vehicle_signals = options["vehicle_signals"]

    def body(bound: tuple[str, ...], depth: int):
        vehicles = ("ego",) + bound
        leaves = [atoms(signals, vehicles=vehicles, **options)]
        if predicates:
            calls = st.sampled_from(list(predicates)).flatmap(
                lambda p: st.tuples(*[st.sampled_from(vehicles)] * p[1]).map(
                    lambda args, name=p[0]: s.Call(name, tuple(s.Var(a) for a in args))))
            leaves += [calls, calls]
        if vehicle_signals:
            # Atoms about the bound variables themselves: `x.v > 1`, `x.v - ego.v < 2 km/h`.
            own = [sig for sig in _qualified(signals, vehicles, vehicle_signals) if sig.vehicle != "ego"]
            others = _qualified(signals, vehicles, vehicle_signals)
            lhs = st.one_of(st.sampled_from(own),
                            st.builds(lambda a, b: s.BinOp("-", a, b), st.sampled_from(own), st.sampled_from(others)))
            mine = st.builds(s.Compare, lhs, st.sampled_from(_CMP), numbers(-5, 5, options["units"]))
            leaves += [mine, mine]
        leaves = st.one_of(*leaves)

        def extend(sub):
            parts = [sub.map(s.Not), st.builds(s.And, sub, sub), st.builds(s.Or, sub, sub),
                     st.builds(s.Implies, sub, sub),
                     st.builds(lambda i, c: s.Always(*i, c), ivs, sub),
                     st.builds(lambda i, c: s.Once(*i, c), ivs, sub),
                     sub.map(s.Previous),
                     st.builds(lambda i, a, b: s.Until(*i, a, b), ivs, sub, sub)]
            if depth < len(names):
                var = names[depth]
                inner = body(bound + (var,), depth + 1)
                parts += [inner.map(lambda b: s.Forall(var, b)), inner.map(lambda b: s.Exists(var, b)),
                          st.builds(lambda n, b: s.Exists(var, b, n), st.integers(2, 3), inner)]
            return st.one_of(*parts)

        return st.recursive(leaves, extend, max_leaves=max_leaves)

    first = body(("x",), 1)
    return st.one_of(first.map(lambda b: s.Forall("x", b)), first.map(lambda b: s.Exists("x", b)),
                     st.builds(lambda i, b: s.Always(*i, s.Forall("x", b)), ivs, first))


def signal_arrays(T: int, elements=None) -> st.SearchStrategy[np.ndarray]:
    if elements is None:
        elements = st.integers(-8, 8).map(lambda k: k / 2)
    return st.lists(elements, min_size=T, max_size=T).map(lambda v: np.array(v, dtype=float))


def traces(signals: Sequence[str], min_length: int = 1, max_length: int = 30,
           nan: bool = False) -> st.SearchStrategy[dict[str, np.ndarray]]:
    """A dict of signal arrays of one shared length; with `nan`, some samples are missing."""

    def build(T):
        value = st.integers(-8, 8).map(lambda k: k / 2)
        elements = st.one_of(value, value, value, st.just(math.nan)) if nan else value
        return st.fixed_dictionaries({name: signal_arrays(T, elements) for name in signals})

    return st.integers(min_length, max_length).flatmap(build)


def vehicle_traces(signals: Sequence[str], vehicle_signals: Sequence[str], max_vehicles: int = 4,
                   min_length: int = 1, max_length: int = 20, *, min_vehicles: int = 0, nan: bool = False):
    """(ego signals, other vehicles' signals (N, T), presence (N, T)); each vehicle is present on
    one run of consecutive samples, as a vehicle on a road section is, and its signals are NaN
    where it is absent. With `nan`, some samples of the ego and of present vehicles are missing too."""

    @st.composite
    def build(draw):
        T = draw(st.integers(min_length, max_length))
        N = draw(st.integers(min_vehicles, max_vehicles))
        value = st.integers(-8, 8).map(lambda k: k / 2)
        if nan:
            value = st.one_of(value, value, value, st.just(math.nan))
        ego = {name: draw(signal_arrays(T, value)) for name in signals}
        present = np.zeros((N, T), dtype=bool)
        for n in range(N):
            a = draw(st.integers(0, T - 1))
            b = draw(st.integers(a + 1, T))
            present[n, a:b] = True
        others = {}
        for name in vehicle_signals:
            v = np.array([[draw(value) for _ in range(T)] for _ in range(N)], dtype=float).reshape(N, T)
            others[name] = np.where(present, v, np.nan)
        return ego, others, present

    return build()
