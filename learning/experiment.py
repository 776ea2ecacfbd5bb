"""The experiment: does a critic let the planner avoid violations beyond its horizon? Several seeds, paired.

1. Episodes (`cases`): seeded 40 s windows of generated highD-format traffic (or of real highD
   recordings), each with a no-overtaking sign, and the scenario families that need foresight
   (`stlkit.learning.families`); each split into training and held-out cases. The set is the same
   for every training seed, so all planners drive the same held-out episodes.
2. Baselines (`baseline_runs`, once): on every held-out case today's baseline (2 s), the rule-book
   baseline (3 s), the keep-right baseline and the oracle, the rule-book planner with an 8 s horizon
   that labels which episodes need foresight.
3. Per training seed (`seed_run`): one critic per rule trained on the training cases, the rule-book
   baseline driving with its critic; the critics' weight chosen on training cases only, w = 0 (no
   critic) allowed; the learned planner (the rule-book baseline plus the critics) on every held-out
   case; the foresight AUCs of the critics; the truck-and-sign scenario with a 2 s horizon.
4. The comparison (`stlkit.learning.outcomes`): exact McNemar tests pooled over seeds and per seed,
   Wilson intervals, paired bootstrap intervals of differences, the spread across seeds, every
   target met or not; `results.md` and `results.json` (every number and every episode).

Nothing is chosen by looking at the held-out cases: the planners, the weights and the rule of
the weight's choice are fixed before the held-out episodes are driven. Every stage writes its
result beside the others, so an interrupted experiment run again with the same options goes on
where it stopped. `--jobs N` runs the seeds (and the baselines' parts) in N processes.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Callable

import numpy as np

from stlkit.traffic.files import write_text
from stlkit.traffic.rulefiles import builtin_params

PHASES = ("R_I2", "R_I6", "R_G1")  # the trainer's order
R_I6_SIGN = 400.0  # [m] where the R_I6 heatmap puts its sign: beyond the critic's 250 m sight of it
DETECTION_RANGE = builtin_params()["detection_range"]  # [m] the zone begins this far before the sign
HEATMAP_SPEED = 25.0  # [m/s] the ego's speed on the heatmaps
#: The critics' weights the experiment chooses from on the training cases; 0: the rule-book baseline.
WEIGHTS = (0.0, 30.0, 100.0, 300.0, 1000.0)
#: The planners driven on every held-out case besides the learned one, by name.
BASELINES = ("baseline", "rulebook", "keep_right", "oracle")
REFERENCE = "rulebook"  # the baseline the learned planner is compared with, and built on
BASELINE_PARTS = 2  # each baseline's episodes are driven in this many parts, in parallel where --jobs allows
#: The wall times of the run that computed the stages, beside them: a run that finds every stage
#: done reports those, not its own few seconds.
TIMINGS = "timings.json"


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything the experiment depends on; `seed` fixes the episodes, `seeds` the training runs."""

    out: Path
    scenarios: int = 240  # random windows in all; `held_out` of them are held out
    members: int = 60  # cases of each scenario family but truck-and-sign; half are held out
    truck_members: int = 180  # cases of the truck-and-sign family, the one about R_I6; half are held out
    held_out: float = 0.5  # share of the random windows held out
    highd: Path | None = None  # a folder of highD recordings instead of generated windows
    steps: int = 20000  # environment steps per training phase
    seed: int = 0  # of the episodes (windows and families)
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)  # training seeds
    jobs: int = 1  # processes
    threads: int = 1  # torch threads per process
    phases: tuple[str, ...] = PHASES
    weights: tuple[float, ...] = WEIGHTS
    target: str = "boolean"  # the critics' reward (stlkit.learning.rewards.TARGETS)
    backup: str = "best"  # what a state's value backs up (stlkit.learning.args.BACKUPS)
    train_weight: float = 10.0  # the critic's weight in the planner that drives while it trains
    explore: float = 0.15  # share of training cycles that follow a random valid candidate
    selection: int = 100  # training cases the weight is chosen on

    def to_json(self) -> dict:
        return {k: (str(v) if isinstance(v, Path) else list(v) if isinstance(v, tuple) else v)
                for k, v in asdict(self).items()}


