"""The open language: signals of any vehicle (`x.v`, `ego.v`), functions (abs, min, max, sqrt,
clip) and numbers with units. The compiled evaluator agrees with the textbook reference on
generated formulas, and on small cases computed by hand."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from stlkit.lang import syntax as s
from stlkit.lang.compile import compile_formula
from stlkit.lang.parser import parse, parse_declarations, parse_formula
from stlkit.lang.registry import Registry, Trace
from stlkit.lang.semantics import Names, formula_errors
from stlkit.testing import UNITS, formulas, traces, vehicle_traces
from tests.examples import examples
from tests.reference import Reference

SIGNALS = ["a", "b"]
VEHICLE_SIGNALS = ["x", "v"]  # every vehicle has them, the ego too
DT = 0.5
OPEN = dict(vehicle_signals=VEHICLE_SIGNALS, units=UNITS, functions=True, division=True)


def fast(phi, trace, **kw):
    return compile_formula(phi, DT, **kw)(trace)


def slow(phi, signals, others=None, present=None, **kw):
    return Reference(signals, others, present, dt=DT, **kw).trace(phi)


def registry() -> Registry:
    reg = Registry()

    @reg.predicate("vehicle", "vehicle")
    def ahead(ctx, p, q):
        """q is ahead of p."""
        return q.x - p.x

    @reg.predicate("vehicle")
    def moving(ctx, p):
        return p.v - 1.0

    @reg.predicate("vehicle", "number")
    def faster_than(ctx, p, limit):
        """p.v above `limit` [m/s]."""
        return p.v - limit

    @reg.signal()
    def d(ctx, v):
        """A derived signal, of no declared unit: computed from the vehicle's view."""
        return np.hypot(v.x, v.v) - 1.0

    return reg


PREDICATES = [("ahead", 2), ("moving", 1)]


# --------------------------------------------------------------------- agreement with the reference


@given(formulas(SIGNALS, DT, max_leaves=5, max_samples=6, **OPEN),
       traces(SIGNALS + VEHICLE_SIGNALS, max_length=12, nan=True))
@example(parse_formula("sqrt(a) > 1 U[0, 1] clip(b, -1 m, 1 km) > 0"),
         {"a": np.array([4.0, -1.0, np.nan]), "b": np.array([np.nan, 2.0, -3.0]),
          "x": np.zeros(3), "v": np.zeros(3)})
def test_ego_arithmetic_matches_reference(phi, trace):
    np.testing.assert_allclose(fast(phi, trace), slow(phi, trace))


@given(formulas(SIGNALS, DT, max_leaves=4, max_samples=4, quantifiers=True, **OPEN),
       vehicle_traces(SIGNALS + VEHICLE_SIGNALS, VEHICLE_SIGNALS, max_vehicles=3, max_length=8, nan=True))
@example(parse_formula("exists x: F[0.5, 0.5] x.v - ego.v > 0"),
         ({"a": np.zeros(2), "b": np.zeros(2), "x": np.zeros(2), "v": np.zeros(2)},
          {"x": np.array([[1.0, np.nan]]), "v": np.array([[3.0, np.nan]])}, np.array([[True, False]])))
def test_vehicle_signals_match_reference(phi, vt):
    ego, others, present = vt
    np.testing.assert_allclose(fast(phi, Trace(ego, others, present)), slow(phi, ego, others, present))


@settings(max_examples=examples(150))
@given(formulas(SIGNALS, DT, max_leaves=4, max_samples=4, quantifiers=True, predicates=PREDICATES,
                **{**OPEN, "vehicle_signals": VEHICLE_SIGNALS + ["d"]}),
       vehicle_traces(SIGNALS + VEHICLE_SIGNALS, VEHICLE_SIGNALS, max_vehicles=3, max_length=8))
