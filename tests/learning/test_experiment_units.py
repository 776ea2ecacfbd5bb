"""The experiment's parts from hand-made numbers: where the R_I6 value starts to fall, the choice of
the critics' weight, and the page and pictures written from them.

No training and no driving: every input is a small dict or array written here, every expected
number worked out by hand.
"""

import numpy as np
import pytest

from stlkit.learning.experiment import WITHOUT, _plain, choose_weight, selection_without, shipped_seed
from stlkit.learning.heatmap import Grid, fall_start, lane_rows
from stlkit.learning.report import markdown, write_markdown
from stlkit.traffic.world import Dense, Road, Sign

ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 420.0, (Sign("no_overtaking", 300.0),))
CENTRES = (1.875, 5.625, 9.375)

# --------------------------------------------------------------------------- fall_start


def value_grid():
    """V along each lane's centre row, x = 0, 10, ..., 350 m, the sign at 300 m.

    Far before the sign (x < 200 m) the left lane (row 2) is 10 where the sign is out of the critic's 250 m sight (x < 50 m), then swings
    about 10 (median 10), then falls by 1 per 10 m to 0 at the sign, and to -100 past it; the
    middle lane stays at 10 up to 240 m, then 9.05, 8.95, 8.5; the right lane stays at 5 up to
    270 m, then 4.5, 3.9, 3.5 (and -100 past the sign).
    """
    x = np.arange(0.0, 351.0, 10.0)
    left = np.where(x < 200, 10.0 + 0.2 * np.cos(np.pi * x / 10) * (x >= 50), 10.0 - (x - 200) / 10)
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
    near = Grid(grid.x[grid.x >= 50], grid.y)  # the sign is seen from 250 m: 50 m is the farthest in sight
    with pytest.raises(ValueError, match="250 m before the sign"):
        fall_start(v[:, grid.x >= 50], ROAD, near, 300.0)


# --------------------------------------------------------------------------- choose_weight


def fake_driving(monkeypatch, counts, driven=None):
    """Episodes whose outcome is looked up in `counts`: weight -> list of (ego-at-fault collision, broken
    rules, goal reached) per training case; each weight driven is appended to `driven`."""
    def drive_cases(name, cases, critics=None, weight=0.0, horizon=None):
        assert name == "learned"
        if driven is not None:
            driven.append(weight)
        return [{"collision": fault, "ego_at_fault": fault, "goal_reached": goal,
                 "robustness": {r: -0.1 if r in broken else 0.1 for r in ("R_G1", "R_I6", "R_I2")}}
                for fault, broken, goal in counts[weight]]

    monkeypatch.setattr("stlkit.learning.experiment.drive_cases", drive_cases)
    return ["case 0", "case 1"]


CRITICS = {"R_I2": "c2", "R_I6": "c6", "R_G1": "c1"}
OK = (False, (), True)


def test_the_weight_with_the_fewest_ego_at_fault_collisions_wins(monkeypatch):
    train = fake_driving(monkeypatch, {0.0: [(True, (), True), OK], 3.0: [(False, ("R_G1", "R_I6"), True), OK],
                                       10.0: [(True, (), True), (True, (), True)]})
    w, table = choose_weight(CRITICS, train, (0.0, 3.0, 10.0))
    assert w == 3.0
    assert table["3.0"] == {"ego_at_fault_collisions": 0, "R_G1": 1, "R_I6": 1, "R_I2": 0, "goal_missed": 0,
                            "episodes": 2}
    assert table["10.0"]["ego_at_fault_collisions"] == 2