# --------------------------------------------------------------------------- the episodes


@dataclass(frozen=True)
class Case:
    """One episode to drive: a window of traffic or a family member, with its start, goal and sign."""

    name: str  # "window 17" or "cut_in 4"
    kind: str  # the window's kind (stlkit.learning.experiment_set.KINDS), "highd", or the family
    held_out: bool
    scenario: object = field(repr=False)  # TrainingScenario
    family: bool = False
    params: dict = field(default_factory=dict)


def cases(config: ExperimentConfig, log: Callable[[str], None] = print) -> list[Case]:
    """The random windows and the family members, each marked training or held out."""
    from stlkit.learning import experiment_set as sets
    from stlkit.learning.families import FAMILIES, family

    done = [0]

    def tick(n: int) -> None:
        done[0] += n
        if done[0] % 20 == 0 or done[0] == config.scenarios:
            log(f"  windows: {done[0]}/{config.scenarios}")

    if config.highd is None:
        sset = sets.generated(config.scenarios, config.seed, progress=tick, held_out=config.held_out)
    else:
        from stlkit.traffic.recordings import read_scenarios, recording_files

        recordings = [s for f in recording_files(config.highd) for s in read_scenarios(f)]
        sset = sets.from_recordings(recordings, config.scenarios, config.seed, progress=tick, held_out=config.held_out)
    out = [Case(f"window {w.index}", w.kind, w.held_out, s) for w, s in zip(sset.windows, sset.scenarios)]
    members = [m for name in FAMILIES  # a loop over the families
               for m in family(name, config.truck_members if name == "truck_and_sign" else config.members, config.seed)]
    for m in members:  # a loop over the family members
        out.append(Case(f"{m.family} {m.index}", m.family, m.index % 2 == 1, m.scenario, True, m.params))
    return out


def training_traffic(train: list[Case], rule: str | None = None) -> list:
    """What a rule's critic trains in: the training windows' recordings, their signs taken away (the trainer
    draws a start, a goal and a sign anew at every episode), and the training members of the families made
    for that rule (of every family when `rule` is None) as they are. The other rules' families would only
    dilute the few situations in which this rule is at stake: a truck-and-sign critic trained beside the
    cut-ins learnt a flat value in a pilot (docs/learning.md)."""
    from dataclasses import replace

    from stlkit.learning.families import FAMILIES

    windows = [replace(c.scenario.scenario, road=c.scenario.scenario.road.with_signs(())) for c in train if not c.family]
    return windows + [c.scenario for c in train if c.family and rule in (None, FAMILIES[c.kind])]


def selection_cases(train: list[Case], count: int) -> list[Case]:
    """`count` training cases spread evenly over the windows and the families, for the weight's choice."""
    if count >= len(train):
        return list(train)
    pick = np.linspace(0, len(train) - 1, count).round().astype(int)
    return [train[i] for i in sorted(set(pick.tolist()))]


# --------------------------------------------------------------------------- the planners


def planner(name: str, critics: dict | None = None, weight: float = 0.0, horizon: float | None = None):
    """A planner of the experiment by name; `learned` is the rule-book baseline plus every critic as -weight·V,
    within the value budget (`stlkit.planner.plan.VALUE_BUDGET`)."""
    from stlkit.planner.plan import (
        ORACLE_HORIZON,
        RULEBOOK_HORIZON,
        VALUE_BUDGET,
        baseline,
        keep_right_baseline,
        rulebook_baseline,
    )

    match name:
        case "baseline":
            return baseline()
        case "rulebook":
            return rulebook_baseline(horizon or RULEBOOK_HORIZON)
        case "keep_right":
            return keep_right_baseline()
        case "oracle":
            return rulebook_baseline(ORACLE_HORIZON)
        case "learned":
            extra = tuple((c, weight) for c in (critics or {}).values()) if weight else ()
            return rulebook_baseline(horizon or RULEBOOK_HORIZON, critics=extra, value_budget=VALUE_BUDGET)
    raise ValueError(f"unknown planner {name!r}")