def test_vehicle_signals_and_predicates_match_reference(phi, vt):
    """With predicates of the vehicles, and `d`, a signal the registry derives from x and v."""
    ego, others, present = vt
    reg = registry()
    got = compile_formula(phi, DT, registry=reg)(Trace(ego, others, present))
    np.testing.assert_allclose(got, slow(phi, ego, others, present, registry=reg))


@st.composite
def batches(draw):
    """1 to 3 vehicle traces (ego, others, present) of one length and one number of vehicles."""
    B, T, N = draw(st.integers(1, 3)), draw(st.integers(1, 8)), draw(st.integers(0, 3))
    one = vehicle_traces(SIGNALS + VEHICLE_SIGNALS, VEHICLE_SIGNALS, min_vehicles=N, max_vehicles=N,
                         min_length=T, max_length=T, nan=True)
    return [draw(one) for _ in range(B)]


def stack(parts):
    return {k: np.stack([p[k] for p in parts]) for k in parts[0]}


@settings(max_examples=examples(100))
@given(formulas(SIGNALS, DT, max_leaves=4, max_samples=4, quantifiers=True, **OPEN), batches())
def test_batch_equals_each_element(phi, items):
    ev = compile_formula(phi, DT)
    ego, others = stack([it[0] for it in items]), stack([it[1] for it in items])
    present = np.stack([it[2] for it in items])
    together = ev(Trace(ego, others, present))
    for i, (e, o, p) in enumerate(items):
        np.testing.assert_allclose(together[i], ev(Trace(e, o, p)))
    # The other vehicles (N, T) shared by every ego of the batch, as the planner evaluates them.
    shared = ev(Trace(ego, items[0][1], items[0][2]))
    for i, (e, _, _) in enumerate(items):
        np.testing.assert_allclose(shared[i], ev(Trace(e, items[0][1], items[0][2])))


# --------------------------------------------------------------------- the strategies themselves


@given(formulas(SIGNALS, DT, max_leaves=6, quantifiers=True, predicates=[("p", 1), ("q", 2)], **OPEN))
def test_round_trip(phi):
    assert parse(s.unparse(phi)) == phi


@given(formulas(SIGNALS, DT, max_leaves=6, quantifiers=True, **OPEN))
def test_generated_formulas_pass_the_checks(phi):
    assert formula_errors(phi, Names(Registry())) == []


@pytest.mark.parametrize("text", [
    "forall x: x.v - ego.v > 120 km/h",
    "forall x: abs(x.x - ego.x) > 2 m & min(x.v, ego.v, 3) <= max(a, -2 m/s)",
    "sqrt(a * a + b * b) < 1 km",
    "clip(-ego.v, -1 m/s^2, 1 m/s²) >= -(3 deg)",
    "G[0, 500 ms](a / b > 0.5 rad)",
    "exists>=2 y: F[1 s, 2 s] y.v > 36 km/h",
])
def test_round_trip_by_hand(text):
    f = parse(text)
    assert parse(s.unparse(f)) == f


# --------------------------------------------------------------------- hand-computed values


def both(text, signals, others=None, present=None, **kw):
    """Robustness from the compiler, after checking that the reference gives the same."""
    phi = parse_formula(text)
    trace = Trace(signals, others, present) if others is not None else signals
    got = compile_formula(phi, DT, **kw)(trace)
    np.testing.assert_allclose(got, slow(phi, signals, others, present, **kw))
    return got


def test_units_convert_to_si():
    assert parse_formula("v > 120 km/h").right == s.Num(120.0, "km/h")
    assert parse_formula("v > 120 km/h").right.si == 120 / 3.6
    v = {"v": np.array([30.0, 40.0])}
    np.testing.assert_allclose(both("v > 120 km/h", v), [30 - 120 / 3.6, 40 - 120 / 3.6])
    np.testing.assert_allclose(both("v > 33.3 m/s", v), [30 - 33.3, 40 - 33.3])
    x = {"x": np.array([900.0, 1500.0])}
    np.testing.assert_allclose(both("x < 1.2 km", x), [300.0, -300.0])
    h = {"h": np.array([0.0, math.pi / 2])}
    np.testing.assert_allclose(both("h < 90 deg", h), [math.pi / 2, 0.0], atol=1e-15)
    t = {"t": np.array([0.2, 0.7])}
    np.testing.assert_allclose(both("t <= 500 ms", t), [0.3, -0.2])


