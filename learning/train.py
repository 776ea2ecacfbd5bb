"""Train the critic of one rule: the planner drives, and the critic learns the value of what it sees.

An actor-critic whose actor is the lattice planner (cleanrl's layout: one file, top to bottom).
The baseline planner, with the current critic added to its cost as -w·V, drives episodes in
recorded traffic greedily; a new episode draws its scenario, start, goal and sign at random. Every
executed 0.1 s step is a transition (the environment executes five per planning cycle) whose
reward is the rule's robustness plus the progression towards the goal (`stlkit.learning.rewards`).
After each rollout of 256 steps the critic is fitted to TD(λ) targets (GAE, γ = 0.99) by 8 epochs
of minibatches of 32. One run per rule; each gives its own critic, and the planner combines any
number of them with weights.

The run folder holds `config.json`, `metrics.csv` (one row per update), `checkpoint.pt` (the
latest, written atomically), `critic.pt` (the final critic) and `curves.png`. A checkpoint ends the
episode in progress (cut off, so its last target bootstraps from V): the environment then holds
nothing that a checkpoint lacks, and a resumed run draws, drives and fits exactly what the
uninterrupted run would have.

    stlkit train --rule R_I6 --steps 20000 --out runs/i6
"""

from __future__ import annotations

import csv
import json
import math
import random
import time
from collections import deque
from dataclasses import asdict, fields, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from stlkit.errors import DataError, UsageError
from stlkit.learning.agent import POINTS, CriticCost
from stlkit.learning.args import Args
from stlkit.learning.backup import best_continuation, bootstrap_cost
from stlkit.learning.checkpoint import load_checkpoint, restore, rng_state, save_checkpoint, set_rng_state
from stlkit.learning.critic import Critic
from stlkit.learning.graph import Graph, StateBatch, build_graph
from stlkit.learning.rewards import step_rewards
from stlkit.learning.td import explained_variance, fit_value, gae, make_optimizer
from stlkit.planner.lattice import PlannerConfig
from stlkit.planner.plan import baseline
from stlkit.planner.rules_cost import RuleCost, take
from stlkit.planner.sim import EnvConfig, ReplayEnv
from stlkit.traffic.files import replacing, write_text
from stlkit.traffic.rulefiles import load_rules

METRICS = ("step", "explained_variance", "episode_reward_mean", "value_loss", "steps_per_second")
#: Options that may differ when a run is resumed: they do not change what it computes.
RESUMABLE = ("steps", "resume", "threads", "out")
#: Each option's default, as run_config writes it.
DEFAULTS = {f.name: f.default for f in fields(Args)}

#: A reward: the reward of each executed step of a step's info, (n,), given the episode's goal x [m].
Reward = Callable[[dict, float], np.ndarray]


def training_traffic(seed: int) -> list:
    """The default traffic to train in: three generated 10-minute recordings, both directions each.

    One with slow trucks to overtake (the no-overtaking rule, and driving faster than traffic on the
    left), one dense with close cut-ins and hard braking (the safe distance), and a two-lane road
    whose left lane is a queue (the exceptions of driving faster than the left lane).
    """
    from stlkit.traffic.generator import GeneratorConfig, generate_recording

    configs = [GeneratorConfig(duration=600.0, seed=seed, density=16.0, slow_trucks=0.5),
               GeneratorConfig(duration=600.0, seed=seed, density=24.0, cut_ins=0.2, hard_braking=2.0),
               GeneratorConfig(duration=600.0, seed=seed, lanes=2, density=14.0, congested_left=12.0)]
    return [s for k, c in enumerate(configs, 1) for s in generate_recording(c, recording_id=k)]


def read_traffic(folder: Path) -> list:
    """Every driving direction of every recording in a folder."""
    from stlkit.traffic.recordings import read_scenarios, recording_files

    scenarios = [s for path in recording_files(folder) for s in read_scenarios(path) if s.traffic.num_vehicles]
    if not scenarios:
        raise UsageError(f"--scenarios {folder}: the recordings hold no vehicles")
    return scenarios


def executed_states(env: ReplayEnv, info: dict) -> StateBatch:
    """The states of the samples a step executed, (n,): the ego there, among the others at those samples."""
    frames = np.asarray(info["frame"])  # (n,) episode samples
    t0, t1 = int(frames[0]), int(frames[-1]) + 1
    others = env.others(t0, t1)  # (N, n) as they drove: recorded, or simulated when the traffic reacts
    e = info["ego"]
    return StateBatch.from_dense(env.scenario.road, others, frames - t0, x=e["x"], y=e["y"], vx=e["vx"], vy=e["vy"],
                                 ax=e["ax"], yaw_rate=e["yaw_rate"], heading=e["heading"], goal_x=env.setup.goal_x,
                                 goal_y=env.setup.ego.y)