def planners(critics: dict[str, object], weight: float) -> dict:
    """Today's baseline and the learned planner, as the demo compares them."""
    return {"baseline": planner("baseline"), "learned": planner("learned", critics, weight)}


def drive_cases(name: str, cases_: list[Case], critics: dict | None = None, weight: float = 0.0,
                horizon: float | None = None) -> list[dict]:
    """Every case driven by one planner, judged by the monitor: the episodes as JSON."""
    from stlkit.learning.evaluation import drive

    p = planner(name, critics, weight, horizon)
    return [{"case": c.name, "kind": c.kind, **drive(p, c.scenario, k, name).to_json()}
            for k, c in enumerate(cases_)]  # a loop over episodes


# --------------------------------------------------------------------------- the stages


def _stage(path: Path, compute: Callable[[], dict]) -> dict:
    """The stage's result from its file, or computed and written there (atomically)."""
    if path.exists():
        return json.loads(path.read_text())
    result = _plain(compute())
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(result) + "\n")
    return result


def baseline_part(out: Path, name: str, part: int, parts: int, held: list[Case]) -> dict:
    """One planner on every `parts`-th held-out case from `part` on (the baselines run in parts, in parallel)."""
    chosen = held[part::parts]

    def compute():
        start = time.perf_counter()
        return {"planner": name, "episodes": drive_cases(name, chosen), "wall_s": time.perf_counter() - start}

    return _stage(out / "baselines" / f"{name}_{part}of{parts}.json", compute)


def seed_run(config: ExperimentConfig, seed: int, train: list[Case], held: list[Case]) -> dict:
    """Train, choose the weight, drive the learned planner and measure foresight, for one training seed."""
    import torch

    torch.set_num_threads(config.threads)
    folder = Path(config.out) / "seeds" / str(seed)

    def compute():
        clock = time.perf_counter()
        training = train_phases(config, seed, train, folder)
        trained_s = time.perf_counter() - clock
        critics = load_critics({rule: t["run"] for rule, t in training.items()})
        clock = time.perf_counter()
        chosen = selection_cases(train, config.selection)
        weight, table = choose_weight(critics, chosen, config.weights,
                                      without=lambda: selection_without(Path(config.out), chosen))
        chosen_s = time.perf_counter() - clock
        clock = time.perf_counter()
        episodes = drive_cases("learned", held, critics, weight)
        driven_s = time.perf_counter() - clock
        clock = time.perf_counter()
        foresight = measure_foresight(critics, held, seed)
        truck = truck_and_sign_runs(critics, weight)
        return {"seed": seed, "weight": weight, "selection": table, "episodes": episodes, "foresight": foresight,
                "truck_and_sign": truck,
                "training": {r: {k: v for k, v in t.items() if k != "run"} for r, t in training.items()},
                "wall_s": {"training": trained_s, "weight_selection": chosen_s, "evaluation": driven_s,
                           "foresight_and_truck": time.perf_counter() - clock}}

    return _stage(folder / "result.json", compute)


def train_phases(config: ExperimentConfig, seed: int, train: list[Case], folder: Path) -> dict[str, dict]:
    """One critic per rule on the training cases; a finished phase is not run again."""
    from stlkit.learning.args import Args
    from stlkit.learning.train import train as run_phase
    from stlkit.planner.plan import RULEBOOK_HORIZON

    out = {}
    rollout = min(Args.rollout, config.steps)  # a phase shorter than a rollout is one rollout of its steps
    for k, rule in enumerate(config.phases):  # a loop over the three phases
        run = folder / "critics" / rule
        if not _finished(run, config.steps):
            traffic = training_traffic(train, rule)
            args = Args(rule=rule, steps=config.steps, out=run, seed=seed * 1000 + k, threads=config.threads,
                        rollout=rollout, resume=(run / "checkpoint.pt").exists(), target=config.target,
                        backup=config.backup, rulebook=True, horizon=RULEBOOK_HORIZON,
                        value_weight=config.train_weight, explore=config.explore)
            start = time.perf_counter()
            run_phase(args, scenarios=traffic, progress=False)
            write_text(run / WALL, json.dumps({"wall_s": time.perf_counter() - start}) + "\n")
        out[rule] = {"run": run, "wall_s": _wall(run), **curve_summary(run)}
    return out


