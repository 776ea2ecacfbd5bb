"""The compiled evaluator agrees with the textbook semantics, and the identities of STL hold."""

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from stlkit.lang import syntax as s
from stlkit.lang.compile import compile_formula, nth_largest
from stlkit.lang.parser import parse_formula
from stlkit.lang.registry import Registry, Trace
from stlkit.testing import formulas, traces, vehicle_traces
from tests.examples import examples
from tests.reference import Reference

SIGNALS = ["a", "b"]
DT = 0.5


def fast(phi, trace, **kw):
    return compile_formula(phi, DT, **kw)(trace)


def slow(phi, trace, **kw):
    return Reference(trace, dt=DT, **kw).trace(phi)


@given(formulas(SIGNALS, DT, max_leaves=5, max_samples=6), traces(SIGNALS, max_length=16, nan=True))
@example(parse_formula("a > 0 U[0, 1] b > 0"), {"a": np.array([1.0, np.nan, 2.0]), "b": np.array([np.nan] * 3)})
@example(parse_formula("G[0.5, 1] a > 0"), {"a": np.array([1.0, np.nan, np.nan, 2.0]), "b": np.zeros(4)})
def test_vectorised_matches_reference(phi, trace):
    np.testing.assert_allclose(fast(phi, trace), slow(phi, trace))


def vehicle_registry() -> Registry:
    reg = Registry()

    @reg.predicate("vehicle", "vehicle")
    def close(ctx, p, q):
        """p and q within 2 of each other."""
        return 2.0 - np.abs(p.x - q.x)

    @reg.predicate("vehicle", "vehicle")
    def ahead(ctx, p, q):
        """q is ahead of p."""
        return q.x - p.x

    @reg.predicate("vehicle")
    def fast_(ctx, p):
        return p.v - 1.0

    return reg


PREDICATES = [("close", 2), ("ahead", 2), ("fast_", 1)]


@given(formulas(SIGNALS, DT, max_leaves=4, max_samples=4, predicates=PREDICATES, quantifiers=True),
       vehicle_traces(["x", "v", "a", "b"], ["x", "v"], max_vehicles=4, max_length=10))
def test_quantifiers_match_reference(phi, vt):
    ego, others, present = vt
    reg = vehicle_registry()
    got = compile_formula(phi, DT, registry=reg)(Trace(ego, others, present))
    want = Reference(ego, others, present, dt=DT, registry=reg).trace(phi)
    np.testing.assert_allclose(got, want)


@given(formulas(SIGNALS, DT, max_leaves=4, max_samples=5), st.integers(1, 3), st.integers(1, 12), st.data())
def test_batch_equals_each_element(phi, B, T, data):
    batch = {k: np.array([data.draw(traces([k], T, T))[k] for _ in range(B)]) for k in SIGNALS}
    together = fast(phi, batch)
    for i in range(B):
        np.testing.assert_allclose(together[i], fast(phi, {k: v[i] for k, v in batch.items()}))


@given(vehicle_traces(["x", "v"], ["x", "v"], max_vehicles=3, max_length=8), st.integers(1, 3))
def test_quantified_batch_equals_each_element(vt, B):
    ego, others, present = vt
    phi = parse_formula("G[0, 1](forall y: close(ego, y) -> F[0, 1] exists z: ahead(y, z))")
    reg = vehicle_registry()
    shift = np.arange(B)[:, None]
    stacked = Trace({k: v + shift for k, v in ego.items()},
                    {k: np.stack([v + i for i in range(B)]) for k, v in others.items()},
                    np.stack([present] * B))
    together = compile_formula(phi, DT, registry=reg)(stacked)
    for i in range(B):
        one = Trace({k: v + i for k, v in ego.items()}, {k: v + i for k, v in others.items()}, present)
        np.testing.assert_allclose(together[i], compile_formula(phi, DT, registry=reg)(one))


# --------------------------------------------------------------------- identities

plain = formulas(SIGNALS, DT, max_leaves=4, max_samples=5)
full_traces = traces(SIGNALS, max_length=20)


@given(plain, full_traces)
def test_negation_flips_sign(phi, trace):
    np.testing.assert_allclose(fast(s.Not(phi), trace), -fast(phi, trace))


@given(plain, full_traces, st.integers(0, 4), st.integers(0, 4))
def test_eventually_is_not_always_not(phi, trace, a, w):
    lo, hi = a * DT, (a + w) * DT
    lhs = fast(s.Eventually(lo, hi, phi), trace)
    np.testing.assert_allclose(lhs, fast(s.Not(s.Always(lo, hi, s.Not(phi))), trace))


@given(plain, full_traces, st.integers(0, 4), st.integers(0, 4))
def test_once_is_not_historically_not(phi, trace, a, w):
    lo, hi = a * DT, (a + w) * DT
    lhs = fast(s.Once(lo, hi, phi), trace)
    np.testing.assert_allclose(lhs, fast(s.Not(s.Historically(lo, hi, s.Not(phi))), trace))


@given(plain, traces(SIGNALS, min_length=1, max_length=20), st.integers(0, 3), st.integers(0, 3),
       st.integers(0, 3), st.integers(0, 3))
def test_nested_always_adds_windows(phi, trace, a, w1, c, w2):
    b, d = a + w1, c + w2
    nested = s.Always(a * DT, b * DT, s.Always(c * DT, d * DT, phi))
    flat = s.Always((a + c) * DT, (b + d) * DT, phi)
    T = len(trace["a"])
    got, want = fast(nested, trace), fast(flat, trace)
    # The identity holds where the outer window is not clipped by the end of the trace: past the
    # end, G[c, d] of an empty window is +inf, which the nested form can see and the flat cannot.
    valid = np.arange(T) + b <= T - 1
    np.testing.assert_allclose(got[valid], want[valid])


