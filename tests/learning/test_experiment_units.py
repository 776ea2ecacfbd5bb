"""The experiment's verdicts from hand-made numbers: where the R_I6 value starts to fall, each target
at its boundary, the choice of the critics' weight, and the page and pictures written from them.

No training and no driving: every input is a small dict or array written here, every expected
number worked out by hand.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from stlkit.learning.experiment import choose_weight, targets
from stlkit.learning.heatmap import Grid, fall_start, lane_rows
from stlkit.learning.report import markdown, write_markdown
from stlkit.traffic.world import Dense, Road, Sign

ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 420.0, (Sign("no_overtaking", 300.0),))
CENTRES = (1.875, 5.625, 9.375)

# --------------------------------------------------------------------------- fall_start


def value_grid():
    """V along each lane's centre row, x = 0, 10, ..., 350 m, the sign at 300 m.

    Far before the sign (x < 200 m, beyond the critic's 100 m sight) the left lane (row 2) swings
    about 10 (median 10), then falls by 1 per 10 m to 0 at the sign, and to -100 past it; the
    middle lane stays at 10 up to 240 m, then 9.05, 8.95, 8.5; the right lane stays at 5 up to
    270 m, then 4.5, 3.9, 3.5 (and -100 past the sign).
    """
    x = np.arange(0.0, 351.0, 10.0)
    left = np.where(x < 200, 10.0 + 0.2 * np.cos(np.pi * x / 10), 10.0 - (x - 200) / 10)
    left[x > 300] = -100.0
    middle = np.select([x <= 240, x == 250, x == 260], [10.0, 9.05, 8.95], 8.5)
    right = np.select([x <= 270, x == 280, x == 290, x == 300], [5.0, 4.5, 3.9, 3.5], -100.0)
    return Grid(x, np.array(CENTRES)), np.stack([right, middle, left])


def test_fall_starts_at_a_tenth_of_the_left_lanes_drop():
    grid, v = value_grid()
    assert lane_rows(ROAD, grid).tolist() == [0, 1, 2]
    f = fall_start(v, ROAD, grid, 300.0)
    # The left lane's level is 10 (the median far before the sign), its lowest before the sign 0:
    # a drop of 10 (what lies past the sign does not count), a tenth of it 1. Left lane: first
    # below 10 - 1 = 9 at 220 m (9 at 210 m is not below). Middle: first below 9 at 260 m. Right:
    # its own level 5, first below 5 - 1 = 4 at 290 m (the right lane's own drop plays no part).
    assert f["sign_x"] == 300.0 and f["left_lane_drop"] == pytest.approx(10.0)
    lanes = f["lanes"]
    assert {k: lanes[k]["x"] for k in lanes} == {0: 290.0, 1: 260.0, 2: 220.0}
    assert {k: lanes[k]["before_sign_m"] for k in lanes} == {0: 10.0, 1: 40.0, 2: 80.0}
    assert {k: lanes[k]["level"] for k in lanes} == {0: 5.0, 1: 10.0, 2: pytest.approx(10.0)}
    assert {k: lanes[k]["lowest_before_sign"] for k in lanes} == {0: 3.5, 1: 8.5, 2: 0.0}


def test_a_lane_that_never_falls_far_enough_has_no_fall():
    grid, v = value_grid()
    v = v.copy()
    v[0] = np.where(grid.x <= 300, 5.0 - 0.09 * (grid.x >= 250), -100.0)  # a dip of 0.9 < 1
    f = fall_start(v, ROAD, grid, 300.0)
    assert f["lanes"][0]["x"] is None and f["lanes"][0]["before_sign_m"] is None
    assert f["lanes"][2]["x"] == 220.0
    # A flat left lane: no drop, so no lane falls.
    flat = np.tile(np.linspace(1.0, 0.0, len(grid.x)), (3, 1))
    flat[2] = 7.0
    assert all(lane["x"] is None for lane in fall_start(flat, ROAD, grid, 300.0)["lanes"].values())


def test_fall_start_needs_the_grid_to_reach_beyond_the_critics_sight():
    grid, v = value_grid()
    near = Grid(grid.x[grid.x >= 200], grid.y)
    with pytest.raises(ValueError, match="100 m before the sign"):
        fall_start(v[:, grid.x >= 200], ROAD, near, 300.0)


# --------------------------------------------------------------------------- targets


def summary(episodes=20, i6=0, g1=0, collisions=0):
    return {"episodes": episodes, "collisions": collisions,
            "rules": {"R_I6": {"violations": i6}, "R_G1": {"violations": g1}, "R_I2": {"violations": 0}}}


def evaluation(base=None, learned=None):
    return {"summary": {"baseline": base or summary(), "learned": learned or summary()}}


def fall_maps(left, right):
    return {"R_I6": {"fall": {"lanes": {0: {"before_sign_m": right}, 1: {"before_sign_m": None},
                                        2: {"before_sign_m": left}}}}}


def training(g1=0.95, i6=0.95, i2=0.75):
    return {rule: {"late_explained_variance": ev, "final_explained_variance": ev - 0.01}
            for rule, ev in (("R_G1", g1), ("R_I6", i6), ("R_I2", i2))}


def target(out, start):
    (t,) = [t for t in out if t["target"].startswith(start)]
    return t


def met(start, ev=None, maps=None, train=None):
    return target(targets(ev or evaluation(), maps if maps is not None else {}, train or {}), start)["met"]


@pytest.mark.parametrize("baseline, learned, ok", [(10, 5, True), (10, 6, False), (11, 5, True), (11, 6, False),
                                                   (0, 0, True), (0, 1, False), (1, 0, True), (2, 1, True)])
def test_r_i6_target_is_at_most_half_the_baselines_violations(baseline, learned, ok):
    ev = evaluation(summary(i6=baseline), summary(i6=learned))
    assert met("R_I6 violations", ev) is ok
    assert target(targets(ev, {}, {}), "R_I6 violations")["detail"] == f"{learned} vs {baseline} of 20 held-out episodes"


@pytest.mark.parametrize("key, start", [("g1", "no more R_G1"), ("collisions", "no more collisions")])
def test_no_more_r_g1_violations_and_collisions_than_the_baseline(key, start):
    assert met(start, evaluation(summary(**{key: 3}), summary(**{key: 3})))
    assert met(start, evaluation(summary(**{key: 3}), summary(**{key: 2})))
    assert not met(start, evaluation(summary(**{key: 3}), summary(**{key: 4})))
    assert target(targets(evaluation(summary(**{key: 3}), summary(**{key: 4})), {}, {}), start)["detail"] == "4 vs 3"


def test_the_value_must_fall_15_m_before_the_detection_range():
    # The zone begins 50 m before the sign; the value must start to fall 15 m earlier: 65 m.
    assert met("R_I6 value starts to fall", maps=fall_maps(65.0, 10.0))
    assert met("R_I6 value starts to fall", maps=fall_maps(120.0, None))
    assert not met("R_I6 value starts to fall", maps=fall_maps(64.9, 10.0))
    assert not met("R_I6 value starts to fall", maps=fall_maps(None, 10.0))
    t = target(targets(evaluation(), fall_maps(64.9, 10.0), {}), "R_I6 value starts to fall")
    assert t["target"].startswith("R_I6 value starts to fall >= 65 m before the sign")
    assert t["detail"] == "left lane: 64.9 m before the sign"


def test_the_left_lane_must_fall_earlier_than_the_right():
    start = "R_I6 value lower in the left lane earlier"
    assert met(start, maps=fall_maps(80.0, 10.0))
    assert met(start, maps=fall_maps(80.0, None))  # the right lane never falls
    assert not met(start, maps=fall_maps(80.0, 80.0))
    assert not met(start, maps=fall_maps(10.0, 80.0))
    assert not met(start, maps=fall_maps(None, 10.0))
    assert target(targets(evaluation(), fall_maps(80.0, None), {}), start)["detail"] == \
        "left 80.0 m, right never before the sign"


@pytest.mark.parametrize("rule, need", [("R_G1", 0.9), ("R_I6", 0.9), ("R_I2", 0.7)])
def test_explained_variance_targets(rule, need):
    key = {"R_G1": "g1", "R_I6": "i6", "R_I2": "i2"}[rule]
    start = f"{rule} explained variance"
    assert met(start, train=training(**{key: need}))
    assert not met(start, train=training(**{key: need - 0.001}))
    assert not met(start, train=training(**{key: float("nan")}))
    t = target(targets(evaluation(), {}, training(**{key: need})), start)
    assert t["target"] == f"{rule} explained variance >= {need} at the end of its phase"


def test_the_targets_present_are_those_with_numbers():
    # Without heatmaps and training, only the held-out counts; with all, also the fall and the curves.
    assert [t["target"].split()[0:2] for t in targets(evaluation(), {}, {})] == \
        [["R_I6", "violations"], ["no", "more"], ["no", "more"]]
    every = targets(evaluation(), fall_maps(80.0, 10.0), training())
    assert all(t["met"] for t in every)
    assert [t["target"].split()[0] for t in every[3:]] == ["R_I6", "R_I6", "R_G1", "R_I6", "R_I2"]


# --------------------------------------------------------------------------- choose_weight


def fake_driving(monkeypatch, counts):
    """Planners that are just their weight, and episodes whose outcome is looked up in `counts`:
    weight -> list of (collision, broken rules) per training window."""
    monkeypatch.setattr("stlkit.planner.plan.baseline",
                        lambda critics=(): SimpleNamespace(weight=critics[0][1] if critics else 0.0))

    def drive(planner, scenario, index, name, *args, **kw):
        collision, broken = counts[planner.weight][index]
        return SimpleNamespace(collision=collision, violated={r: r in broken for r in ("R_G1", "R_I6", "R_I2")})

    monkeypatch.setattr("stlkit.learning.evaluation.drive", drive)
    return [(0, "window 0"), (1, "window 1")]


CRITICS = {"R_I2": "c2", "R_I6": "c6", "R_G1": "c1"}
OK = (False, ())


def test_the_weight_with_the_fewest_collisions_wins(monkeypatch):
    train = fake_driving(monkeypatch, {0.0: [OK, OK], 0.1: [(True, ()), OK], 0.3: [(False, ("R_G1", "R_I6")), OK],
                                       1.0: [(True, ()), (True, ())]})
    w, table = choose_weight(CRITICS, train, (0.1, 0.3, 1.0), log=lambda s: None)
    assert w == 0.3
    assert table == {"0.0": {"collisions": 0, "R_G1": 0, "R_I6": 0, "R_I2": 0},
                     "0.1": {"collisions": 1, "R_G1": 0, "R_I6": 0, "R_I2": 0},
                     "0.3": {"collisions": 0, "R_G1": 1, "R_I6": 1, "R_I2": 0},
                     "1.0": {"collisions": 2, "R_G1": 0, "R_I6": 0, "R_I2": 0}}


def test_then_the_rule_book_order_then_the_smallest_weight(monkeypatch):
    # No collisions anywhere. 0.1 breaks R_G1 once; 0.3 breaks R_I6 once; 1.0 and 3.0 break R_I2
    # twice each: R_G1 outranks R_I6 outranks R_I2, so 1.0 and 3.0 tie, and the smaller wins.
    counts = {0.0: [OK, OK], 0.1: [(False, ("R_G1",)), OK], 0.3: [(False, ("R_I6",)), OK],
              1.0: [(False, ("R_I2",)), (False, ("R_I2",))], 3.0: [(False, ("R_I2",)), (False, ("R_I2",))]}
    train = fake_driving(monkeypatch, counts)
    assert choose_weight(CRITICS, train, (0.1, 0.3, 1.0, 3.0), log=lambda s: None)[0] == 1.0
    assert choose_weight(CRITICS, train, (3.0, 1.0, 0.3, 0.1), log=lambda s: None)[0] == 1.0
    # Without 1.0 and 3.0: R_I6 once beats R_G1 once.
    assert choose_weight(CRITICS, train, (0.1, 0.3), log=lambda s: None)[0] == 0.3


def test_the_baseline_is_only_a_reference(monkeypatch):
    # The baseline (w = 0) drives best, but only a critic weight can be chosen.
    train = fake_driving(monkeypatch, {0.0: [OK, OK], 0.3: [(False, ("R_I2",)), OK], 1.0: [(True, ()), OK]})
    lines = []
    w, table = choose_weight(CRITICS, train, (0.3, 1.0), log=lines.append)
    assert w == 0.3 and set(table) == {"0.0", "0.3", "1.0"}
    assert lines[0] == "  weight 0: collisions 0, R_G1 0, R_I6 0, R_I2 0"


# --------------------------------------------------------------------------- the report


def rules_block(violations, share, ci, rho, rho_ci, broken):
    return {"violations": violations, "violation_share": share, "violation_share_ci": ci,
            "mean_min_robustness": rho, "mean_min_robustness_ci": rho_ci, "mean_violation_s": broken}


def planner_summary(i6, collisions, goal, back):
    return {"episodes": 10,
            "rules": {"R_G1": rules_block(1, 0.1, [0.0, 0.3], 0.05, [0.01, 0.09], 0.4),
                      "R_I6": rules_block(i6, i6 / 10, [0.1, 0.7], -0.0123, [-0.03, 0.01], 2.5),
                      "R_I2": rules_block(0, 0.0, [0.0, 0.0], 0.2, [0.2, 0.2], None)},
            "collisions": collisions, "collision_share_ci": [0.0, 0.2], "goal_reached": goal,
            "mean_time_to_goal_s": 21.34, "mean_time_to_goal_ci": [20.0, 22.5],
            "terminations": {"goal": goal, "timeout": 10 - goal},
            "R_I6_back_in_lane": {"returned": back, "returned_mean_m": 42.5, "returned_ci": [30.0, 55.0],
                                  "stayed": 10 - back, "not_back": 0, "no_sign": 0}}


def results(steps=256, highd=None):
    return {
        "config": {"seed": 3, "scenarios": 50, "steps": steps, "highd": highd},
        "scenarios": {"count": 50, "train": 40, "held_out": 10, "kinds": {"free": {"train": 16, "held_out": 4},
                                                                          "slow_left": {"train": 6, "held_out": 2}}},
        "training": {"R_I2": {"updates": 40, "final_explained_variance": 0.812, "late_explained_variance": 0.75,
                              "final_episode_reward_mean": 123.45, "steps_per_second": 85.0, "wall_s": 120.0,
                              "trained_weight": 0.1},
                     "R_G1": {"updates": 40, "final_explained_variance": None, "late_explained_variance": None,
                              "final_episode_reward_mean": None, "steps_per_second": None, "wall_s": None,
                              "trained_weight": 0.1}},
        "critic_weight": {"chosen": 0.3, "on_training_windows": {
            "0.0": {"collisions": 0, "R_G1": 2, "R_I6": 9, "R_I2": 1},
            "0.3": {"collisions": 0, "R_G1": 1, "R_I6": 2, "R_I2": 3},
            "1.0": {"collisions": 1, "R_G1": 0, "R_I6": 0, "R_I2": 0}}},
        "evaluation": {"summary": {"baseline": planner_summary(7, 0, 9, 3), "learned": planner_summary(2, 1, 8, 6)},
                       "comparison": {"rulebook": "interstate", "order": [["R_G1"], ["R_I6"], ["R_I2"]],
                                      "better": 5, "equal": 4, "worse": 1}},
        "truck_and_sign": {"baseline": {"termination": "goal", "duration": 18.04, "lane_status": "not_back",
                                        "back_in_lane": None, "robustness": {"R_I6": -0.0425, "R_G1": 0.1, "R_I2": 0.2},
                                        "violation_s": {"R_I6": 3.25}},
                           "learned": {"termination": "goal", "duration": 19.5, "lane_status": "returned",
                                       "back_in_lane": 61.25, "robustness": {"R_I6": 0.1325, "R_G1": 0.05,
                                                                             "R_I2": 0.2},
                                       "violation_s": {"R_I6": 0.0}}},
        "heatmaps": {"R_I6": {"file": "heatmap_R_I6.png",
                              "fall": {"threshold": 0.1, "left_lane_drop": 12.345,
                                       "lanes": {"0": {"before_sign_m": None}, "1": {"before_sign_m": 70.4},
                                                 "2": {"before_sign_m": 85.0}}}},
                     "R_G1": {"file": "heatmap_R_G1.png", "traffic": {"vehicles": 17, "lanes": 3},
                              "value_range": [-3.21, 45.6], "robustness_range": [-0.5, 0.25]}},
        "targets": [{"target": "R_I6 violations of the learned planner at most half the baseline's", "met": True,
                     "detail": "2 vs 7 of 10 held-out episodes"},
                    {"target": "no more collisions", "met": False, "detail": "1 vs 0"}],
        "timings": {"scenarios_s": 30.0, "training_s": 600.0, "figures_s": None},
        "machine": {"cpu_cores": 2, "processor": "x86_64", "torch": "2.13.0", "torch_threads": 1,
                    "numpy": "2.0", "python": "3.12.1"},
    }


def rows(text, first):
    """The table rows of the page whose first cell is `first`."""
    return [line for line in text.splitlines() if line.startswith(f"| {first} |")]


def test_the_report_tables_hold_the_numbers_given():
    text = markdown(results())
    assert text.startswith("# Experiment results\n")
    assert "Seed 3; 50 windows of 40 s of generated highD-format traffic" in text
    assert "40 to train on, 10 held out. 256 environment steps per training phase" in text
    assert "`stlkit experiment --out DIR --scenarios 50 --steps 256 --seed 3`" in text
    assert "**Smaller than the paper's set-up:** 256 steps per phase instead of 20 000" in text
    assert rows(text, "free") == ["| free | 16 | 4 |"] and rows(text, "slow_left") == ["| slow_left | 6 | 2 |"]
    # Targets: met or **no**, with their numbers.
    assert rows(text, "R_I6 violations of the learned planner at most half the baseline's") == \
        ["| R_I6 violations of the learned planner at most half the baseline's | yes | 2 vs 7 of 10 held-out episodes |"]
    assert rows(text, "no more collisions") == ["| no more collisions | **no** | 1 vs 0 |"]
    # Training: numbers to three places, reward and speed to one, wall time in minutes; – where unknown.
    assert rows(text, "R_I2") == ["| R_I2 | 40 | 0.812 | 0.750 | 123.5 | 85.0 | 2.0 min |"]
    assert rows(text, "R_G1") == ["| R_G1 | 40 | – | – | – | – | – |"]
    # The weight table: the baseline labelled, the chosen weight in bold.
    assert "The weight w = **0.3** was chosen on the 40 training windows" in text
    assert "The critics trained with w = 0.1." in text
    assert rows(text, "0 (baseline)") == ["| 0 (baseline) | 0 | 2 | 9 | 1 |"]
    assert rows(text, "**0.3**") == ["| **0.3** | 0 | 1 | 2 | 3 |"]
    assert rows(text, "1") == ["| 1 | 1 | 0 | 0 | 0 |"]


def test_the_report_held_out_rows():
    text = markdown(results())
    tail = "| -0.0123 [-0.0300, +0.0100] | 2.5 |"
    assert rows(text, "R_I6 (no overtaking: rightmost lane)") == [
        f"| R_I6 (no overtaking: rightmost lane) | baseline | 7 / 10 | 70 % [10, 70] % {tail}",
        f"| R_I6 (no overtaking: rightmost lane) | learned | 2 / 10 | 20 % [10, 70] % {tail}"]
    assert rows(text, "R_I2 (not faster than the left)")[0].endswith("| 0 / 10 | 0 % [0, 0] % | +0.2000 "
                                                                     "[+0.2000, +0.2000] | – |")
    assert rows(text, "learned")[0] == (
        "| learned | 1 [0, 20] % | 8 / 10 | 21.3 [+20.0, +22.5] | goal 8, timeout 2 | returned 6 times, on average "
        "42.5 m before [+30.0, +55.0]; stayed 4, not back 0, sign not reached 0 |")
    assert ("Rule-book comparison (interstate: R_G1 > R_I6 > R_I2), learned against baseline, episode by episode: "
            "**better 5, equal 4, worse 1**.") in text


def test_the_report_truck_heatmaps_and_times():
    text = markdown(results(), figures="pictures")
    assert rows(text, "baseline")[-1] == ("| baseline | goal after 18.0 s | -0.0425 | 3.2 s | +0.1000 | +0.2000 "
                                          "| not back by the sign |")
    assert rows(text, "learned")[-1] == ("| learned | goal after 19.5 s | +0.1325 | 0.0 s | +0.0500 | +0.2000 "
                                         "| returned, 61.2 m before the sign |")
    assert "![truck and sign](pictures/truck_and_sign.png)" in text
    assert "![R_I6 heatmap](pictures/heatmap_R_I6.png)" in text
    assert ("Where V starts to fall (by more than 10 % of the left lane's drop of 12.35 from its level far before "
            "the sign): lane 0: never; lane 1: 70 m before the sign; lane 2: 85 m before the sign.") in text
    assert "17 vehicles in view, 3 lanes. V in [-3.2, 45.6], ρ in [-0.500, +0.250]." in text
    assert "On 2 CPU cores (x86_64), torch 2.13.0 on 1 thread(s), numpy 2.0, Python 3.12.1" in text
    assert rows(text, "scenarios") == ["| scenarios | 0.5 min |"]
    assert rows(text, "training") == ["| training | 10.0 min |"]
    assert rows(text, "figures") == ["| figures | – |"]


def test_the_report_of_a_full_run_on_recordings(tmp_path):
    r = results(steps=20000, highd="/data/highD/data")
    text = markdown(r)
    assert "Smaller than the paper's set-up" not in text
    assert "real highD recordings (`data`)" in text and "--steps 20000 --seed 3 --highd data`" in text
    path = write_markdown(r, tmp_path / "results.md")
    assert path.read_text() == text


# --------------------------------------------------------------------------- the figures


def png(path):
    import matplotlib.pyplot as plt

    return plt.imread(path)[..., :3]  # (H, W, 3) floats in [0, 1]


def near(img, colour, tol=0.06):
    """Mask of the pixels within `tol` of an RGB colour."""
    from matplotlib.colors import to_rgb

    return (np.abs(img - np.array(to_rgb(colour))).max(axis=-1) < tol)


def test_curves_draw_one_colour_per_rule(tmp_path):
    import pandas as pd

    from stlkit.learning.figures import curves

    frames = {"R_G1": pd.DataFrame({"step": [256, 512, 768], "explained_variance": [0.1, 0.5, 0.9]}),
              "R_I6": pd.DataFrame(), "R_I2": pd.DataFrame({"step": [256], "other": [1.0]})}
    path = curves(frames, "explained_variance", "explained variance", tmp_path / "ev.png")
    img = png(path)
    assert img.shape == (432, 840, 3)  # 7 x 3.6 inches at 120 dpi
    assert near(img, "tab:red").sum() > 200  # R_G1's curve
    assert near(img, "tab:blue").sum() == 0 and near(img, "tab:green").sum() == 0  # no data, no curve


def viridis_ends(img):
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return near(img, cmap(0.0)[:3], 0.08), near(img, cmap(1.0)[:3], 0.08)


def test_heatmap_pair_puts_value_on_top_and_robustness_below(tmp_path):
    from stlkit.learning.figures import heatmap_pair

    grid = Grid.over(ROAD, dx=10.0, dy=0.75)
    X, Y = len(grid.x), len(grid.y)
    value = np.tile(np.linspace(0.0, 1.0, X), (Y, 1))  # rising along the road
    rho = value[:, ::-1].copy()  # falling along it
    path = heatmap_pair(value, rho, ROAD, grid, "a title", tmp_path / "h.png", zone_start=250.0,
                        falls={0: None, 1: 200.0, 2: 150.0})
    img = png(path)
    assert img.shape == (624, 1200, 3)  # 10 x 5.2 inches at 120 dpi
    H = img.shape[0]
    cols = np.arange(img.shape[1])
    for half, rising in ((slice(0, H // 2), True), (slice(H // 2, H), False)):
        purple, yellow = viridis_ends(img[half])
        assert purple.sum() > 1000 and yellow.sum() > 1000
        # Low values purple, high yellow: where they lie along x (the colour bars are narrow).
        px, yx = (np.median(cols[np.nonzero(m)[1]]) for m in (purple, yellow))
        assert (yx > px) == rising, (half, px, yx)
    red = near(img, "red", 0.1)
    assert red[: H // 2].sum() > 10 and red[H // 2:].sum() == 0  # the fall marks, on the value only


def test_heatmap_pair_without_falls_has_no_marks(tmp_path):
    from stlkit.learning.figures import heatmap_pair

    grid = Grid.over(ROAD, dx=10.0, dy=0.75)
    value = np.random.default_rng(0).random((len(grid.y), len(grid.x)))
    img = png(heatmap_pair(value, value, ROAD, grid, "t", tmp_path / "h.png"))
    assert near(img, "red", 0.1).sum() == 0


def test_trajectories_draw_both_planners_and_the_zone(tmp_path):
    from stlkit.learning.figures import trajectories

    x = np.linspace(0.0, 200.0, 101)
    paths = {"baseline": (x, np.full_like(x, 5.625)), "learned": (x, np.interp(x, [0, 100, 150], [5.625, 5.625,
                                                                                                   1.875]))}
    T = 101
    others = Dense(np.array([7]), 0, np.array([50.0 + 10.0 * np.arange(T) * 0.1]), np.full((1, T), 1.875),
                   np.full((1, T), 10.0), np.zeros((1, T)), np.zeros((1, T)), np.zeros((1, T)), np.zeros((1, T)),
                   np.array([22.0]), np.array([2.5]), np.ones((1, T), bool))
    path = trajectories(ROAD, paths, others, 0.1, "truck", tmp_path / "t.png", zone=(150.0, 300.0))
    img = png(path)
    assert img.shape == (384, 1320, 3)  # 11 x 3.2 inches at 120 dpi
    assert near(img, "tab:red").sum() > 200 and near(img, "tab:blue").sum() > 200
    # The zone: orange at 15 % over white.
    from matplotlib.colors import to_rgb

    zone = 0.85 * np.ones(3) + 0.15 * np.array(to_rgb("orange"))
    assert near(img, tuple(zone), 0.03).sum() > 1000
