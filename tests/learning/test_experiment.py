"""The experiment: a tiny run end to end, the statistics against hand examples, the scenario set."""

import json
from collections import Counter

import numpy as np
import pytest

from stlkit.learning.evaluation import Episode, back_in_rightmost_lane, bootstrap, rulebook_comparison
from stlkit.learning.experiment_set import LEAD, build_generated, plan_windows
from stlkit.traffic.world import Road

FIGURES = ("heatmap_R_I2.png", "heatmap_R_I6.png", "heatmap_R_G1.png", "truck_and_sign.png")


@pytest.fixture(scope="module", autouse=True)
def windows_simulated_once():
    """Every run of the experiment generates its windows' traffic, and this module runs it several
    times over the same windows: the test run's recordings (`tests.recordings`) simulate each once."""
    from stlkit.learning import experiment_set
    from tests.recordings import generated

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(experiment_set, "generate_recording", generated)
        yield


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Four windows, two truck-and-sign cases, two seeds, one short rollout of training per phase: every
    stage of the experiment, in well under a minute."""
    from stlkit.learning.experiment import ExperimentConfig, run

    out = tmp_path_factory.mktemp("experiment")
    config = ExperimentConfig(out=out, scenarios=4, members=0, truck_members=2, steps=64, seed=3, seeds=(0, 1),
                              weights=(0.0, 3.0), selection=2)
    lines = []
    results = run(config, log=lines.append)
    return out, config, results, lines


# Both tests of the tiny experiment run in one test process, which computes the fixture once.
@pytest.mark.slow
@pytest.mark.xdist_group("tiny_experiment")
def test_tiny_experiment_writes_results_and_figures(tiny):
    out, config, results, lines = tiny
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk == results
    assert set(results) >= {"config", "cases", "summary", "targets", "seeds", "baselines", "learned", "heatmaps",
                            "timings"}
    n = results["summary"]["episodes"]
    assert n == sum(v["held_out"] for v in results["cases"].values()) == 2 + 1  # half the windows, one truck case
    for name in ("baseline", "rulebook", "keep_right", "oracle"):
        assert [e["case"] for e in results["baselines"][name]] == [e["case"] for e in results["learned"]["0"]]
    for s in ("0", "1"):
        seed = results["seeds"][s]
        assert seed["weight"] in (0.0, 3.0) and set(seed["selection"]) == {"0.0", "3.0"}
        assert set(seed["training"]) == {"R_I2", "R_I6", "R_G1"}
        assert (out / "seeds" / s / "critics" / "R_I6" / "critic.pt").exists()
    i6 = results["summary"]["comparison"]["R_I6"]
    assert i6["pooled"]["n"] == 2 * n and set(i6["per_seed"]) == {"0", "1"}
    assert all(isinstance(t["met"], bool) and t["detail"] for t in results["targets"])
    for name in FIGURES:
        assert (out / "figures" / name).stat().st_size > 1000
    text = (out / "results.md").read_text()
    for t in results["targets"]:  # every target a row of the page, as results.json has it
        assert f"| {t['target']} | {'yes' if t['met'] else '**no**'} | {t['detail']} |" in text
    assert any(line.startswith("seed 1: weight") for line in lines)
    trained = json.loads((out / "seeds" / "0" / "critics" / "R_I6" / "config.json").read_text())
    assert (trained["steps"], trained["rollout"]) == (64, 64)  # a phase shorter than a rollout: one of its steps


@pytest.mark.slow
@pytest.mark.xdist_group("tiny_experiment")
def test_a_finished_experiment_reruns_from_its_stages_and_ships(tiny, tmp_path):
    from dataclasses import replace

    from stlkit.errors import UsageError
    from stlkit.learning.agent import load_critic_cost
    from stlkit.learning.checkpoint import load_checkpoint
    from stlkit.learning.experiment import run, ship

    out, config, results, _ = tiny
    again = run(config, log=lambda line: None)
    assert again["summary"] == results["summary"]  # every stage read back, nothing driven or trained again
    # the times reported are those of the run that computed the stages, not the rerun's few seconds
    assert {k: v for k, v in again["timings"].items() if k != "this_run_s"} == \
        {k: v for k, v in results["timings"].items() if k != "this_run_s"}
    with pytest.raises(UsageError, match="holds an experiment with other options \\(steps\\)"):
        run(replace(config, steps=512), log=lambda line: None)
    files = ship(out, tmp_path / "critics")
    assert sum(f.stat().st_size for f in files) < 800_000
    meta = json.loads((tmp_path / "critics" / "experiment.json").read_text())
    assert meta["planner"] == {"base": "rulebook", "rulebook": True, "horizon": 3.0, "value_budget": 300.0}
    seed = results["shipped_seed"]
    assert meta["critic_weight"] == results["seeds"][str(seed)]["weight"] and meta["training_seed"] == seed
    assert (meta["scenarios"], meta["seed"], meta["held_out"]) == (4, 3, 0.5)
    cost = load_critic_cost(tmp_path / "critics" / "R_I6")
    assert cost.name == "value_R_I6"
    # No shipped file names the folder the experiment ran in, a path of this machine.
    for f in files:
        assert str(out).encode() not in f.read_bytes() and str(tmp_path).encode() not in f.read_bytes(), f
    assert json.loads((tmp_path / "critics" / "R_I6" / "config.json").read_text())["out"] == \
        f"seeds/{seed}/critics/R_I6"
    assert load_checkpoint(tmp_path / "critics" / "R_I6" / "critic.pt")["config"]["out"] == f"seeds/{seed}/critics/R_I6"
    assert (meta["complete"], meta["finished_seeds"], meta["backup"]) == (True, [0, 1], "best")


def stopped_copy(out, tmp_path, removed):
    """A copy of the tiny experiment's folder with the files `removed` (relative paths) gone, as a run stopped before them."""
    import shutil

    part = tmp_path / "part"
    shutil.copytree(out, part)
    for name in removed:
        (part / name).unlink()
    return part