@given(plain, full_traces, st.integers(0, 4), st.one_of(st.none(), st.integers(0, 4)))
def test_eventually_is_true_until(phi, trace, a, w):
    hi = math.inf if w is None else (a + w) * DT
    np.testing.assert_allclose(fast(s.Eventually(a * DT, hi, phi), trace),
                               fast(s.Until(a * DT, hi, s.Const(True), phi), trace))


@given(plain, full_traces, st.integers(0, 4), st.one_of(st.none(), st.integers(0, 4)))
def test_once_is_true_since(phi, trace, a, w):
    hi = math.inf if w is None else (a + w) * DT
    np.testing.assert_allclose(fast(s.Once(a * DT, hi, phi), trace),
                               fast(s.Since(a * DT, hi, s.Const(True), phi), trace))


# --------------------------------------------------------------------- hand-computed values


def test_hand_computed_values():
    v = np.array([10, 20, 35, 25, 40, 10.0])
    np.testing.assert_allclose(fast("G[0, 1](a < 30)", {"a": v}), [-5, -5, -10, -10, -10, 20])
    np.testing.assert_allclose(fast("a > 20 U[0, 1.5] a > 38", {"a": v}), [-10, 0, 2, 2, 2, -28])
    np.testing.assert_allclose(fast("P a > 0", {"a": v}), [np.inf, 10, 20, 35, 25, 40])
    np.testing.assert_allclose(fast("X a > 0", {"a": v}), [20, 35, 25, 40, 10, np.inf])
    np.testing.assert_allclose(fast("H(a > 15)", {"a": v}), [-5, -5, -5, -5, -5, -5])
    np.testing.assert_allclose(fast("F[1, 1.5] a > 0", {"a": v}), [35, 40, 40, 10, -np.inf, -np.inf])


def test_absent_vehicle_never_satisfies_vacuously():
    reg = vehicle_registry()
    ego = {"x": np.zeros(4), "v": np.zeros(4)}
    others = {"x": np.array([[5.0, 5.0, 5.0, np.nan]]), "v": np.ones((1, 4))}
    rho = compile_formula("exists y: G[1, 1.5] ahead(ego, y)", DT, registry=reg)(Trace(ego, others))
    # t=0: the window [2, 3] sees y at sample 2. t=1: the window [3, 3] holds only a sample where y
    # is absent, so y is no witness. t=2: the window runs past the end of the trace and is empty,
    # so G holds (judged on what was observed). t=3: y is absent, no vehicle is left.
    np.testing.assert_allclose(rho, [5, -np.inf, np.inf, -np.inf])


def test_exists_at_least_is_nth_largest():
    reg = vehicle_registry()
    ego = {"x": np.zeros(2), "v": np.zeros(2)}
    others = {"x": np.array([[1.0, 1.0], [4.0, np.nan], [2.0, 3.0]]), "v": np.ones((3, 2))}
    rho = compile_formula("exists>=2 y: ahead(ego, y)", DT, registry=reg)(Trace(ego, others))
    np.testing.assert_allclose(rho, [2.0, 1.0])
    rho3 = compile_formula("exists>=3 y: ahead(ego, y)", DT, registry=reg)(Trace(ego, others))
    np.testing.assert_allclose(rho3, [1.0, -np.inf])


@settings(max_examples=examples(200), deadline=None)
@given(st.integers(1, 7), st.integers(1, 8), st.integers(1, 5), st.data())
def test_nth_largest_counts_ties_like_a_sort(n, vehicles, samples, data):
    """The selection behind exists>=n equals the n-th entry of a descending sort, ties and -inf included."""
    vehicles = max(vehicles, n)
    cells = st.sampled_from([-np.inf, -1.0, 0.0, 0.5, 2.0, np.inf])  # few values: many ties
    values = np.array(data.draw(st.lists(cells, min_size=2 * vehicles * samples, max_size=2 * vehicles * samples)))
    values = values.reshape(2, vehicles, samples)
    expected = [[sorted(values[b, :, t], reverse=True)[n - 1] for t in range(samples)] for b in range(2)]
    np.testing.assert_array_equal(nth_largest(values.copy(), n), np.array(expected))


# --------------------------------------------------------------------- a shared history


def _split(trace: Trace, k: int) -> tuple[Trace, Trace]:
    """The first k samples and the rest of a trace."""
    part = lambda sl: Trace({n: v[..., sl] for n, v in trace.signals.items()},  # noqa: E731
                            {n: v[..., sl] for n, v in trace.others.items()},
                            None if trace.present is None else trace.present[..., sl])
    return part(slice(None, k)), part(slice(k, None))


@given(formulas(SIGNALS, DT, max_leaves=5, max_samples=5, predicates=PREDICATES, quantifiers=True),
       vehicle_traces(["x", "v", "a", "b"], ["x", "v"], max_vehicles=3, min_length=2, max_length=12, nan=True),
       st.data())
def test_a_shared_history_gives_the_values_of_the_joined_trace(phi, vt, data):
    """Where no past operator's operand looks ahead, evaluating the continuation with the history
    passed separately equals evaluating history and continuation joined, sample for sample; the
    history's state serves any number of continuations."""
    from stlkit.lang.horizon import shares_history
    from stlkit.lang.semantics import Names

    reg = vehicle_registry()
    if not shares_history(phi, DT, Names(reg)):
        return
    ego, others, present = vt
    whole = Trace(ego, others, present)
    k = data.draw(st.integers(1, whole.length - 1))
    history, rest = _split(whole, k)
    ev = compile_formula(phi, DT, registry=reg)
    state = ev.history(history)
    for _ in range(2):  # the second call reuses what the first computed over the history
        np.testing.assert_array_equal(ev(rest, history=state), ev(whole)[..., k:])
