"""The online monitor: frame by frame it gives what `check` gives on the whole trace, with state
bounded by the rules' windows."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from stlkit.errors import UsageError
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.monitor import check
from stlkit.traffic.online import Monitor, frames
from stlkit.traffic.rulefiles import load_rules
from tests.examples import examples
from tests.recordings import generated


@functools.lru_cache(maxsize=None)
def recording(seed: int):
    config = GeneratorConfig(duration=12.0, lanes=3, density=24.0, cut_ins=0.9, congested_left=6.0, seed=seed)
    return generated(config, 1)[1]


def online(scenario, ego_id, rules=None, names=None):
    m = Monitor(rules, names, dt=scenario.traffic.dt, road=scenario.road)
    out = {name: [] for name in m.names}
    for ego, others in frames(scenario, ego_id):
        for name, value in m.step(ego, others).items():
            out[name].append(value)
    return m, {name: np.array(v) for name, v in out.items()}


@settings(max_examples=examples(3), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 3), st.floats(0.0, 1.0))
def test_the_builtin_rules_online_equal_the_offline_trace(seed, which):
    """Every frame of every built-in default rule, for an ego picked among the recording's vehicles."""
    sc = recording(seed)
    ego = int(sc.traffic.ids[min(int(which * sc.traffic.num_vehicles), sc.traffic.num_vehicles - 1)])
    m, values = online(sc, ego)
    offline = {v.rule: v for v in check(sc, load_rules(), ego=[ego])}
    for name in m.names:
        np.testing.assert_array_equal(values[name], offline[name].trace)
        assert m.so_far[name] == pytest.approx(offline[name].robustness, abs=0) or np.isnan(offline[name].robustness)


def test_a_long_ego_among_many_passing_vehicles_never_mixes_two_in_a_slot():
    sc = recording(1)
    ego = int(sc.traffic.ids[np.argmax(sc.traffic.count)])
    m, values = online(sc, ego, names=["R_G1"])
    np.testing.assert_array_equal(values["R_G1"], check(sc, load_rules(), ego=[ego], rule_names=["R_G1"])[0].trace)
    passing = len(set().union(*(set(o["id"].tolist()) for _, o in frames(sc, ego))))
    assert (m._slot_ids >= 0).sum() < passing  # slots were reused
    assert m._others.shape[2] == m._window["R_G1"] == 77  # O[0, 3 s] at 25 Hz, one more for P, the newest frame