def test_then_the_rule_book_order_then_goals_then_the_smallest_weight(monkeypatch):
    counts = {0.0: [(False, ("R_G1",), True), OK], 3.0: [(False, ("R_I6",), True), OK],
              10.0: [(False, ("R_I2",), True), (False, ("R_I2",), True)],
              30.0: [(False, ("R_I2",), True), (False, ("R_I2",), True)],
              100.0: [(False, ("R_I2",), False), (False, ("R_I2",), True)]}
    train = fake_driving(monkeypatch, counts)
    # R_G1 outranks R_I6 outranks R_I2; 10 and 30 tie, 100 misses a goal: the smallest of the tie wins.
    assert choose_weight(CRITICS, train, (0.0, 3.0, 10.0, 30.0, 100.0))[0] == 10.0
    assert choose_weight(CRITICS, train, (100.0, 30.0, 10.0, 3.0, 0.0))[0] == 10.0
    assert choose_weight(CRITICS, train, (0.0, 3.0))[0] == 3.0


def test_the_seed_shipped_is_the_one_best_on_the_training_cases():
    def counts(fault=0, g1=0, i6=0, i2=0, missed=0):
        return {"ego_at_fault_collisions": fault, "R_G1": g1, "R_I6": i6, "R_I2": i2, "goal_missed": missed}

    def run(weight, **c):
        return {"weight": weight, "selection": {str(float(weight)): counts(**c), "0.0": counts(fault=9)}}

    runs = {0: run(0.0, fault=9), 1: run(100, g1=5, i6=13), 2: run(100, g1=5, i6=15), 3: run(10, g1=4, i6=30)}
    assert shipped_seed(runs) == 3  # R_G1 first
    runs[3] = run(10, g1=5, i6=13, missed=1)
    assert shipped_seed(runs) == 1  # then R_I6, R_I2, the goals
    runs[3] = run(10, g1=5, i6=13)
    assert shipped_seed(runs) == 1  # a tie: the smallest seed


def test_no_critic_may_be_chosen(monkeypatch):
    train = fake_driving(monkeypatch, {0.0: [OK, OK], 3.0: [(False, ("R_I2",), True), OK]})
    assert choose_weight(CRITICS, train, (0.0, 3.0))[0] == 0.0



def test_w0_is_asked_last_and_its_counts_are_computed_once_for_every_seed(monkeypatch, tmp_path):
    driven, asked = [], []
    train = fake_driving(monkeypatch, {0.0: [OK, (False, ("R_I6",), True)], 3.0: [OK, OK]}, driven)
    for seed in range(3):  # three seeds, one folder
        w, table = choose_weight(CRITICS, train, (0.0, 3.0),
                                 without=lambda: asked.append(len(driven)) or selection_without(tmp_path, train))
        assert w == 3.0 and table["0.0"]["R_I6"] == 1 and list(table) == ["0.0", "3.0"]
    assert driven == [3.0, 0.0, 3.0, 3.0]  # w = 0 driven once, by the first seed, after its other weights
    assert asked == [1, 3, 4]
    assert (tmp_path / WITHOUT).exists()


# --------------------------------------------------------------------------- the report