def choose_weight(critics: dict[str, object], train: list[Case], weights: tuple[float, ...],
                  without: Callable[[], dict] | None = None) -> tuple[float, dict]:
    """The critics' weight, chosen on training cases (never on held-out ones); 0 is the rule-book baseline.

    Every weight drives the learned planner on the cases; the weight kept has the fewest ego-at-fault
    collisions, then the fewest episodes that break R_G1, then R_I6, then R_I2 (the rule book's
    order), then the fewest goals missed, then is the smallest. Returns it and every weight's counts.
    `without()` gives w = 0's counts, which are the same for every seed (`selection_without`); it is
    asked last, so that a run that computes them once in parallel has them by then.
    """
    table = {}
    for w in sorted(weights, key=lambda w: w == 0):  # a loop over the candidate weights, 0 last
        table[w] = without() if w == 0 and without is not None else counts(drive_cases("learned", train, critics, w))
    return min(weights, key=lambda w: (*rank(table[w]), w)), {str(w): table[w] for w in weights}


def counts(episodes: list[dict]) -> dict:
    """What the weight's choice counts of a planner's episodes: ego-at-fault collisions, the episodes
    breaking each rule, the goals missed."""
    from stlkit.learning.evaluation import RULES

    return {"ego_at_fault_collisions": sum(e["collision"] and e["ego_at_fault"] for e in episodes),
            **{r: sum(e["robustness"][r] < 0 for e in episodes) for r in RULES},
            "goal_missed": sum(not e["goal_reached"] for e in episodes), "episodes": len(episodes)}


def selection_without(out: Path, chosen: list[Case]) -> dict:
    """w = 0's counts on the weight's cases: the rule-book baseline, no critic, so the same for every
    seed; computed once and kept beside the baselines (with its wall time [s])."""
    def compute():
        start = time.perf_counter()
        return {"counts": counts(drive_cases("learned", chosen)), "wall_s": time.perf_counter() - start}

    return _stage(out / WITHOUT, compute)["counts"]


#: w = 0's counts on the weight's cases, in the experiment's folder (`selection_without`).
WITHOUT = Path("baselines") / "selection_without_critics.json"


def rank(counts: dict) -> tuple:
    """How a planner did on the training cases, in the order the experiment judges it: ego-at-fault
    collisions, then the episodes breaking R_G1, R_I6 and R_I2 (the rule book's order), then the goals
    missed; smaller is better."""
    from stlkit.learning.evaluation import RULES

    return (counts["ego_at_fault_collisions"], *(counts[r] for r in RULES), counts["goal_missed"])


def shipped_seed(runs: dict) -> int:
    """The seed whose learned planner did best on the training cases (`rank` of its chosen weight; the
    smallest seed of a tie): what ships is chosen as the weight is, never on held-out episodes."""
    return min(runs, key=lambda s: (*rank(runs[s]["selection"][str(float(runs[s]["weight"]))]), s))


def measure_foresight(critics: dict[str, object], held: list[Case], seed: int) -> dict:
    """The AUCs of the critics' values for violations beyond the rule-book baseline's horizon, on the
    held-out windows and, apart, on the held-out families (`stlkit.learning.foresight`)."""
    from stlkit.learning import foresight

    p = planner(REFERENCE)
    nets = {rule: cost.critic for rule, cost in critics.items()}
    steps = [foresight.drive(p, c.scenario, nets, c.name, "families" if c.family else "windows") for c in held]
    rng = np.random.default_rng([seed, 13])
    return {part: foresight.measure_rules([s for s in steps if s.family == part], rng)
            for part in ("windows", "families") if any(s.family == part for s in steps)}


