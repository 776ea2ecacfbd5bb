"""The fleet monitor: every vehicle of a frame judged as the ego, each as `check` judges it."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlkit.errors import UsageError
from stlkit.traffic.fleet import Fleet, fleet_frames
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.monitor import check
from stlkit.traffic.rulefiles import load_rules
from tests.examples import examples
from tests.recordings import SHORT_WARM_UP, generated


def recording(seed: int):
    config = GeneratorConfig(duration=5.0, lanes=3, density=24.0, cut_ins=0.9, congested_left=6.0, seed=seed, warm_up=SHORT_WARM_UP)
    return generated(config, 1)[1]


def fleet_traces(scenario, names=None, rotated=True) -> tuple[Fleet, dict[str, dict[int, np.ndarray]]]:
    """Each rule's values by vehicle id over the frames the vehicle is present in."""
    f = Fleet(load_rules(), names, dt=scenario.traffic.dt, road=scenario.road, rotated=rotated)
    out: dict[str, dict[int, list]] = {name: defaultdict(list) for name in f.names}
    for frame in fleet_frames(scenario):
        for name, values in f.step(frame).items():
            for i, v in zip(frame["id"].tolist(), values.tolist()):
                out[name][i].append(v)
    return f, {name: {i: np.array(v) for i, v in by.items()} for name, by in out.items()}


@settings(max_examples=examples(2), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 3))
def test_every_vehicle_of_every_frame_gets_what_check_gives_it(seed):
    sc = recording(seed)
    f, values = fleet_traces(sc)
    verdicts = check(sc, load_rules())
    assert {v.ego for v in verdicts} == set(sc.traffic.ids.tolist())
    for v in verdicts:
        np.testing.assert_array_equal(values[v.rule][v.ego], v.trace)


def test_a_frame_of_one_vehicle_and_an_empty_frame():
    sc = recording(0)
    f = Fleet(load_rules(), ["R_G1", "R_I6"], dt=sc.traffic.dt, road=sc.road)
    alone = {"id": np.array([7]), "x": np.array([100.0]), "y": np.array([1.9]), "vx": np.array([25.0]),
             "vy": np.array([0.0]), "length": np.array([4.5]), "width": np.array([1.8])}
    out = f.step(alone)
    assert out["R_G1"].shape == (1,) and out["R_G1"][0] == 1.0  # nobody ahead: the forall holds vacuously
    assert {k: v.shape for k, v in f.step({}).items()} == {"R_G1": (0,), "R_I6": (0,)}


@pytest.mark.parametrize("rule, why", [
    ('rule F1 "ahead" (test):\n    G(F[0, 1](speed > 10))\n', "a future window"),
    ('rule O1 "ever" (test):\n    G(O(speed > 10) -> speed > 0)\n', "an unbounded past window"),
])
def test_a_rule_a_fleet_cannot_keep_is_refused(tmp_path, rule, why):
    path = tmp_path / "r.stl"
    path.write_text(rule)
    name = rule.split()[1]
    with pytest.raises(UsageError, match=why):
        Fleet(load_rules(path), [name], dt=0.04, road=recording(0).road)


def test_a_highd_recording_is_judged_with_its_recorded_boxes(tmp_path):
    """Read back from highD, the rows carry the drone's boxes: the fleet takes them as footprints."""
    from stlkit.traffic.highd import read_recording, write_recording

    write_recording(generated(GeneratorConfig(duration=5.0, seed=4, cut_ins=0.9, density=24.0, warm_up=SHORT_WARM_UP), 1),
                    tmp_path / "01_tracks.csv")
    sc = read_recording(tmp_path / "01_tracks.csv")[1]
    assert sc.traffic.box is not None
    _, values = fleet_traces(sc, rotated=False)
    for v in check(sc, load_rules()):
        np.testing.assert_array_equal(values[v.rule][v.ego], v.trace)