def results():
    """A results dict as the experiment writes it, from hand-made episodes of two seeds."""
    from dataclasses import dataclass

    from stlkit.learning.outcomes import summarise, targets

    @dataclass
    class Case:
        name: str
        kind: str
        family: bool = False

    def ep(i6=False, fault=False):
        return {"robustness": {"R_G1": 0.1, "R_I6": -0.1 if i6 else 0.1, "R_I2": 0.1}, "collision": fault,
                "ego_at_fault": fault, "goal_reached": True, "termination": "goal"}

    held = [Case(f"truck_and_sign {i}", "truck_and_sign", True) for i in range(4)] + [Case("window 1", "free")]
    ref = [ep(True), ep(True), ep(True), ep(), ep()]
    baselines = {"baseline": ref, "rulebook": ref, "keep_right": ref, "oracle": [ep()] * 5}
    fore = {"windows": {r: {"critic": {"auc": 0.8}, "baseline": {"auc": 0.6}, "positives": 4, "negatives": 9}
                        for r in ("R_G1", "R_I6", "R_I2")}}
    truck = {"learned (2 s)": {"robustness": {"R_I6": 0.05}, "termination": "goal", "collision": False,
                               "ego_at_fault": False}}
    runs = {s: {"episodes": [ep(s == 0), ep(), ep(), ep(), ep(fault=s == 1)], "weight": 10.0, "foresight": fore,
                "truck_and_sign": truck, "wall_s": {"training": 120.0, "evaluation": 30.0}} for s in (0, 1)}
    summary = summarise(baselines, runs, held)
    return {"config": {"scenarios": 2, "members": 8, "truck_members": 8, "steps": 256, "seed": 3, "seeds": [0, 1], "jobs": 2,
                       "highd": None, "target": "boolean"},
            "cases": {"truck_and_sign": {"train": 4, "held_out": 4}, "free": {"train": 1, "held_out": 1}},
            "shipped_seed": 0, "summary": summary, "targets": targets(summary, total_s=600.0),
            "seeds": {"0": {"training": {"R_I6": {"updates": 1, "late_explained_variance": 0.5,
                                                  "steps_per_second": 99.0, "wall_s": 60.0}}}},
            "heatmaps": {"R_I6": {"file": "heatmap_R_I6.png", "value_range": [-3.0, 1.0],
                                  "robustness_range": [-0.5, 0.25]}},
            "timings": {"cases_s": 30.0, "seeds_and_baselines_s": 600.0},
            "machine": {"cpu_cores": 2, "jobs": 2, "processor": "x86_64", "torch": "2.13.0", "torch_threads": 1,
                        "numpy": "2.0", "python": "3.12.1"}}


def rows(text, first):
    """The table rows of the page whose first cell is `first`."""
    return [line for line in text.splitlines() if line.startswith(f"| {first} |")]


def test_the_report_holds_the_numbers_given(tmp_path):
    r = results()
    text = markdown(r, figures="pictures")
    assert text.startswith("# Experiment results\n")
    assert ("`stlkit experiment --out DIR --scenarios 2 --members 8 --truck-members 8 --steps 256 --seed 3 "
            "--seeds 0,1 --jobs 2`" in text)
    assert rows(text, "truck_and_sign") == ["| truck_and_sign | 4 | 4 |",  # the cases, then broken by kind
                                            "| truck_and_sign | 4 | 0 / 3 / 0 / 0 | 0 / 3 / 0 / 0 | 0 / 3 / 0 / 0 | 0 / 0 / 0 / 0 "
                                            "| 0 / 0.5 / 0 / 0 |"]
    for t in r["targets"]:  # every target a row of the page, as results.json has it
        assert rows(text, t["target"]) == [f"| {t['target']} | {'yes' if t['met'] else '**no**'} | {t['detail']} |"]
    # The learned planner keeps 5 of the 6 foresight-required episodes (3 per seed), the rule-book none.
    assert rows(text, "R_I6")[0].startswith("| R_I6 | 3 | truck_and_sign 3 | 5 / 6 (83.3 % [43.6, 97.0]) | 0: 2, 1: 3 |")
    assert rows(text, "rulebook")[0].startswith("| rulebook | 0 / 5 (0.0 % [0.0, 43.4]) | 3 / 5 (60.0 %")
    assert rows(text, "no overtaking: rightmost lane")[0].startswith("| no overtaking: rightmost lane | 1 / 10 | 6 / 10 "
                                                                     "| 0 | 5 | 0.0625 |")
    assert "Chosen weights: seed 0: 10, seed 1: 10." in text
    assert rows(text, "0") == ["| 0 | kept (+0.050) |",  # truck and sign, training, wall times of seed 0
                               "| 0 | R_I6 | 1 | 0.500 | 99 | 1.0 min |", "| 0 | 2.0 min | 0.5 min |"]
    assert "![truck and sign](pictures/truck_and_sign.png)" in text
    assert write_markdown(r, tmp_path / "results.md", figures="pictures").read_text() == text