def truck_and_sign_runs(critics: dict[str, object], weight: float) -> dict:
    """The hand-built truck-and-sign scenario: the learned planner with the paper's 2 s horizon and with 3 s,
    and the baselines, each from the same start."""
    from stlkit.learning.evaluation import drive
    from stlkit.planner.truck_and_sign import truck_and_sign as scenario

    s = scenario()
    runs = {"learned (2 s)": planner("learned", critics, weight, horizon=2.0), "learned": planner("learned", critics,
                                                                                                   weight),
            **{n: planner(n) for n in ("baseline", "rulebook")}}
    return {n: drive(p, s, -1, n).to_json() for n, p in runs.items()}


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


# --------------------------------------------------------------------------- pictures


def truck_and_sign(planners_: dict, out: Path) -> dict:
    """The planners in the hand-built truck-and-sign scenario, and its picture."""
    from stlkit.learning.evaluation import drive
    from stlkit.learning.figures import trajectories
    from stlkit.planner.truck_and_sign import truck_and_sign as scenario

    s = scenario()
    episodes = {name: drive(p, s, -1, name, keep_path=True) for name, p in planners_.items()}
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
    empty = Road((0.0, 3.75, 7.5, 11.25), 0.0, R_I6_SIGN + 120.0, (Sign("no_overtaking", R_I6_SIGN),))
    busy = max(scenarios, key=lambda s: (s.scenario.road.num_lanes, int(s.scenario.traffic.window(0, 1).present.sum())))
    traffic_road = busy.scenario.road.with_signs(())
    traffic = busy.scenario.traffic.window(0, 1)
    for rule, critic in critics.items():  # a loop over the three rules
        road, others = (empty, None) if rule == "R_I6" else (traffic_road, traffic)
        grid = Grid.over(road)
        v = value_map(critic, road, grid, others, HEATMAP_SPEED)
        rho = robustness_map(rule, road, grid, others, HEATMAP_SPEED)
        entry = {"speed": HEATMAP_SPEED, "value_range": [float(v.min()), float(v.max())],
                 "robustness_range": [float(rho.min()), float(rho.max())], "file": f"heatmap_{rule}.png"}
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


# --------------------------------------------------------------------------- the whole