@pytest.mark.slow
@pytest.mark.xdist_group("tiny_experiment")
def test_an_unfinished_experiment_ships_the_best_of_its_finished_seeds(tiny, tmp_path):
    from stlkit.errors import UsageError
    from stlkit.learning.experiment import ship

    out, _, results, _ = tiny
    other = 1 - results["shipped_seed"]
    # the better seed finished, the other did not
    part = stopped_copy(out, tmp_path, ["results.json", f"seeds/{other}/result.json"])
    ship(part, tmp_path / "critics")
    meta = json.loads((tmp_path / "critics" / "experiment.json").read_text())
    seed = results["shipped_seed"]
    # The critics' configurations name the original folder, which this copy is not inside: the seed
    # and rule part of it is shipped.
    assert json.loads((tmp_path / "critics" / "R_G1" / "config.json").read_text())["out"] == f"seeds/{seed}/critics/R_G1"
    assert (meta["complete"], meta["finished_seeds"], meta["training_seed"], meta["targets"]) == (False, [seed], seed, [])
    assert meta["critic_weight"] == results["seeds"][str(seed)]["weight"]
    (part / "seeds" / str(seed) / "result.json").unlink()
    with pytest.raises(UsageError, match="no training seed has finished"):
        ship(part, tmp_path / "none")


