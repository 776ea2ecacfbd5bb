"""Hypothesis strategies for property-testing formulas and the rules written with them.

    from hypothesis import given
    from stlkit.testing import formulas, traces

    @given(formulas(["speed", "gap"], dt=0.1), traces(["speed", "gap"]))
    def test_my_identity(phi, trace): ...

Generated formulas are canonical: they are exactly what the parser produces for their
`unparse`, so ``parse(unparse(f)) == f`` holds for all of them.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from hypothesis import strategies as st

from stlkit import syntax as s

_CMP = ("<", "<=", ">", ">=")


def numbers(lo: float = -50.0, hi: float = 50.0) -> st.SearchStrategy[s.Num]:
    """Literals with a short decimal text (as a user writes them)."""
    return st.integers(int(lo * 4), int(hi * 4)).map(lambda k: s.Num(k / 4))


def expressions(signals: Sequence[str]) -> st.SearchStrategy[s.Expr]:
    leaves = st.one_of(st.sampled_from(list(signals)).map(s.Signal), numbers())

    def extend(sub):
        return st.one_of(
            st.builds(s.BinOp, st.sampled_from("+-*"), sub, sub),
            sub.filter(lambda e: not isinstance(e, s.Num)).map(s.Neg),
        )

    return st.recursive(leaves, extend, max_leaves=4)


def atoms(signals: Sequence[str]) -> st.SearchStrategy[s.Formula]:
    """Comparisons of a signal against a number, and occasionally of two expressions."""
    simple = st.builds(lambda name, op, c: s.Compare(s.Signal(name), op, c),
                       st.sampled_from(list(signals)), st.sampled_from(_CMP), numbers(-5, 5))
    return st.one_of(simple, simple, st.builds(s.Compare, expressions(signals), st.sampled_from(_CMP),
                                               expressions(signals)))


def intervals(dt: float, max_samples: int = 12, unbounded: bool = True) -> st.SearchStrategy[tuple]:
    """(lo, hi) in seconds, whole multiples of dt; hi may be inf."""

    def build(a: int, width: int, inf: bool):
        lo = round(a * dt, 10)
        return (lo, math.inf) if inf else (lo, round((a + width) * dt, 10))

    return st.builds(build, st.integers(0, max_samples), st.integers(0, max_samples),
                     st.booleans() if unbounded else st.just(False))


def formulas(signals: Sequence[str], dt: float = 1.0, *, max_leaves: int = 6, max_samples: int = 12,
             unbounded: bool = True, predicates: Sequence[tuple[str, int]] = (),
             quantifiers: bool = False) -> st.SearchStrategy[s.Formula]:
    """Random formulas over `signals` with intervals that fit `dt`.

    `predicates` are (name, arity) pairs of vehicle predicates; with `quantifiers`, formulas
    quantify over other vehicles (`forall x`, `exists x`, `exists>=n x`) and call them.
    """
    ivs = intervals(dt, max_samples, unbounded)
    leaves = atoms(signals)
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
    if not (quantifiers and predicates):
        return plain
    return st.deferred(lambda: _quantified(signals, predicates, dt, max_leaves, ivs))


def _quantified(signals, predicates, dt, max_leaves, ivs):
    """Formulas with up to two nested quantifiers over the other vehicles."""
    names = ("x", "y")

    def body(bound: tuple[str, ...], depth: int):
        vehicles = ("ego",) + bound
        calls = st.sampled_from(list(predicates)).flatmap(
            lambda p: st.tuples(*[st.sampled_from(vehicles)] * p[1]).map(
                lambda args, name=p[0]: s.Call(name, tuple(s.Var(a) for a in args))))
        leaves = st.one_of(atoms(signals), calls, calls)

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
                   min_length: int = 1, max_length: int = 20):
    """(ego signals, other vehicles' signals (N, T), presence (N, T)); each vehicle is present on
    one run of consecutive samples, as a vehicle on a road section is."""

    @st.composite
    def build(draw):
        T = draw(st.integers(min_length, max_length))
        N = draw(st.integers(0, max_vehicles))
        value = st.integers(-8, 8).map(lambda k: k / 2)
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