@torch.no_grad()
def values(critic: Critic, graph: Graph) -> np.ndarray:
    """V of every state of a graph, (B,)."""
    return critic(graph).double().numpy()


def run_config(args: Args, scenarios: Sequence | None) -> dict:
    """What the run computes, as plain values: written to config.json and into every checkpoint."""
    config = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(args).items()}
    config["scenarios"] = (f"{len(scenarios)} given" if scenarios is not None else
                           str(args.scenarios) if args.scenarios is not None else "generated")
    return {**config, "points": list(POINTS), "reduce": "mean", "metrics": list(METRICS)}


def resume_from(run: Path, config: dict, critic: Critic, optimizer: torch.optim.Optimizer,
                rng: np.random.Generator) -> int:
    """Load the run's last checkpoint into the critic, the optimizer and the generators; its step.

    Refuses a checkpoint of another run (other options than RESUMABLE) with a DataError, and drops
    the metrics rows written after the checkpoint, which the resumed run computes again.
    """
    path = run / "checkpoint.pt"
    ck = load_checkpoint(path)
    # An option the checkpoint does not name did not exist when it was written: the run had its default.
    written = {**DEFAULTS, **ck["config"]}
    differ = {k: (written.get(k), v) for k, v in config.items() if k not in RESUMABLE and written.get(k) != v}
    if differ:
        shown = ", ".join(f"{k}: {a!r} there, {b!r} here" for k, (a, b) in sorted(differ.items()))
        raise DataError(f"the checkpoint belongs to another run ({shown})", file=str(path))
    restore(ck, critic, optimizer)
    set_rng_state(ck["rng"], rng)
    rows = [r for r in read_metrics(run / "metrics.csv") if int(r["step"]) <= ck["step"]]
    write_metrics(run / "metrics.csv", rows)
    return int(ck["step"])