def test_interval_bound_in_milliseconds():
    assert parse_formula("G[0, 500 ms] a > 0") == parse_formula("G[0, 0.5] a > 0")
    assert parse_formula("F[1 s, 1500 ms] a > 0") == parse_formula("F[1, 1.5] a > 0")
    a = {"a": np.array([3.0, 1.0, 2.0, -1.0])}
    np.testing.assert_allclose(both("G[0, 500 ms] a > 0", a), [1.0, 1.0, -1.0, -1.0])


def test_functions_by_hand():
    a, b = np.array([-2.0, 0.0, 3.0, 1.5]), np.array([1.0, -4.0, 2.0, 1.5])
    tr = {"a": a, "b": b}
    np.testing.assert_allclose(both("abs(a) > 0", tr), [2.0, 0.0, 3.0, 1.5])
    np.testing.assert_allclose(both("min(a, b) > 0", tr), [-2.0, -4.0, 2.0, 1.5])
    np.testing.assert_allclose(both("min(a, b, 1) > 0", tr), [-2.0, -4.0, 1.0, 1.0])
    np.testing.assert_allclose(both("max(a, b) > 0", tr), [1.0, 0.0, 3.0, 1.5])
    np.testing.assert_allclose(both("max(a, b, 2) > 0", tr), [2.0, 2.0, 3.0, 2.0])
    np.testing.assert_allclose(both("clip(a, -1, 1) > 0", tr), [-1.0, 0.0, 1.0, 1.0])
    np.testing.assert_allclose(both("clip(b, a, 2) > 0", tr), [1.0, 0.0, 2.0, 1.5])
    np.testing.assert_allclose(both("abs(a - b) < 1", tr), [-2.0, -3.0, 0.0, 1.0])
    np.testing.assert_allclose(both("-abs(a) + max(a, 0) >= 0", tr), [-2.0, 0.0, 0.0, 0.0])


def test_sqrt_below_zero_is_not_observed():
    tr = {"a": np.array([4.0, 0.0, -1.0, 2.25])}
    np.testing.assert_allclose(both("sqrt(a) > 0", tr), [2.0, 0.0, np.nan, 1.5])
    # G skips the unobserved sample: [min(1, -1), min(-1), min(0.5), 0.5].
    np.testing.assert_allclose(both("G[0, 0.5] sqrt(a) > 1", tr), [-1.0, -1.0, 0.5, 0.5])
    np.testing.assert_allclose(both("sqrt(a * a) > 0", tr), [4.0, 0.0, 1.0, 2.25])


TWO = ({"vx": np.array([10.0, 10.0, 10.0])},
       {"vx": np.array([[12.0, 8.0, np.nan], [15.0, 11.0, 9.0]])})  # vehicle 0 leaves after sample 1


def test_relative_speed_under_forall():
    ego, others = TWO
    # x.vx - ego.vx: vehicle 0 [2, -2, absent], vehicle 1 [5, 1, -1].
    np.testing.assert_allclose(both("forall x: x.vx - ego.vx > 0", ego, others), [2.0, -2.0, -1.0])
    np.testing.assert_allclose(both("exists x: x.vx - ego.vx > 0", ego, others), [5.0, 1.0, -1.0])
    np.testing.assert_allclose(both("exists>=2 x: x.vx - ego.vx > 0", ego, others), [2.0, -2.0, -np.inf])
    np.testing.assert_allclose(both("forall x: x.vx - vx > 3.6 km/h", ego, others), [1.0, -3.0, -2.0])
    # A bare vx is the ego's too.
    np.testing.assert_allclose(both("forall x: x.vx > vx", ego, others), [2.0, -2.0, -1.0])