def test_a_highd_recording_online_uses_its_recorded_boxes(tmp_path):
    """Read back from highD, the rows carry the drone's boxes: the monitor takes them as footprints."""
    from stlkit.traffic.highd import read_recording, write_recording

    write_recording(generated(GeneratorConfig(duration=12.0, seed=4, cut_ins=0.9, density=24.0), 1),
                    tmp_path / "01_tracks.csv")
    sc = read_recording(tmp_path / "01_tracks.csv")[1]
    assert sc.traffic.box is not None
    for ego in sc.traffic.ids[[0, sc.traffic.num_vehicles // 2]]:
        m = Monitor(dt=sc.traffic.dt, road=sc.road, rotated=False)
        values = {name: [] for name in m.names}
        for e, others in frames(sc, int(ego)):
            for name, v in m.step(e, others).items():
                values[name].append(v)
        for v in check(sc, load_rules(), ego=[int(ego)]):
            np.testing.assert_array_equal(values[v.rule], v.trace)


RULES = """
rule SOON "a bounded future window" (test):
    G(F[0, 0.2 s](speed > 25 m/s) | lane >= 1)
rule FIRST "judged at the first frame" (test):
    F[0.4 s, 0.8 s](speed > 20 m/s)
rule AGO "a past window inside a quantifier" (test):
    G(forall x: O[0.2 s, 1 s](x.speed > ego.speed) -> in_front_of(ego, x) | !in_front_of(ego, x))
rule OPEN "an unbounded past window of the ego" (test):
    G(O(speed > 18.3 m/s) -> speed > 18.1 m/s)
rule EVER "unbounded past windows of every vehicle, one opening late" (test):
    G(forall x: H[0.4 s, inf](!left_of(x, ego)) | O(cut_in(x, ego)) | speed > 28 m/s)
rule NESTED "an unbounded window under a bounded one" (test):
    G(O[0, 0.4 s](H(lane >= 1)) | P(speed > 29 m/s))
rule LOOKS_AHEAD "an unbounded past window of an operand that looks ahead" (test):
    G(O(F[0, 0.2 s](speed > 30 m/s)) -> speed > 0 m/s)
rule SINCE "an unbounded since of every vehicle" (test):
    G(forall x: left_of(x, ego) -> !cut_in(x, ego) S[0.2 s, inf] (speed > 18.2 m/s))
rule MIXED "an unbounded window of the ego and every vehicle together" (test):
    G(forall x: H(speed > 18.2 m/s | !left_of(x, ego)) | O(speed < 17 m/s & in_front_of(x, ego)) | lane >= 1)
rule EVENTUALLY "an unbounded future window" (test):
    G(F(speed > 30 m/s) | lane >= 0)
"""


@pytest.fixture(scope="module")
def rules(tmp_path_factory):
    path = tmp_path_factory.mktemp("rules") / "online.stl"
    path.write_text(RULES)
    return load_rules(path)


def test_a_future_window_is_reported_once_it_has_closed(rules):
    sc = recording(2)
    ego = int(sc.traffic.ids[np.argmax(sc.traffic.count)])
    m, values = online(sc, ego, rules, ["SOON", "AGO"])
    assert m.delay == {"SOON": 5, "AGO": 0}  # 0.2 s at 25 Hz
    offline = {v.rule: v.trace for v in check(sc, rules, ego=[ego], rule_names=["SOON", "AGO"])}
    a = values["SOON"]
    assert np.isnan(a[:5]).all()
    np.testing.assert_array_equal(a[5:], offline["SOON"][:-5])  # frame t's value arrives at t + 5
    np.testing.assert_array_equal(values["AGO"], offline["AGO"])


def test_a_rule_of_another_form_is_judged_frame_by_frame_as_check_judges_it(rules):
    sc = recording(0)
    ego = int(sc.traffic.ids[np.argmax(sc.traffic.count)])
    m, values = online(sc, ego, rules, ["FIRST"])
    assert m.delay == {"FIRST": 20}  # 0.8 s at 25 Hz
    trace = check(sc, rules, ego=[ego], rule_names=["FIRST"])[0].trace
    assert np.isnan(values["FIRST"][:20]).all()
    np.testing.assert_array_equal(values["FIRST"][20:], trace[:-20])


@settings(max_examples=examples(4), deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.integers(0, 3), st.floats(0.0, 1.0))
@example(seed=2, which=0.9375)  # SINCE: the ego's psi before a vehicle appears counts for it
def test_unbounded_past_windows_keep_running_values_equal_to_the_offline_trace(rules, seed, which):
    """O and H since the first frame, of the ego and of every vehicle (whose slots are reused as
    vehicles pass), one that opens 0.4 s back, one under a bounded window, an unbounded S of
    every vehicle and windows of the ego and a vehicle together (where a vehicle's past before it
    appeared is unobserved but the ego's is not): every frame as `check` gives it, with state
    that does not grow with the history."""
    sc = recording(seed)
    ego = int(sc.traffic.ids[min(int(which * sc.traffic.num_vehicles), sc.traffic.num_vehicles - 1)])
    names = ["OPEN", "EVER", "NESTED", "SINCE", "MIXED"]
    m, values = online(sc, ego, rules, names)
    assert m.delay == dict.fromkeys(names, 0)
    assert m._window == {"OPEN": 1, "EVER": 1, "NESTED": 11, "SINCE": 1, "MIXED": 1}  # O[0, 0.4 s] at 25 Hz, the newest frame
    for v in check(sc, rules, ego=[ego], rule_names=names):
        np.testing.assert_array_equal(values[v.rule], v.trace, err_msg=v.rule)


def test_a_long_ego_keeps_each_passing_vehicles_running_value_apart(rules):
    sc = recording(1)
    ego = int(sc.traffic.ids[np.argmax(sc.traffic.count)])
    names = ["OPEN", "EVER", "NESTED", "SINCE"]
    m, values = online(sc, ego, rules, names)
    for v in check(sc, rules, ego=[ego], rule_names=names):
        np.testing.assert_array_equal(values[v.rule], v.trace, err_msg=v.rule)
        assert (v.trace < 0).any() and (v.trace > 0).any(), v.rule  # each rule both kept and broken here
    passing = len(set().union(*(set(o["id"].tolist()) for _, o in frames(sc, ego))))
    assert (m._slot_ids >= 0).sum() < passing  # slots were reused, their running values started afresh


@pytest.mark.parametrize("name", ["SINCE", "MIXED"])
def test_with_a_window_of_the_newest_frame_only_a_vehicle_keeps_its_slot_from_frame_to_frame(rules, name):
    """Monitored alone, these rules keep one frame (K = 1): a vehicle seen at the previous frame
    must still keep its slot and its running values."""
    sc = recording(1)
    ego = int(sc.traffic.ids[np.argmax(sc.traffic.count)])
    m, values = online(sc, ego, rules, [name])
    assert m._K == 1
    trace = check(sc, rules, ego=[ego], rule_names=[name])[0].trace
    np.testing.assert_array_equal(values[name], trace)
    assert (trace < 0).any() and (trace > 0).any()


@pytest.mark.parametrize("name, why", [("LOOKS_AHEAD", "its unbounded Once reads an operand that looks into the future"),
                                       ("EVENTUALLY", "past reach 0, future reach inf")])
def test_a_window_that_online_monitoring_cannot_keep_is_refused(rules, name, why):
    with pytest.raises(UsageError, match=f"rule {name} has a window inside it that online monitoring cannot keep "
                                         f"\\({why}"):
        Monitor(rules, [name], dt=0.04, road=recording(0).road)


def test_a_frame_without_a_field_is_refused():
    m = Monitor(dt=0.04, road=recording(0).road)
    with pytest.raises(UsageError, match="the ego lacks 'length'"):
        m.step({"x": 0.0, "y": 1.0, "vx": 30.0, "vy": 0.0, "width": 1.8})
    ego = {"x": 0.0, "y": 1.0, "vx": 30.0, "vy": 0.0, "length": 4.5, "width": 1.8}
    with pytest.raises(UsageError, match="the other vehicles lack 'id'"):
        m.step(ego, {k: np.array([v]) for k, v in ego.items()})
    with pytest.raises(UsageError, match=r"the other vehicles' 'x' has shape \(3,\); expected one value per id \(2\)"):
        m.step(ego, {"id": np.array([3, 4]), **{k: np.array([v, v]) for k, v in ego.items()}, "x": np.zeros(3)})
    with pytest.raises(UsageError, match="distinct ids"):
        m.step(ego, {"id": np.array([3, 3]), **{k: np.array([v, v]) for k, v in ego.items()}})


def test_a_lone_ego_is_monitored_with_heading_and_accelerations_filled_in():
    m = Monitor(dt=0.04, road=recording(0).road, names=["R_G1", "R_I2", "R_I6"])
    out = m.step({"x": 10.0, "y": 1.8, "vx": 30.0, "vy": 0.0, "length": 4.5, "width": 1.8})
    assert out == {"R_G1": 1.0, "R_I2": 1.0, "R_I6": 1.0}  # no one around, no sign: +inf, clipped