@pytest.mark.slow
@pytest.mark.xdist_group("tiny_experiment")
def test_a_resumed_experiment_reports_its_time_as_a_lower_bound(tiny, tmp_path):
    from dataclasses import replace

    from stlkit.learning.experiment import TIMINGS, run

    out, config, results, _ = tiny
    assert results["resumed"] is False
    # stopped before one baseline part, and before the end
    part = stopped_copy(out, tmp_path, ["results.json", TIMINGS, "baselines/keep_right_1of2.json"])
    again = run(replace(config, out=part), log=lambda line: None)
    assert again["summary"] == results["summary"]
    stages = [json.loads(p.read_text())["wall_s"] for p in (part / "baselines").glob("*.json")]
    stages += [sum(json.loads(p.read_text())["wall_s"].values()) for p in (part / "seeds").glob("*/result.json")]
    assert again["resumed"] is True and again["timings"]["stages_in_one_process_s"] == pytest.approx(sum(stages))
    [t] = [t for t in again["targets"] if t["target"].startswith("training and evaluation")]
    assert not t["met"] and t["detail"].startswith("at least")


@pytest.mark.slow
@pytest.mark.xdist_group("tiny_experiment")
def test_critics_found_trained_count_their_own_training_time(tiny, tmp_path):
    from dataclasses import replace

    from stlkit.learning.experiment import TIMINGS, run

    out, config, results, _ = tiny
    part = stopped_copy(out, tmp_path, ["results.json", TIMINGS])
    stage = part / "seeds" / "0" / "result.json"
    seed0 = json.loads(stage.read_text())
    seed0["wall_s"]["training"] = 0.0  # as a stage that found its critics trained times it
    stage.write_text(json.dumps(seed0))
    again = run(replace(config, out=part), log=lambda line: None)
    stages = [json.loads(p.read_text())["wall_s"] for p in (part / "baselines").glob("*.json")]
    stages += [sum(json.loads(p.read_text())["wall_s"].values()) for p in (part / "seeds").glob("*/result.json")]
    phases = sum(t["wall_s"] for t in seed0["training"].values())
    assert phases > 0
    assert again["resumed"] is True
    assert again["timings"]["stages_in_one_process_s"] == pytest.approx(sum(stages) + phases)
    [t] = [t for t in again["targets"] if t["target"].startswith("training and evaluation")]
    assert not t["met"] and "critics' training times" in t["detail"]


# --------------------------------------------------------------------------- statistics by hand


def test_bootstrap_intervals_of_hand_examples():
    rng = np.random.default_rng(0)
    assert bootstrap([1.0, 1.0, 1.0, 1.0], rng) == (1.0, 1.0)
    # Two values: a resample's mean is 0, 1/2 or 1 with probabilities 1/4, 1/2, 1/4.
    assert bootstrap([0.0, 1.0], rng, resamples=20000) == (0.0, 1.0)
    # 3 ones in 10: resample means are Binomial(10, 0.3) / 10, whose 2.5 % and 97.5 % quantiles are
    # 0 (P[X = 0] = 0.028) and 6 (P[X <= 5] = 0.953, P[X <= 6] = 0.989).
    assert bootstrap([1.0] * 3 + [0.0] * 7, rng, resamples=20000) == (0.0, 0.6)
    lo, hi = bootstrap([], rng)
    assert np.isnan(lo) and np.isnan(hi)


def _episode(index, g1, i6, i2):
    return Episode(index, "x", "goal", False, True, 10.0, {"R_G1": g1, "R_I6": i6, "R_I2": i2},
                   {"R_G1": None, "R_I6": None, "R_I2": None}, {"R_G1": 0.0, "R_I6": 0.0, "R_I2": 0.0}, None,
                   "no_sign", 0.0)


def test_rulebook_comparison_counts():
    learned = [_episode(0, 0.1, -0.2, 0.1),  # better: R_G1 outranks R_I6
               _episode(1, 0.3, 0.2, 0.1),  # equal: nothing broken by either
               _episode(2, 0.1, -0.1, 0.1),  # worse: R_I6 broken by more
               _episode(3, 0.1, 0.1, -0.1)]  # better: R_I6 outranks R_I2
    base = [_episode(0, -0.01, 0.1, 0.1), _episode(1, 0.1, 0.1, 0.05), _episode(2, 0.1, -0.05, 0.1),
            _episode(3, 0.1, -0.01, 0.2)]
    c = rulebook_comparison(learned, base)
    assert (c["better"], c["equal"], c["worse"]) == (2, 1, 1)
    assert c["per_episode"] == {0: -1, 1: 0, 2: 1, 3: -1}
    with pytest.raises(ValueError):
        rulebook_comparison(learned, base[::-1])