def read_metrics(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def write_metrics(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, METRICS)
        w.writeheader()
        w.writerows(rows)


def append_metrics(path: Path, row: dict) -> None:
    with path.open("a", newline="") as f:
        csv.DictWriter(f, METRICS).writerow(row)


def trailing_mean(y: np.ndarray, n: int) -> np.ndarray:
    """The mean of the last n values up to each one, NaNs left out (NaN where all n are)."""
    ok = np.isfinite(y)
    total = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])  # (len + 1,)
    count = np.concatenate([[0], np.cumsum(ok)])
    i = np.arange(1, len(y) + 1)
    j = np.maximum(i - n, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (total[i] - total[j]) / (count[i] - count[j])


def plot_curves(run: Path) -> Path:
    """curves.png: explained variance and episode reward mean over the training steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(run / "metrics.csv")
    step = [int(r["step"]) for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    for ax, key, label in zip(axes, ("explained_variance", "episode_reward_mean"),
                              ("explained variance", "episode reward mean")):
        y = np.array([float(r[key]) for r in rows])
        ax.plot(step, y, marker=".", lw=0.8, alpha=0.45, label="per update")
        ax.plot(step, trailing_mean(y, 10), lw=2, color="C0", label="mean of the last 10 updates")
        ax.set(xlabel="environment step", ylabel=label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize="small")
    axes[0].set_ylim(min(-0.1, axes[0].get_ylim()[0]), 1.05)
    fig.suptitle(f"{run.name}: {json.loads((run / 'config.json').read_text())['rule']}")
    with replacing(run / "curves.png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return run / "curves.png"


def lock_run(run: Path):
    """An exclusive lock on a run folder, so that two trainers never write one run; the open file
    holds it until the process ends (or the file is closed)."""
    import fcntl

    handle = open(run / ".lock", "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise UsageError(f"{run}: another stlkit train is writing this run; wait for it, or choose another "
                         "--out") from None
    return handle


def train(args: Args, scenarios: Sequence | None = None, progress: bool = True,
          reward: Reward | None = None) -> Path:
    """Run (or resume) a training run; returns its folder.

    `scenarios` (recordings as Scenarios, or TrainingScenarios driven as they are) replace the
    default traffic; `reward` replaces the rule's reward (for tests: a toy reward).
    """
    run = args.out
    config = run_config(args, scenarios)
    reward = reward or (lambda info, goal_x: step_rewards(info, args.rule, goal_x, args.target))

    # Seeding: the critic's weights from torch's generator; every other draw (episodes, minibatches)
    # from one NumPy generator, whose state every checkpoint keeps.
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    critic = Critic(value_scale=args.value_scale)
    optimizer = make_optimizer(critic, args.lr, args.weight_decay)

    # A run that is there is refused before any traffic is read or generated; then the input: a
    # run folder is made only for a run that can start.
    started = (run / "checkpoint.pt").exists()
    if started and not args.resume:
        raise UsageError(f"{run} already holds a run: --resume continues it, or choose another --out")
    traffic = scenarios if scenarios is not None else (
        read_traffic(args.scenarios) if args.scenarios is not None else training_traffic(args.seed))
    run.mkdir(parents=True, exist_ok=True)
    lock = lock_run(run)  # held until the run ends
    for stale in run.glob(".*.tmp*"):  # what a killed process was writing
        stale.unlink(missing_ok=True)
    if started:
        step = resume_from(run, config, critic, optimizer, rng)
    else:  # nothing to resume (a run stopped before its first checkpoint): start afresh
        write_metrics(run / "metrics.csv", [])
        step = 0
    write_text(run / "config.json", json.dumps(config, indent=2) + "\n")

    # The actor: the baseline planner (standard costs and the immediate rule cost) with the
    # current critic as a value cost. The critic is the same object the optimizer updates.
    value = CriticCost(critic, POINTS, "mean", name=f"value_{args.rule}")
    actor = baseline(PlannerConfig(level=args.level, horizon=args.horizon), rulebook_mode=args.rulebook,
                     critics=[(value, args.value_weight)] if args.value_weight else [])
    # With a teacher, the actor only rolls each episode in, and the teacher drives what is learnt.
    teacher = baseline(PlannerConfig(level=args.level, horizon=args.teacher_horizon), rulebook_mode=True) \
        if args.teacher_horizon else None
    env = ReplayEnv(traffic, teacher or actor, EnvConfig(time_limit=args.time_limit, rules=(args.rule,)),
                    rules=load_rules(args.rules) if args.rules is not None else None)

    def reset() -> Graph:
        """A new episode (scenario, start, goal and sign drawn from its seed), rolled in when there is a
        teacher; the graph of the state the learnt part starts from."""
        while True:  # until a roll-in leaves an episode going on (one draw without a teacher)
            _, info = env.reset(seed=int(rng.integers(2**31)))
            cycles = int(rng.integers(round(args.roll_in / actor.config.replan_interval) + 1)) if teacher else 0
            done = False
            for _ in range(cycles):  # ALGO LOGIC: roll in with the actor; nothing of it is learnt
                _, _, terminated, truncated, info = env.step(actor.plan(actor_situation()).trajectory)
                if terminated or truncated:
                    done = True
                    break
            if not done:
                return last_state(info)

    def actor_situation():
        """The situation for the actor, the others cut to its own (shorter) horizon."""
        s = env.situation()
        return replace(s, others=take(s.others, slice(None), 0, s.now + actor.config.steps + 1))

    def explored(plan=None):
        """None (the planner chooses), or in a share `explore` of the cycles a random valid candidate
        (of `plan`, the planner's plan of this cycle when it is known)."""
        if not args.explore or rng.random() >= args.explore:
            return None if plan is None else plan.trajectory
        plan = plan or env.plan()
        valid = np.flatnonzero(plan.selection.valid)
        return plan.candidates.take([int(rng.choice(valid))]) if len(valid) else plan.trajectory

    def last_state(info) -> Graph:
        """The graph of the state a step ended in."""
        g = build_graph(executed_states(env, info), hops=len(critic.convs))
        return g if g.num_graphs == 1 else g.subset([g.num_graphs - 1])

    def macro_step() -> list[tuple[Graph, float, bool, bool]]:
        """One planning cycle: (next state, reward, terminated, truncated) of each step it executed."""
        _, _, terminated, truncated, info = env.step(explored())
        g = build_graph(executed_states(env, info), hops=len(critic.convs))  # the n states reached
        r = reward(info, env.setup.goal_x)  # (n,)
        n = len(r)
        return [(g.subset([k]), float(r[k]), terminated and k == n - 1, truncated and k == n - 1) for k in range(n)]

    # With the best-continuation backup, the targets are those of the planning instants, backed up
    # over the candidates by the critic as it is during the rollout (`stlkit.learning.backup`).
    judge = RuleCost.compile(actor.config.dt, load_rules(args.rules), names=(args.rule,), length=actor.config.length,
                             width=actor.config.width) if args.backup == "best" else None
    bootstrap = bootstrap_cost(critic) if args.backup == "best" else None

    def best_rollout(state: Graph | None, episode_return: float):
        """Planning cycles until T steps have been executed: the graphs (B,) of their planning instants,
        the targets (B,), the returns of the episodes that ended, and the state and return carried on."""
        states, targets, finished, t = [], [], [], 0
        while t < T:
            if state is None:
                state, episode_return = reset(), 0.0
            situation = env.situation()
            plan = env.planner.plan(situation)
            states.append(state)
            targets.append(best_continuation(plan, situation, judge, args.rule, bootstrap, args.target, args.gamma))
            _, _, terminated, truncated, info = env.step(explored(plan))
            r = reward(info, env.setup.goal_x)  # (n,) for the record
            episode_return += float(r.sum())
            t += len(r)
            if bar is not None:
                bar.update(len(r))
            state = last_state(info)
            if terminated or truncated:
                finished.append(episode_return)
                state = None
        return Graph.cat(states), np.asarray(targets), finished, state, episode_return, t

    def log(step: int, ev: float, finished: list, stats: dict, steps: int, checkpoint: bool, started: float) -> None:
        """The update's row of metrics.csv, the checkpoint when one is due, and the progress bar."""
        row = {"step": step, "explained_variance": ev,
               "episode_reward_mean": float(np.mean(finished)) if finished else math.nan,
               "value_loss": stats["value_loss"], "steps_per_second": steps / (time.perf_counter() - started)}
        append_metrics(run / "metrics.csv", row)
        if checkpoint:
            save_checkpoint(run / "checkpoint.pt", critic, optimizer, step=step, config=config, rng=rng_state(rng))
        if bar is not None:
            bar.set_postfix(ev=f"{ev:.3f}", reward=f"{row['episode_reward_mean']:.1f}", refresh=False)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=args.steps, initial=min(step, args.steps), unit="step", dynamic_ncols=True,
                   disable=None)  # None: off when stderr is not a terminal
    state: Graph | None = None  # the current state; None: start a new episode
    pending: deque = deque()  # steps of the last planning cycle not yet taken into a rollout
    episode_return = 0.0
    T = args.rollout
    kept: list[tuple[Graph, np.ndarray]] = []  # with --backup best: the planning instants since the last checkpoint
    while step < args.steps:
        started = time.perf_counter()
        if args.backup == "best":
            # ALGO LOGIC: planning cycles of T steps, each planning instant backed up over its candidates
            # Each update fits every planning instant since the last checkpoint, at the target it was
            # given when it was driven: a planning cycle gives one state where a policy rollout gives
            # five, and the few states where a violation can still be avoided are worth more than one fit.
            rollout, returns, finished, state, episode_return, executed = best_rollout(state, episode_return)
            step += executed  # T or a few steps more: the last planning cycle is executed whole
            every = T * args.checkpoint_every
            checkpoint = step // every > (step - executed) // every or step >= args.steps
            if checkpoint:
                state = None  # the checkpoint cuts the episode in progress off
            v = values(critic, rollout)  # (B,)
            ev = explained_variance(v, returns)
            kept.append((rollout, returns))
            stats = fit_value(critic, Graph.cat([g for g, _ in kept]), np.concatenate([r for _, r in kept]), optimizer,
                              args.max_grad_norm, epochs=args.epochs, batch_size=args.batch_size, rng=rng)
            if checkpoint:  # a resumed run starts from a checkpoint with nothing kept: so does this one
                kept.clear()
            log(step, ev, finished, stats, executed, checkpoint, started)
            continue
        # ALGO LOGIC: a rollout of T environment steps, greedily driven by the planner
        states, nexts = [], []  # (T,) graphs of s_t and s_{t+1}
        rewards, terminated, truncated = np.zeros(T), np.zeros(T, dtype=bool), np.zeros(T, dtype=bool)
        finished = []  # returns of the episodes that ended in this rollout
        for t in range(T):
            if state is None:
                state, pending, episode_return = reset(), deque(), 0.0
            if not pending:
                pending.extend(macro_step())
            nxt, rewards[t], terminated[t], truncated[t] = pending.popleft()
            states.append(state)
            nexts.append(nxt)  # after a truncation, the state the episode was cut off in
            episode_return += rewards[t]
            if terminated[t] or truncated[t]:
                finished.append(episode_return)
                state = None
            else:
                state = nxt
            if bar is not None:
                bar.update(1)
        step += T
        update = step // T
        checkpoint = update % args.checkpoint_every == 0 or step >= args.steps
        if checkpoint and state is not None:  # the checkpoint cuts the episode in progress off
            truncated[-1], state = True, None

        # ALGO LOGIC: TD(λ) targets from the values before the update, then the fit
        rollout = Graph.cat(states)
        v, v_next = values(critic, rollout), values(critic, Graph.cat(nexts))  # (T,) each
        _, returns = gae(rewards, v, v_next, terminated, truncated, args.gamma, args.lam)
        ev = explained_variance(v, returns)
        stats = fit_value(critic, rollout, returns, optimizer, args.max_grad_norm, epochs=args.epochs,
                          batch_size=args.batch_size, rng=rng)

        log(step, ev, finished, stats, T, checkpoint, started)
    if bar is not None:
        bar.close()

    save_checkpoint(run / "critic.pt", critic, step=step, config=config, rng=rng_state(rng))
    plot_curves(run)
    lock.close()
    return run

