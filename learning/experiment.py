"""The experiment: train the three critics, then compare the learned planner with the baseline on held-out traffic.

1. Scenarios (`stlkit.learning.experiment_set`): seeded 40 s windows of generated highD-format traffic (or of
   real highD recordings), each with a no-overtaking sign; 80 % train, 20 % held out.
2. Training (`stlkit.learning.train.train`): one phase per rule, R_I2, R_I6 and R_G1, in the training
   windows' traffic only, each giving its own critic.
3. The critics' weight: the learned planner adds each critic as a cost -w·V; w is chosen by driving
   the training windows from their own starts (`choose_weight`).
4. Evaluation (`stlkit.learning.evaluation`): on every held-out window, from the same start, the baseline
   (the standard costs and the immediate rule robustness) and the learned planner (the same planner
   and weights plus the three critics); the monitor judges every episode.
5. The paper's pictures (`stlkit.learning.heatmap`, `stlkit.learning.figures`) and the targets, written as
   `results.md` and `results.json` (every number) in the output folder.

Nothing is chosen by looking at the held-out windows: the planners and all their weights are fixed
before the evaluation runs, and it runs once. A seed names the whole experiment.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from stlkit.traffic.files import write_text
from stlkit.traffic.rulefiles import builtin_params

PHASES = ("R_I2", "R_I6", "R_G1")  # the trainer's order: the hardest rule first, as in the paper
R_I6_SIGN = 300.0  # [m] where the R_I6 heatmap puts its sign
DETECTION_RANGE = builtin_params()["detection_range"]  # [m] the zone begins this far before the sign
FORESIGHT = 15.0  # [m] how much earlier than the detection range the R_I6 value must start to fall
HEATMAP_SPEED = 25.0  # [m/s] the ego's speed on the heatmaps
#: The critics' weights that the experiment chooses from, on the training windows (0.1: the trainer's).
WEIGHTS = (0.1, 0.3, 1.0, 3.0)


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything the experiment depends on; the seed fixes every random draw."""

    out: Path
    scenarios: int = 100  # windows in all; 20 % are held out
    highd: Path | None = None  # a folder of highD recordings instead of generated traffic
    steps: int = 20000  # environment steps per training phase
    seed: int = 0
    threads: int = 1  # torch threads
    phases: tuple[str, ...] = PHASES
    weights: tuple[float, ...] = WEIGHTS  # the critics' weight in the learned planner is chosen among these

    def to_json(self) -> dict:
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(self).items()}


# --------------------------------------------------------------------------- the steps


def scenario_set(config: ExperimentConfig, log: Callable[[str], None] = print):
    """The windows of the experiment, generated or cut from the highD recordings."""
    from stlkit.learning import experiment_set as sets

    done = [0]

    def tick(n: int) -> None:
        done[0] += n
        if done[0] % 10 == 0 or done[0] == config.scenarios:
            log(f"  scenarios: {done[0]}/{config.scenarios}")

    if config.highd is None:
        return sets.generated(config.scenarios, config.seed, progress=tick)
    from stlkit.traffic.recordings import read_scenarios, recording_files

    recordings = [s for f in recording_files(config.highd) for s in read_scenarios(f)]
    return sets.from_recordings(recordings, config.scenarios, config.seed, progress=tick)


def training_traffic(train) -> list:
    """The traffic of the training windows, their signs taken away.

    The trainer then draws a start, a goal and a sign anew at every episode (as the paper does), so
    that 20 000 steps see many more situations than the windows' own starts; the held-out windows
    are driven from their own starts and signs.
    """
    return [replace(s.scenario, road=s.scenario.road.with_signs(())) for s in train]


def train_phases(config: ExperimentConfig, train, log: Callable[[str], None] = print) -> dict[str, dict]:
    """One critic per rule on the training windows' traffic; a finished phase is not run again."""
    from stlkit.learning.train import Args
    from stlkit.learning.train import train as run_phase

    traffic = training_traffic(train)
    out = {}
    for k, rule in enumerate(config.phases):  # a loop over the three phases
        folder = Path(config.out) / "critics" / rule
        if _finished(folder, config.steps):
            log(f"phase {rule}: done before, kept ({folder})")
        else:
            log(f"phase {rule}: training {config.steps} steps on {len(train)} windows")
            start = time.perf_counter()
            args = Args(rule=rule, steps=config.steps, out=folder, seed=config.seed * 1000 + k,
                        resume=(folder / "checkpoint.pt").exists(), threads=config.threads)
            run_phase(args, scenarios=traffic, progress=True)
            write_text(folder / WALL, json.dumps({"wall_s": time.perf_counter() - start}) + "\n")
        out[rule] = {"run": folder, "wall_s": _wall(folder), **curve_summary(folder)}
        log(f"phase {rule}: explained variance {out[rule]['final_explained_variance']:.3f} "
            f"(last 10 % of updates {out[rule]['late_explained_variance']:.3f}), trained in {out[rule]['wall_s']:.0f} s")
    return out