def test_back_in_rightmost_lane_on_a_hand_built_episode():
    road = Road((0.0, 3.75, 7.5), 0.0, 420.0)
    x = np.arange(0.0, 300.0)  # [m] one sample per metre
    left, right = 5.625, 1.875  # [m] lane centres
    # Left lane until 100 m, then straight across to the right lane by 140 m. The box (1.61 m wide,
    # heading 0) reaches into lane 0 once y - 0.805 <= 3.75, i.e. 11.41 m into the move: at x = 112.
    y = np.interp(x, [0, 100, 140, 300], [left, left, right, right])
    heading = np.zeros_like(x)
    assert back_in_rightmost_lane(x, y, heading, road, 200.0, 4.508, 1.61) == (88.0, "returned")
    # Out again for a while and back: only the last return counts.
    y2 = np.where((x >= 150) & (x < 170), left, y)
    assert back_in_rightmost_lane(x, y2, heading, road, 200.0, 4.508, 1.61) == (30.0, "returned")
    assert back_in_rightmost_lane(x, np.full_like(x, right), heading, road, 200.0, 4.508, 1.61) == (200.0, "stayed")
    assert back_in_rightmost_lane(x, np.full_like(x, left), heading, road, 200.0, 4.508, 1.61) == (None, "not_back")
    assert back_in_rightmost_lane(x, y, heading, road, 350.0, 4.508, 1.61) == (None, "no_sign")


# --------------------------------------------------------------------------- the scenario set


def test_windows_are_seeded_and_split_per_kind():
    windows = plan_windows(100, seed=0)
    assert windows == plan_windows(100, seed=0)
    assert windows != plan_windows(100, seed=1)
    kinds = Counter(w.kind for w in windows)
    assert kinds == {"free": 40, "slow_trucks": 30, "hard_braking": 15, "slow_left": 15}
    held = Counter(w.kind for w in windows if w.held_out)
    assert held == {"free": 8, "slow_trucks": 6, "hard_braking": 3, "slow_left": 3}


def test_a_window_is_built_from_its_seed_alone_with_the_sign_ahead():
    w = plan_windows(10, seed=5)[3]
    a, b = build_generated(w), build_generated(w)
    assert (a.ego, a.goal_x, a.sign_x, a.t0) == (b.ego, b.goal_x, b.sign_x, b.t0)
    assert a.scenario.traffic.dt == pytest.approx(0.1)
    assert 100.0 <= a.sign_x <= 350.0 and a.sign_x >= a.ego.x + 50.0 + LEAD
    assert [s.x for s in a.scenario.road.signs] == [a.sign_x]


@pytest.mark.slow  # end to end
def test_windows_of_recordings_hold_out_the_last_fifth_of_their_time():
    from stlkit.learning.experiment_set import from_recordings
    from stlkit.traffic.generator import GeneratorConfig
    from tests.recordings import generated

    recordings = generated(GeneratorConfig(duration=240.0, lanes=2, seed=4))
    sset = from_recordings(recordings, count=6, seed=0)
    assert [w.kind for w in sset.windows] == ["highd"] * 6
    T = round(recordings[0].traffic.num_samples * recordings[0].traffic.dt / 0.1)  # samples at 0.1 s
    for w, s in zip(sset.windows, sset.scenarios):
        window = s.scenario.traffic.num_samples
        if w.held_out:
            assert s.t0 >= 0.8 * T - 1
        else:
            assert s.t0 + window <= 0.8 * T + 1
