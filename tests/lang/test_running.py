"""Running values of unbounded past windows: a trace evaluated one newest frame at a time, on a
window of the last K frames, gives the offline evaluator's value at every frame."""

import dataclasses
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from stlkit.lang import syntax as s
from stlkit.lang.compile import compile_formula
from stlkit.lang.horizon import future_reach, past_reach, unbounded_past_looking_ahead
from stlkit.lang.parser import parse_formula
from stlkit.lang.registry import Trace
from stlkit.lang.running import Running
from stlkit.lang.semantics import Names
from stlkit.testing import formulas, vehicle_traces
from tests.lang.test_semantics import DT, PREDICATES, SIGNALS, vehicle_registry


def frame_by_frame(ev, whole: Trace, K: int) -> np.ndarray:
    """The evaluator's value at each frame f, from the window of frames f - K + 1 .. f alone."""
    running = Running(K)
    S = whole.present.shape[-2]
    out = []
    for f in range(whole.length):  # the monitor's loop over frames
        part = slice(max(0, f - K + 1), f + 1)
        window = Trace({n: v[..., part] for n, v in whole.signals.items()},
                       {n: v[..., part] for n, v in whole.others.items()}, whole.present[..., part])
        running.begin(f, S, np.arange(S) if f == 0 else np.zeros(0, dtype=np.int64))
        out.append(ev(window, running=running)[..., -1])
    return np.stack(out, axis=-1)


def with_an_absent_vehicle(ego, others, present) -> Trace:
    """The trace with one more vehicle that is never there: two slots at least, as the monitor keeps."""
    others = {n: np.concatenate([v, np.full((1, v.shape[-1]), np.nan)]) for n, v in others.items()}
    present = np.concatenate([present, np.zeros((1, present.shape[-1]), dtype=bool)])
    return Trace(ego, others, present)


def wrapped(f: s.Formula, k: int, op, lo: float) -> s.Formula:
    """f with its k-th subformula (pre-order, modulo their number) inside op[lo, inf]."""
    nodes = []

    def collect(node):
        nodes.append(node)
        for name in ("child", "left", "right", "body"):
            if isinstance(getattr(node, name, None), s.Formula):
                collect(getattr(node, name))

    collect(f)
    target = nodes[k % len(nodes)]

    def rebuild(node):
        if node is target:
            return op(lo, math.inf, node)
        parts = {name: rebuild(getattr(node, name)) for name in ("child", "left", "right", "body")
                 if isinstance(getattr(node, name, None), s.Formula)}
        return dataclasses.replace(node, **parts) if parts else node

    return rebuild(f)


unbounded = st.builds(wrapped, formulas(SIGNALS, DT, max_leaves=4, max_samples=3, predicates=PREDICATES,
                                        quantifiers=True),
                      st.integers(0, 50), st.sampled_from([s.Once, s.Historically]), st.sampled_from([0.0, DT, 2 * DT]))


def since(f: s.Formula, g: s.Formula, lo: float) -> s.Formula:
    return s.Since(lo, math.inf, f, g)


unbounded_since = st.builds(since, formulas(SIGNALS, DT, max_leaves=3, max_samples=3, predicates=PREDICATES,
                                            quantifiers=True),
                            formulas(SIGNALS, DT, max_leaves=3, max_samples=3, predicates=PREDICATES, quantifiers=True),
                            st.sampled_from([0.0, DT, 2 * DT]))


@given(st.one_of(unbounded, unbounded_since, formulas(SIGNALS, DT, max_leaves=5, max_samples=4, predicates=PREDICATES,
                                                      quantifiers=True)),
       vehicle_traces(["x", "v", "a", "b"], ["x", "v"], max_vehicles=3, min_length=1, max_length=12, nan=True))
def test_running_values_give_the_offline_value_at_every_frame(phi, vt):
    """Random formulas, one of their subformulas (under quantifiers and temporal operators too) put
    inside an unbounded O or H, and unbounded S of random operands: each frame's value from its
    window and the running values equals the offline value."""
    reg = vehicle_registry()
    names = Names(reg)
    K = past_reach(phi, DT, names, running=True)
    if future_reach(phi, DT, names) > 0 or math.isinf(K) or unbounded_past_looking_ahead(phi, DT, names):
        return  # what the monitor refuses, or reports late
    whole = with_an_absent_vehicle(*vt)
    ev = compile_formula(phi, DT, registry=reg)
    np.testing.assert_array_equal(frame_by_frame(ev, whole, int(K) + 1), ev(whole))


def test_a_hand_computed_history_of_once_and_historically():
    a = np.array([-1.0, 2.0, np.nan, -3.0, 0.5, -4.0])
    whole = with_an_absent_vehicle({"a": a, "b": np.zeros(6)}, {"x": np.zeros((1, 6)), "v": np.zeros((1, 6))},
                                   np.ones((1, 6), dtype=bool))
    reg = vehicle_registry()
    for text, expected in [("O(a > 0)", [-1, 2, 2, 2, 2, 2]),
                           ("H(a > 0)", [-1, -1, -1, -3, -3, -4]),
                           ("O[1, inf](a > 0)", [-math.inf, -1, 2, 2, 2, 2]),  # empty at the first frame
                           ("H[2, inf](a > 0)", [math.inf, math.inf, -1, -1, -1, -3])]:
        ev = compile_formula(parse_formula(text), 1.0, registry=reg)
        np.testing.assert_array_equal(ev(whole), expected, err_msg=text)
        np.testing.assert_array_equal(frame_by_frame(ev, whole, 1), expected, err_msg=text)