#: A phase's wall time [s], beside the trainer's files (a resumed phase counts only its last part).
WALL = "wall_time.json"


def _wall(folder: Path) -> float:
    try:
        return float(json.loads((folder / WALL).read_text())["wall_s"])
    except (OSError, ValueError, KeyError):
        return math.nan


def _finished(folder: Path, steps: int) -> bool:
    if not (folder / "critic.pt").exists() or not (folder / "config.json").exists():
        return False
    try:
        config = json.loads((folder / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return int(config.get("steps", -1)) == steps


def metrics(folder: Path):
    """A run's metrics.csv as a pandas frame (empty when there is none)."""
    import pandas as pd

    path = Path(folder) / "metrics.csv"
    return pd.read_csv(path) if path.exists() and path.stat().st_size else pd.DataFrame()


def curve_summary(folder: Path) -> dict:
    """The end of a run's curves: the last update, the mean over its last 10 % of updates, and the steps per second."""
    m = metrics(folder)
    if not len(m):
        return {"updates": 0, "final_explained_variance": math.nan, "late_explained_variance": math.nan,
                "final_episode_reward_mean": math.nan, "steps_per_second": math.nan}
    late = m.iloc[-max(len(m) // 10, 1):]
    col = lambda frame, c: float(frame[c].mean()) if c in frame else math.nan  # noqa: E731
    return {"updates": int(len(m)), "final_step": int(m["step"].iloc[-1]),
            "final_explained_variance": float(m["explained_variance"].iloc[-1]),
            "late_explained_variance": col(late, "explained_variance"),
            "final_episode_reward_mean": float(m["episode_reward_mean"].iloc[-1]),
            "late_episode_reward_mean": col(late, "episode_reward_mean"),
            "steps_per_second": col(m, "steps_per_second")}


def load_critics(folders: dict[str, Path]) -> dict[str, object]:
    """Each phase's critic as a planner cost (`stlkit.learning.agent.CriticCost`), by rule."""
    from stlkit.learning.agent import load_critic_cost

    return {rule: load_critic_cost(folder) for rule, folder in folders.items()}


def trained_weight(folder: Path) -> float | None:
    """The weight w of -w·V with which a phase's critic drove while it trained (None if unknown)."""
    try:
        config = json.loads((Path(folder) / "config.json").read_text())
    except (OSError, ValueError):
        return None
    w = config.get("value_weight")
    return float(w) if isinstance(w, (int, float)) else None


def planners(critics: dict[str, object], weight: float) -> dict:
    """The baseline and the learned planner: the same planner and weights, plus each critic as -weight·V."""
    from stlkit.planner.plan import baseline

    return {"baseline": baseline(), "learned": baseline(critics=tuple((c, weight) for c in critics.values()))}


def choose_weight(critics: dict[str, object], train, weights: tuple[float, ...],
                  log: Callable[[str], None] = print) -> tuple[float, dict]:
    """The critics' weight, chosen on the training windows (never on the held-out ones).

    Every candidate weight drives the learned planner from each training window's own start; the
    weight kept has the fewest collisions, then the fewest episodes that break R_G1, then R_I6,
    then R_I2 (the rule book's order), then is the smallest. Returns it and every weight's counts.
    """
    from stlkit.learning.evaluation import RULES, drive
    from stlkit.planner.plan import baseline

    table = {}
    for w in (0.0, *weights):  # 0: the baseline, for reference
        planner = baseline(critics=tuple((c, w) for c in critics.values())) if w else baseline()
        episodes = [drive(planner, s, i, f"w={w}") for i, s in train]  # a loop over episodes
        table[w] = {"collisions": sum(e.collision for e in episodes),
                    **{r: sum(e.violated[r] for e in episodes) for r in RULES}}
        log(f"  weight {w:g}: " + ", ".join(f"{k} {v}" for k, v in table[w].items()))
    key = lambda w: (table[w]["collisions"], *(table[w][r] for r in RULES), w)  # noqa: E731
    return min(weights, key=key), {str(w): counts for w, counts in table.items()}


def truck_and_sign(planners: dict, out: Path) -> dict:
    """Both planners in the hand-built truck-and-sign scenario, and its picture."""
    from stlkit.learning.evaluation import drive
    from stlkit.learning.figures import trajectories
    from stlkit.planner.truck_and_sign import truck_and_sign as scenario

    s = scenario()
    episodes = {name: drive(p, s, -1, name, keep_path=True) for name, p in planners.items()}
    tr = s.scenario.traffic
    others = tr.window(0, tr.num_samples)
    paths = {n: (np.array(e.path["x"]), np.array(e.path["y"])) for n, e in episodes.items()}
    trajectories(s.scenario.road, paths, others, tr.dt, "truck and sign: the ego overtakes a 22 m truck at 20 m/s "
                 f"towards a no-overtaking sign at x = {s.sign_x:.0f} m", out / "truck_and_sign.png",
                 zone=(s.sign_x - DETECTION_RANGE, s.scenario.road.x_max))
    return {n: e.to_json() for n, e in episodes.items()}


def ordinary(windows) -> list:
    """The scenarios of (window, scenario) pairs whose traffic is ordinary (free-flowing, or real), else all."""
    plain = [s for w, s in windows if w.kind in ("free", "highd")]
    return plain or [s for _, s in windows]


def heatmaps(critics: dict[str, object], scenarios, out: Path) -> dict:
    """The heatmap pair of every rule: R_I6 on an empty three-lane road with the sign at 300 m, R_G1
    and R_I2 at 25 m/s among the traffic of the scenario (of those given) with the most lanes and
    the most vehicles at its first sample."""
    from stlkit.learning.figures import heatmap_pair
    from stlkit.learning.heatmap import Grid, fall_start, robustness_map, value_map
    from stlkit.traffic.world import Road, Sign

    result = {}
    empty = Road((0.0, 3.75, 7.5, 11.25), 0.0, 420.0, (Sign("no_overtaking", R_I6_SIGN),))
    busy = max(scenarios, key=lambda s: (s.scenario.road.num_lanes, int(s.scenario.traffic.window(0, 1).present.sum())))
    traffic_road = busy.scenario.road.with_signs(())
    traffic = busy.scenario.traffic.window(0, 1)
    for rule, critic in critics.items():  # a loop over the three rules
        road, others = (empty, None) if rule == "R_I6" else (traffic_road, traffic)
        grid = Grid.over(road)
        v = value_map(critic, road, grid, others, HEATMAP_SPEED)
        rho = robustness_map(rule, road, grid, others, HEATMAP_SPEED)
        entry = {"speed": HEATMAP_SPEED, "grid": {"dx": float(grid.x[1] - grid.x[0]), "dy": float(grid.y[1] - grid.y[0]),
                                                  "x": [float(grid.x[0]), float(grid.x[-1])],
                                                  "y": [float(grid.y[0]), float(grid.y[-1])]},
                 "value_range": [float(v.min()), float(v.max())], "robustness_range": [float(rho.min()), float(rho.max())],
                 "file": f"heatmap_{rule}.png"}
        falls = None
        if rule == "R_I6":
            entry["fall"] = fall_start(v, road, grid, R_I6_SIGN)
            falls = {lane: f["x"] for lane, f in entry["fall"]["lanes"].items()}
            title = f"R_I6: sign at {R_I6_SIGN:.0f} m, zone from {R_I6_SIGN - DETECTION_RANGE:.0f} m, ego at 25 m/s"
        else:
            entry["traffic"] = {"vehicles": int(traffic.present.sum()), "lanes": road.num_lanes}
            title = f"{rule}: ego at 25 m/s among recorded traffic (held-out window, {road.num_lanes} lanes)"
        heatmap_pair(v, rho, road, grid, title, out / entry["file"], others,
                     zone_start=R_I6_SIGN - DETECTION_RANGE if rule == "R_I6" else None, falls=falls)
        result[rule] = entry
    return result


def targets(evaluation: dict, maps: dict, training: dict) -> list[dict]:
    """Each target of the method: met or not, with its numbers."""
    b, l = evaluation["summary"]["baseline"], evaluation["summary"]["learned"]
    out = []
    i6b, i6l = b["rules"]["R_I6"]["violations"], l["rules"]["R_I6"]["violations"]
    out.append({"target": "R_I6 violations of the learned planner at most half the baseline's",
                "met": bool(i6l <= 0.5 * i6b), "detail": f"{i6l} vs {i6b} of {b['episodes']} held-out episodes"})
    g1b, g1l = b["rules"]["R_G1"]["violations"], l["rules"]["R_G1"]["violations"]
    out.append({"target": "no more R_G1 violations", "met": bool(g1l <= g1b), "detail": f"{g1l} vs {g1b}"})
    cb, cl = b["collisions"], l["collisions"]
    out.append({"target": "no more collisions", "met": bool(cl <= cb), "detail": f"{cl} vs {cb}"})
    if "R_I6" in maps:
        lanes = maps["R_I6"]["fall"]["lanes"]
        left, right = lanes[max(lanes)], lanes[min(lanes)]
        need = DETECTION_RANGE + FORESIGHT
        d = left["before_sign_m"]
        out.append({"target": f"R_I6 value starts to fall >= {need:.0f} m before the sign "
                              f"({FORESIGHT:.0f} m before the {DETECTION_RANGE:.0f} m detection range)",
                    "met": bool(d is not None and d >= need),
                    "detail": f"left lane: {'never' if d is None else f'{d:.1f} m'} before the sign"})
        dr = right["before_sign_m"]
        earlier = d is not None and (dr is None or d > dr)
        out.append({"target": "R_I6 value lower in the left lane earlier than in the right (the trapezoid)",
                    "met": bool(earlier),
                    "detail": f"left {'never' if d is None else f'{d:.1f} m'}, right "
                              f"{'never' if dr is None else f'{dr:.1f} m'} before the sign"})
    for rule, need in (("R_G1", 0.9), ("R_I6", 0.9), ("R_I2", 0.7)):
        if rule in training:
            ev = training[rule]["late_explained_variance"]
            out.append({"target": f"{rule} explained variance >= {need} at the end of its phase",
                        "met": bool(ev >= need),
                        "detail": f"{ev:.3f} (mean of the last 10 % of updates; last update "
                                  f"{training[rule]['final_explained_variance']:.3f})"})
    return out


# --------------------------------------------------------------------------- the whole


def run(config: ExperimentConfig, log: Callable[[str], None] = print) -> dict:
    """The experiment from scenarios to results.md; returns what results.json holds."""
    import torch

    from stlkit.learning.evaluation import evaluate
    from stlkit.learning.figures import curves
    from stlkit.learning.report import write_markdown

    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    log(f"scenarios: {config.scenarios} windows, seed {config.seed}"
        + (f", from {config.highd}" if config.highd else ", generated"))
    sset = scenario_set(config, log)
    timings["scenarios_s"] = time.perf_counter() - clock
    train, held = sset.train, sset.part(True)
    log(f"scenarios: {len(train)} to train on, {len(held)} held out ({timings['scenarios_s']:.0f} s)")

    training = train_phases(config, train, log)
    timings["training_s"] = sum(t["wall_s"] for t in training.values())  # NaN when a phase's time is unknown

    folders = {rule: t["run"] for rule, t in training.items()}
    critics = load_critics(folders)
    log(f"critic weight: choosing among {', '.join(map(str, config.weights))} on the {len(train)} training windows")
    clock = time.perf_counter()
    weight, selection = choose_weight(critics, sset.part(False), config.weights, log)
    timings["weight_selection_s"] = time.perf_counter() - clock
    log(f"critic weight: {weight:g}")
    pl = planners(critics, weight)
    log(f"evaluation: {len(held)} held-out windows, baseline and learned planner")
    clock = time.perf_counter()
    ev = evaluate(pl, [(w.index, s) for w, s in held], seed=config.seed, progress=lambda m: log("  " + m))
    timings["evaluation_s"] = time.perf_counter() - clock
    evaluation = ev.to_json()

    clock = time.perf_counter()
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    truck = truck_and_sign(pl, figures)
    frames = {rule: metrics(folder) for rule, folder in folders.items()}
    curves(frames, "explained_variance", "explained variance", figures / "explained_variance.png")
    curves(frames, "episode_reward_mean", "episode reward mean", figures / "episode_reward_mean.png")
    maps = heatmaps({rule: cost.critic for rule, cost in critics.items()}, ordinary(held), figures)
    timings["figures_s"] = time.perf_counter() - clock

    results = {"config": config.to_json(),
               "scenarios": {"count": len(sset.windows), "train": len(train), "held_out": len(held),
                             "kinds": _kinds(sset.windows), "held_out_indices": [w.index for w, _ in held]},
               "training": {rule: {**{k: v for k, v in t.items() if k != "run"}, "run": str(Path("critics") / rule),
                                   "trained_weight": trained_weight(t["run"])} for rule, t in training.items()},
               "critic_weight": {"chosen": weight, "on_training_windows": selection},
               "evaluation": evaluation, "truck_and_sign": truck, "heatmaps": maps,
               "targets": targets(evaluation, maps, training), "timings": timings, "machine": machine(config)}
    results = _plain(results)
    write_text(out / "results.json", json.dumps(results, indent=1) + "\n")
    write_markdown(results, out / "results.md")
    log(f"results: {out / 'results.md'}, {out / 'results.json'}")
    for t in results["targets"]:
        log(f"  {'met    ' if t['met'] else 'NOT met'}  {t['target']}: {t['detail']}")
    return results


def machine(config: ExperimentConfig) -> dict:
    """What the wall times were measured on."""
    import os
    import platform

    import torch

    return {"cpu_cores": os.cpu_count(), "torch_threads": config.threads, "processor": platform.machine(),
            "python": platform.python_version(), "numpy": np.__version__, "torch": torch.__version__}


def _kinds(windows) -> dict:
    from stlkit.learning.experiment_set import KINDS

    order = {k: i for i, k in enumerate(KINDS)}
    kinds: dict[str, dict[str, int]] = {}
    for w in sorted(windows, key=lambda w: order.get(w.kind, len(order))):
        k = kinds.setdefault(w.kind, {"train": 0, "held_out": 0})
        k["held_out" if w.held_out else "train"] += 1
    return kinds


def _plain(o):
    """JSON-ready: numpy scalars to Python, NaN to None, tuples to lists, int keys to strings."""
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return None if not math.isfinite(float(o)) else round(float(o), 6)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    return o


# --------------------------------------------------------------------------- shipping the critics

#: The package folder of the critics that `stlkit demo` uses.
SHIPPED = Path(__file__).parent / "critics"
SHIPPED_FILES = ("critic.pt", "config.json", "metrics.csv")


def ship(run_dir: Path, dest: Path = SHIPPED, phases: tuple[str, ...] = PHASES) -> list[Path]:
    """Copy each phase's final critic, config and metrics from an experiment folder into `dest/<rule>/`,
    and what the demo needs to rebuild the held-out windows into `dest/experiment.json`.

    The weights are stored in half precision (float16): a third of a megabyte less per critic, and
    V changes by less than a part in a thousand (torch casts them back when they are loaded).
    """
    results = Path(run_dir) / "results.json"
    if not results.exists():
        from stlkit.errors import UsageError

        raise UsageError(f"{run_dir}: no results.json; run the experiment to its end before shipping its critics")
    r = json.loads(results.read_text())
    Path(dest).mkdir(parents=True, exist_ok=True)
    meta = {k: r["config"][k] for k in ("scenarios", "steps", "seed")}
    meta.update(highd=bool(r["config"].get("highd")), critic_weight=r["critic_weight"]["chosen"],
                held_out_indices=r["scenarios"]["held_out_indices"], targets=r["targets"])
    write_text(Path(dest) / "experiment.json", json.dumps(meta, indent=1) + "\n")
    written = [Path(dest) / "experiment.json"]
    for rule in phases:  # a loop over the three critics
        src, dst = Path(run_dir) / "critics" / rule, Path(dest) / rule
        missing = [f for f in SHIPPED_FILES if not (src / f).exists()]
        if missing:
            from stlkit.errors import UsageError

            raise UsageError(f"{src}: no finished training phase to ship (missing {', '.join(missing)})")
        dst.mkdir(parents=True, exist_ok=True)
        for name in SHIPPED_FILES[1:]:
            shutil.copyfile(src / name, dst / name)
            written.append(dst / name)
        written.append(save_half(src / "critic.pt", dst / "critic.pt"))
    return written


def save_half(src: Path, dst: Path) -> Path:
    """The checkpoint at `src` rewritten at `dst` with float16 weights and no optimizer state."""
    from stlkit.learning.checkpoint import load_checkpoint, restore, save_checkpoint
    from stlkit.learning.critic import Critic

    ck = load_checkpoint(src)
    critic = Critic(**ck["critic"])
    restore(ck, critic)
    return save_checkpoint(dst, critic.half(), None, step=ck["step"], config=ck["config"], rng=ck["rng"])