def test_a_resumed_runs_time_is_a_lower_bound_that_meets_no_budget():
    from stlkit.learning.outcomes import BUDGET_S, targets

    summary = results()["summary"]
    time_target = lambda **k: targets(summary, **k)[-1]  # noqa: E731
    assert time_target(total_s=BUDGET_S)["met"] and time_target(total_s=BUDGET_S)["detail"] == "90.0 min"
    assert not time_target(total_s=BUDGET_S + 1)["met"]
    bound = time_target(total_s=600.0, at_least=True, jobs=2)
    assert not bound["met"]  # 10 min at least: the whole run may still have taken longer than 90
    assert bound["detail"].startswith("at least 10.0 min: the run was resumed") and "over 2 process(es)" in bound["detail"]
    text = markdown({**results(), "resumed": True}, figures="pictures")
    assert "The run was stopped and resumed, so its whole wall time is unknown" in text


def test_timings_written_before_a_run_could_be_resumed_read_as_a_whole_run():
    from stlkit.learning.experiment import _timings

    assert _timings({"cases_s": 30.0, "seeds_and_baselines_s": 600.0}) == \
        {"seconds": {"cases_s": 30.0, "seeds_and_baselines_s": 600.0}, "total_s": 630.0, "resumed": False}
    stored = {"seconds": {"cases_s": 1.0, "stages_in_one_process_s": 8.0}, "total_s": 5.0, "resumed": True}
    assert _timings(stored) == stored


def test_critics_found_trained_add_their_own_training_time():
    from stlkit.learning.experiment import training_found

    def run(stage_s, *phases):
        return {"wall_s": {"training": stage_s}, "training": {f"R{k}": {"wall_s": w} for k, w in enumerate(phases)}}

    # seed 0 trained its critics in its stage (the stage took the phases' time and some more); seed 1
    # found them trained (200 s + 250 s, from their folders); seed 2 found one without its time
    assert training_found({0: run(460.0, 200.0, 250.0)}) == 0.0
    assert training_found({0: run(460.0, 200.0, 250.0), 1: run(0.2, 200.0, 250.0)}) == pytest.approx(449.8)
    assert training_found({2: run(0.0, None, 120.0)}) == 120.0
    assert training_found({2: run(0.0, float("nan"), 120.0)}) == 120.0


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


def test_a_rules_critic_trains_in_the_windows_and_its_own_families():
    from dataclasses import dataclass

    from stlkit.learning.experiment import Case, training_traffic

    @dataclass
    class Road:
        signs: tuple = ("a sign",)

        def with_signs(self, signs):
            return Road(signs)

    @dataclass
    class Recording:
        road: Road

    @dataclass
    class Window:  # the part of a TrainingScenario that training_traffic reads
        scenario: Recording

    window = Case("window 0", "dense", False, Window(Recording(Road())))
    truck = Case("truck_and_sign 0", "truck_and_sign", False, "truck", True)
    cut = Case("cut_in 0", "cut_in", False, "cut", True)
    slow = Case("slow_left_queue 0", "slow_left_queue", False, "slow", True)
    traffic = {rule: training_traffic([window, truck, cut, slow], rule) for rule in ("R_I6", "R_G1", "R_I2", None)}
    assert all(t[0] == Recording(Road(())) for t in traffic.values())  # the window, its sign taken away
    assert traffic["R_I6"][1:] == ["truck"] and traffic["R_G1"][1:] == ["cut"] and traffic["R_I2"][1:] == ["slow"]
    assert traffic[None][1:] == ["truck", "cut", "slow"]


def test_stored_numbers_keep_their_sign():
    """A rule broken by a hair stays broken in the stored episodes: the verdicts are counted from them."""
    assert _plain({"R_I6": -2.8669399796399377e-08, "R_G1": 0.05292867035332352, "zero": 0.0, "nan": np.nan}) == \
        {"R_I6": -2.86694e-08, "R_G1": 0.052929, "zero": 0.0, "nan": None}
    assert _plain(np.float64(-4e-7)) < 0 and _plain(1234.5678915) == 1234.567892 and _plain((1, np.int64(2))) == [1, 2]