def run(config: ExperimentConfig, log: Callable[[str], None] = print) -> dict:
    """The experiment from the episodes to results.md; returns what results.json holds."""
    from stlkit.learning.outcomes import summarise, targets
    from stlkit.learning.report import write_markdown

    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    _same_experiment(config, out / "config.json")
    started = time.perf_counter()
    log(f"episodes: {config.scenarios} windows and {config.members} cases of each family, seed {config.seed}")
    clock = time.perf_counter()
    all_cases = cases(config, log)
    train = [c for c in all_cases if not c.held_out]
    held = [c for c in all_cases if c.held_out]
    cases_s = time.perf_counter() - clock
    log(f"episodes: {len(train)} to train on, {len(held)} held out ({cases_s:.0f} s)")

    parts = BASELINE_PARTS
    stages = [out / "seeds" / str(s) / "result.json" for s in config.seeds] + \
             [out / "baselines" / f"{n}_{k}of{parts}.json" for n in BASELINES for k in range(parts)]
    found = [p.exists() for p in stages]
    kept = all(found)  # nothing to compute: the times are those of the run that computed
    clock = time.perf_counter()
    with ProcessPoolExecutor(max_workers=config.jobs, mp_context=get_context("spawn")) if config.jobs > 1 else \
            _Inline() as pool:
        # w = 0's counts on the weight's cases first, where a seed is still to run (every seed asks for
        # them at the end of its choice), then the long tasks
        without = pool.submit(selection_without, out, selection_cases(train, config.selection)) \
            if not all(found[:len(config.seeds)]) else None
        seeds = {s: pool.submit(seed_run, config, s, train, held) for s in config.seeds}
        base = {(n, k): pool.submit(baseline_part, out, n, k, parts, held) for n in BASELINES for k in range(parts)}
        runs = {}
        for s, f in seeds.items():
            runs[s] = f.result()
            log(f"seed {s}: weight {runs[s]['weight']:g}, "
                + ", ".join(f"{k} {v / 60:.1f} min" for k, v in runs[s]["wall_s"].items()))
        baselines = {n: _join([base[(n, k)].result() for k in range(parts)], held) for n in BASELINES}
        if without is not None:
            without.result()  # done long before; raises what went wrong in it
    computed_s = time.perf_counter() - clock
    log(f"seeds and baselines: {computed_s / 60:.1f} min")

    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    shipped = shipped_seed(runs)
    critics = load_critics({r: out / "seeds" / str(shipped) / "critics" / r for r in config.phases})
    weight = runs[shipped]["weight"]
    truck = truck_and_sign({"baseline": planner("baseline"), "rulebook": planner("rulebook"),
                            "learned (2 s)": planner("learned", critics, weight, horizon=2.0)}, figures)
    maps = heatmaps({r: c.critic for r, c in critics.items()},
                    [c.scenario for c in held if not c.family and c.kind in ("free", "highd")]
                    or [c.scenario for c in held], figures)
    summary = summarise(baselines, runs, held)
    stages_s = sum(sum(r["wall_s"].values()) for r in runs.values()) + \
        sum(f.result()["wall_s"] for f in base.values()) + \
        (json.loads((out / WITHOUT).read_text())["wall_s"] if (out / WITHOUT).exists() else 0.0)
    trained_before_s = training_found(runs)
    stored = kept and (out / TIMINGS).exists()  # a rerun of a finished run: its own times stand
    if stored:
        timings = _timings(json.loads((out / TIMINGS).read_text()))
    elif any(found) or trained_before_s:
        # resumed: the earlier runs' wall times are unknown, the stages' own are not, nor the training
        # times of critics trained before the stages that found them
        stages_s += trained_before_s
        timings = {"seconds": {"cases_s": cases_s, "stages_in_one_process_s": stages_s},
                   "total_s": cases_s + stages_s / config.jobs, "resumed": True}
    else:
        timings = {"seconds": {"cases_s": cases_s, "seeds_and_baselines_s": computed_s},
                   "total_s": cases_s + computed_s, "resumed": False}
    if not stored:
        write_text(out / TIMINGS, json.dumps(timings) + "\n")
    results = {"config": config.to_json(), "cases": _case_table(all_cases), "shipped_seed": shipped,
               "summary": summary, "targets": targets(summary, total_s=timings["total_s"],
                                                      at_least=timings["resumed"], jobs=config.jobs),
               "truck_and_sign_picture": truck, "heatmaps": maps,
               "seeds": {str(s): {k: v for k, v in r.items() if k != "episodes"} for s, r in runs.items()},
               "baselines": baselines, "learned": {str(s): r["episodes"] for s, r in runs.items()},
               "timings": {**timings["seconds"], "this_run_s": time.perf_counter() - started},
               "resumed": timings["resumed"], "machine": machine(config)}
    results = _plain(results)
    write_text(out / "results.json", json.dumps(results) + "\n")
    write_markdown(results, out / "results.md")
    log(f"results: {out / 'results.md'}, {out / 'results.json'}")
    for t in results["targets"]:
        log(f"  {'met    ' if t['met'] else 'NOT met'}  {t['target']}: {t['detail']}")
    return results


def training_found(runs: dict) -> float:
    """[s] The training that the seeds' stages did not time: a stage that finds its critics trained
    (a phase finished before it, in an earlier run or another folder) spends no time training them,
    so the phases' own training times, from their folders, are added where a stage took less. A
    phase without its time counts 0 (the total stays a lower bound)."""
    missing = 0.0
    for r in runs.values():  # a loop over the seeds
        own = sum(t["wall_s"] for t in r["training"].values()
                  if isinstance(t["wall_s"], (int, float)) and math.isfinite(t["wall_s"]))
        missing += max(own - r["wall_s"]["training"], 0.0)
    return missing


