"""The same situation gives the same robustness from highway-env, from a plain CSV and from highD.

The situation is built by hand twice: once as highway-env vehicles (its frame: y down, lane 0
leftmost) judged by RuleMonitor, once directly in stlkit's road frame (y left, lane 0 rightmost)
and written as a plain trajectory CSV and as a highD recording, judged by `stlkit check`'s
evaluator. Three lanes 4 m wide, 1 s per sample, a no-overtaking sign at x = 150 m:

- the ego (id 1) in the middle lane at 25 m/s, closing on a car ahead at 20 m/s (R_G1 breaks);
- a car on the left lane at 20 m/s beside the ego (R_I2 breaks: faster than the traffic on the left);
- a car that drifts from the right lane into the middle one, 1 m/s sideways;
- the ego stays in the middle lane inside the zone (R_I6 breaks from x = 100 m on).
"""

import numpy as np

from stlkit.traffic.batch import with_signs
from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.monitor import check
from stlkit.traffic.plaincsv import read_plain, write_plain
from stlkit.traffic.world import Road, Scenario, Sign, Traffic
from tests.envs.conftest import highway

T = 6
RULES = ["R_G1", "R_I2", "R_I6", "R_G3"]
t = np.arange(T, dtype=float)
#: id: (x(t), highway-env y(t), speed) — the ego first, as the monitor numbers them.
MOTION = {1: (80.0 + 25.0 * t, np.full(T, 4.0), 25.0),
          2: (110.0 + 20.0 * t, np.full(T, 4.0), 20.0),
          3: (82.0 + 20.0 * t, np.full(T, 0.0), 20.0),
          4: (60.0 + 24.0 * t, 8.0 - 1.0 * t, 24.0)}


def monitored(tmp_path):
    """RuleMonitor's robustness at each of the T samples, {rule: (T,)}, and its episode."""
    from highway_env.vehicle.kinematics import Vehicle

    from stlkit.envs import RuleMonitor

    env = RuleMonitor(highway("highway-v0", lanes_count=3, vehicles_count=0), rules=RULES, no_overtaking=150.0,
                      speed_limit=22.0)
    env.reset(seed=0)
    u = env.unwrapped
    ego = u.vehicle
    others = [Vehicle(u.road, [0.0, 0.0], 0.0, 0.0) for _ in range(3)]
    u.road.vehicles = [ego, *others]
    env.restart()
    out = {r: [] for r in RULES}
    for k in range(T):  # move every vehicle to sample k by hand, then let the monitor read the road
        for v, (vid, (x, y, speed)) in zip([ego, *others], MOTION.items()):
            v.position = np.array([x[k], y[k]])
            v.heading, v.speed = 0.0, speed
            v.action = {"steering": 0.0, "acceleration": 0.0}
        for r, rho in env.record().items():
            out[r].append(rho)
    return {r: np.array(v) for r, v in out.items()}, env.episode()


def by_hand() -> Scenario:
    """The same situation written directly in stlkit's frame: y = 10 m - y_highway-env."""
    ids = np.array(list(MOTION))
    x = np.stack([m[0] for m in MOTION.values()])
    y = np.stack([10.0 - m[1] for m in MOTION.values()])  # the right road edge of highway-env is y = 10
    vx = np.stack([np.full(T, m[2]) for m in MOTION.values()])
    zeros = np.zeros_like(x)
    traffic = Traffic.from_dense(1.0, ids, np.ones_like(x, bool), np.full(4, 5.0), np.full(4, 2.0),
                                 x=x, y=y, vx=vx, vy=zeros, ax=zeros, ay=zeros, heading=zeros)
    road = Road((0.0, 4.0, 8.0, 12.0), 0.0, 10000.0, (Sign("no_overtaking", 150.0),), speed_limit=22.0)
    return Scenario(road, traffic, {"direction": 2})


def judged(scenario: Scenario) -> dict[str, np.ndarray]:
    verdicts = check(scenario, ego=[1], rule_names=RULES, params={"speed_limit": 22.0})
    return {v.rule: v.trace for v in verdicts}


def test_highway_env_vehicles_convert_to_the_hand_built_road_frame(tmp_path):
    _, episode = monitored(tmp_path)
    hand = by_hand()
    assert episode.road.lane_bounds == hand.road.lane_bounds and episode.road.signs == hand.road.signs
    a, b = episode.traffic, hand.traffic
    np.testing.assert_array_equal(a.ids, b.ids)
    for c in ("x", "y", "vx", "vy", "ax", "ay", "heading"):
        np.testing.assert_allclose(getattr(a, c), getattr(b, c), atol=1e-12, err_msg=c)


def test_the_robustness_is_the_same_from_highway_env_plain_csv_and_highd(tmp_path):
    rho, _ = monitored(tmp_path)
    # The situation breaks what it was built to break.
    assert rho["R_G1"].min() < 0 and rho["R_I2"].min() < 0 and rho["R_I6"].min() < 0 and rho["R_G3"].max() < 0
    assert rho["R_I6"][0] > 0  # the zone starts at 150 - 50 = 100 m; the ego is at 80 m

    write_plain(by_hand(), tmp_path / "hand.csv")
    plain = judged(read_plain(tmp_path / "hand.csv"))
    write_recording([by_hand()], tmp_path / "01_tracks.csv")
    (hd,) = read_recording(tmp_path / "01_tracks.csv")
    shift = hd.traffic.x[0] - by_hand().traffic.x[0]  # highD places the section in its own image frame
    highd = judged(with_signs(hd, [(150.0 + shift, None)]))
    for r in RULES:
        np.testing.assert_allclose(plain[r], rho[r], atol=1e-12, err_msg=f"plain {r}")
        np.testing.assert_allclose(highd[r], rho[r], atol=1e-9, err_msg=f"highD {r}")
        np.testing.assert_array_equal(plain[r] < 0, rho[r] < 0)
        np.testing.assert_array_equal(highd[r] < 0, rho[r] < 0)