def test_nested_quantifiers_read_both_vehicles():
    ego, others = TWO
    # t=0: x=0 (12): max(12-12, 15-12) - 1 = 2; x=1 (15): max(-3, 0) - 1 = -1; min -1.
    # t=1: x=0 (8): max(0, 3) - 1 = 2; x=1 (11): max(-3, 0) - 1 = -1; min -1.
    # t=2: only vehicle 1: 0 - 1 = -1.
    np.testing.assert_allclose(both("forall x: exists y: y.vx - x.vx > 1", ego, others), [-1.0, -1.0, -1.0])
    # The largest speed difference to any vehicle, capped at 3: t0 and t1 3 for both x, t2 |9 - 9| = 0.
    np.testing.assert_allclose(both("forall x: exists y: min(abs(y.vx - x.vx), 3) > 0", ego, others),
                               [3.0, 3.0, 0.0])


def test_def_with_vehicle_signals():
    ego, others = TWO
    (d,) = parse_declarations("def faster(x) := x.vx - ego.vx > 0")
    np.testing.assert_allclose(both("forall y: faster(y)", ego, others, defs={"faster": d}), [2.0, -2.0, -1.0])
    # A def parameter bound to the ego reads the ego's signals: ego.vx - ego.vx = 0.
    np.testing.assert_allclose(both("faster(ego)", ego, others, defs={"faster": d}), [0.0, 0.0, 0.0])


def test_signal_of_an_absent_vehicle_is_no_witness():
    ego = {"vx": np.zeros(2)}
    others = {"vx": np.array([[1.0, np.nan]])}  # the one vehicle leaves after sample 0
    # t=0: G's window [0, 1] skips the unobserved sample 1: 1. t=1: no vehicle present.
    np.testing.assert_allclose(both("exists x: G[0, 0.5] x.vx > 0", ego, others), [1.0, -np.inf])
    # t=0: F's window [1, 1] holds only a sample where x is absent: NaN, so x is no witness.
    np.testing.assert_allclose(both("exists x: F[0.5, 0.5] x.vx > 0", ego, others), [-np.inf, -np.inf])
    np.testing.assert_allclose(both("forall x: F[0.5, 0.5] x.vx > 0", ego, others), [np.inf, np.inf])


def test_params_and_number_arguments_with_units():
    ego, others = TWO
    # A param in arithmetic is a plain number (SI); a predicate's number argument is converted to SI.
    np.testing.assert_allclose(both("forall x: x.vx - ego.vx > k", ego, others, params={"k": 1.0}),
                               [1.0, -3.0, -2.0])
    reg = registry()
    ego = {"v": np.array([9.0, 10.0, 12.0]), "x": np.zeros(3), "a": np.zeros(3), "b": np.zeros(3)}
    np.testing.assert_allclose(both("faster_than(ego, 36 km/h)", ego, registry=reg), [-1.0, 0.0, 2.0])


def test_derived_signal_of_every_vehicle():
    reg = registry()  # d = hypot(x, v) - 1
    ego = {"x": np.array([3.0, 0.0]), "v": np.array([4.0, 1.0])}
    others = {"x": np.array([[6.0, np.nan], [0.0, 5.0]]), "v": np.array([[8.0, np.nan], [2.0, 12.0]])}
    # d: ego [4, 0]; vehicle 0 [9, absent]; vehicle 1 [1, 12].
    np.testing.assert_allclose(both("d > 0", ego, others, registry=reg), [4.0, 0.0])
    np.testing.assert_allclose(both("forall x: x.d - ego.d > 0", ego, others, registry=reg), [-3.0, 12.0])
    np.testing.assert_allclose(both("exists x: x.d > d", ego, others, registry=reg), [5.0, 12.0])