def _timings(stored: dict) -> dict:
    """The wall times a run wrote (`TIMINGS`): seconds per step, their total, and whether the run
    was resumed (its total is then a lower bound, the stages' own times over the processes); a
    file of an older version holds the seconds alone."""
    if "seconds" in stored:
        return stored
    return {"seconds": stored, "total_s": sum(stored.values()), "resumed": False}


#: Options that change how fast an experiment runs, not what it finds.
HOW = ("jobs", "threads")


def _same_experiment(config: ExperimentConfig, path: Path) -> None:
    """The experiment's options beside its stages; a folder of an experiment with other options is refused,
    so that no stage of one is taken for a stage of another."""
    from stlkit.errors import UsageError

    what = {k: v for k, v in config.to_json().items() if k not in HOW and k != "out"}
    if path.exists():
        before = json.loads(path.read_text())
        changed = sorted(k for k in set(what) | set(before) if what.get(k) != before.get(k))
        if changed:
            raise UsageError(f"{path.parent}: holds an experiment with other options ({', '.join(changed)}); "
                             "run it with the same options, or choose another --out")
    else:
        write_text(path, json.dumps(what, indent=1) + "\n")


class _Inline:
    """A pool of no processes: each task runs when submitted (`--jobs 1`)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *args):
        value = fn(*args)

        class Done:
            def result(self):
                return value

        return Done()


def _join(parts: list[dict], held: list[Case]) -> list[dict]:
    """The episodes of a planner's parts, back in the held-out cases' order."""
    by_case = {e["case"]: e for p in parts for e in p["episodes"]}
    return [by_case[c.name] for c in held]


def _case_table(all_cases: list[Case]) -> dict:
    table: dict[str, dict[str, int]] = {}
    for c in all_cases:  # a loop over the cases: a few hundred
        row = table.setdefault(c.kind, {"train": 0, "held_out": 0})
        row["held_out" if c.held_out else "train"] += 1
    return table


def machine(config: ExperimentConfig) -> dict:
    """What the wall times were measured on."""
    import os
    import platform

    import torch

    return {"cpu_cores": os.cpu_count(), "jobs": config.jobs, "torch_threads": config.threads,
            "processor": platform.machine(), "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__}


def _plain(o):
    """JSON-ready: numpy scalars to Python, NaN to None, tuples to lists, int keys to strings; floats
    to 6 decimals, but a value that would round to 0 keeps 6 significant digits: a robustness of
    -3e-8 is a broken rule, which -0.0 would count as kept."""
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    if isinstance(o, (np.floating, float)):
        x = float(o)
        if not math.isfinite(x):
            return None
        r = round(x, 6)
        return r if r != 0 or x == 0 else float(f"{x:.6g}")
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    return o


# --------------------------------------------------------------------------- shipping the critics

#: The package folder of the critics that `stlkit demo` and `stlkit simulate --critic shipped` use.
SHIPPED = Path(__file__).parent / "critics"
SHIPPED_FILES = ("critic.pt", "config.json", "metrics.csv")


def ship(run_dir: Path, dest: Path = SHIPPED, phases: tuple[str, ...] = PHASES) -> list[Path]:
    """Copy the shipped seed's (`shipped_seed`) final critics, configs and metrics from an experiment folder into
    `dest/<rule>/`, and into `dest/experiment.json` the learned planner (its base, horizon, value budget
    and the weight chosen for that seed) and what the demo needs to rebuild held-out windows.

    An experiment that has not finished ships the best of its finished seeds; experiment.json then
    says so (`complete` false, `finished_seeds`, no `targets`, which need every seed).

    The weights are stored in half precision (float16): a third of a megabyte less per critic, and
    V changes by less than a part in a thousand (torch casts them back when they are loaded).
    """
    from stlkit.errors import UsageError
    from stlkit.planner.plan import RULEBOOK_HORIZON, VALUE_BUDGET

    results = Path(run_dir) / "results.json"
    if results.exists():
        r = json.loads(results.read_text())
        c, seed, targets = r["config"], int(r["shipped_seed"]), r["targets"]
        runs = {int(k): v for k, v in r["seeds"].items()}
    else:  # an unfinished experiment: the best of the seeds it has finished, chosen as `shipped_seed` chooses
        try:
            c = json.loads((Path(run_dir) / "config.json").read_text())
        except (OSError, ValueError):
            raise UsageError(f"{run_dir}: holds no experiment (no config.json)") from None
        runs = {int(k): json.loads(f.read_text()) for k in c["seeds"]
                if (f := Path(run_dir) / "seeds" / str(k) / "result.json").exists()}
        if not runs:
            raise UsageError(f"{run_dir}: no training seed has finished; run the experiment on before shipping")
        seed, targets = shipped_seed(runs), []
    Path(dest).mkdir(parents=True, exist_ok=True)
    meta = {"scenarios": c["scenarios"], "held_out": c["held_out"], "seed": c["seed"], "steps": c["steps"],
            "training_seed": int(seed), "highd": bool(c.get("highd")), "critic_weight": runs[seed]["weight"],
            "planner": {"base": REFERENCE, "rulebook": True, "horizon": RULEBOOK_HORIZON,
                        "value_budget": VALUE_BUDGET},
            "target": c["target"], "backup": c.get("backup", "policy"), "finished_seeds": sorted(runs),
            "complete": results.exists(), "targets": targets}
    write_text(Path(dest) / "experiment.json", json.dumps(meta, indent=1) + "\n")
    written = [Path(dest) / "experiment.json"]
    for rule in phases:  # a loop over the three critics
        src, dst = Path(run_dir) / "seeds" / str(seed) / "critics" / rule, Path(dest) / rule
        missing = [f for f in SHIPPED_FILES if not (src / f).exists()]
        if missing:
            raise UsageError(f"{src}: no finished training phase to ship (missing {', '.join(missing)})")
        dst.mkdir(parents=True, exist_ok=True)
        config = portable(json.loads((src / "config.json").read_text()), Path(run_dir))
        write_text(dst / "config.json", json.dumps(config, indent=2) + "\n")
        shutil.copyfile(src / "metrics.csv", dst / "metrics.csv")
        written += [dst / "config.json", dst / "metrics.csv"]
        written.append(save_half(src / "critic.pt", dst / "critic.pt", Path(run_dir)))
    return written


def portable(config: dict, run_dir: Path) -> dict:
    """A training run's configuration with its output folder relative to the experiment's folder.

    Why: the folder the experiment ran in is a path of the machine that ran it, which the package
    must not carry; within the experiment (`seeds/<seed>/critics/<rule>`) it still says where the
    critic came from.
    """
    out = config.get("out")
    if out is None:
        return config
    try:
        rel = Path(out).resolve().relative_to(Path(run_dir).resolve())
    except ValueError:
        rel = Path(*Path(out).parts[-4:])  # not inside it: the seed and rule part alone
    return {**config, "out": rel.as_posix()}


def save_half(src: Path, dst: Path, run_dir: Path | None = None) -> Path:
    """The checkpoint at `src` rewritten at `dst` with float16 weights and no optimizer state (and, given the
    experiment's folder, its configuration `portable`)."""
    from stlkit.learning.checkpoint import load_checkpoint, restore, save_checkpoint
    from stlkit.learning.critic import Critic

    ck = load_checkpoint(src)
    critic = Critic(**ck["critic"])
    restore(ck, critic)
    config = ck["config"] if run_dir is None else portable(ck["config"], run_dir)
    return save_checkpoint(dst, critic.half(), None, step=ck["step"], config=config, rng=ck["rng"])
