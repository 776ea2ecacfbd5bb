"""The closed loop: the ego drives through recorded traffic, replayed or reacting to it.

An episode takes a recording (highD, the generator, or built by hand), resamples it to the
planner's dt and cuts a training scenario from it with `stlkit.traffic.training.cut_scenario`: a window,
the ego 150–350 m before its goal at 15 m/s in a gap at least 3 m from every vehicle's box, and a
no-overtaking sign (or it drives a training scenario cut beforehand). The others replay their
recording, as in the paper's setup, or (`EnvConfig(traffic="reactive")`) start from it and are
driven by the generator's IDM and MOBIL, reacting to the ego (`stlkit.planner.reactive`); every
collision is attributed (`stlkit.planner.attribution`). The ego follows the chosen trajectory
exactly for one replanning interval (0.5 s = 5 steps), then the planner is asked again. An episode ends at the
goal, at a collision, when the ego leaves the road, at the time limit, or when the recording has
no more future to plan against.

`ReplayEnv` follows the Gymnasium API. The action is the trajectory to follow (`Candidates`, a
batch of one, starting at the ego's current state), or None to let the built-in planner choose.
The observation is an `Observation` (the ego, the vehicles around it now, the road, the goal);
`info` carries the executed states and each rule's robustness at them, so rewards need no second
evaluation. `env.episode()` is the episode as a Scenario with the ego added, for `write_plain`
and `stlkit check`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence, Union

import gymnasium
import numpy as np

from stlkit.lang.program import RuleSet
from stlkit.planner import attribution
from stlkit.planner.collision import overlap
from stlkit.planner.lattice import Candidates, FrenetState, planar_kinematics
from stlkit.planner.plan import Plan, Planner, Situation, baseline
from stlkit.planner.reactive import ReactiveTraffic
from stlkit.planner.replace import MovingStart
from stlkit.planner.rules_cost import EGO_SIGNALS, RuleCost
from stlkit.traffic.training import TrainingScenario, cut_scenario
from stlkit.traffic.world import CHANNELS, Dense, Road, Scenario, Traffic, extents

#: The ego's executed channels: the Traffic channels and the path's planar quantities.
EGO_CHANNELS = CHANNELS + ("v", "a", "yaw_rate", "curvature")


# --------------------------------------------------------------------------- resampling


def resample(traffic: Traffic, dt: float) -> Traffic:
    """The traffic on a grid of dt [s], interpolated linearly between the recorded samples.

    New sample j is at time j·dt on the same clock as the recording (sample s at s·traffic.dt).
    A vehicle gets every new sample inside its recorded span; one shorter than dt may get none and
    is dropped. The heading is interpolated through its sine and cosine. At 25 Hz → 10 Hz every
    second new sample falls on a recorded one and the others halfway between two.
    """
    if math.isclose(traffic.dt, dt, rel_tol=1e-12):
        return traffic
    eps = 1e-9
    first = np.ceil(traffic.start * traffic.dt / dt - eps).astype(np.int64)  # (N,) first new sample
    last = np.floor((traffic.end - 1) * traffic.dt / dt + eps).astype(np.int64)
    n = np.maximum(last - first + 1, 0)  # (N,)
    slot = np.repeat(np.arange(len(n)), n)  # (R',) vehicle of each new row
    j = first[slot] + np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)  # (R',) new sample index
    u = np.clip(j * dt / traffic.dt - traffic.start[slot], 0.0, traffic.count[slot] - 1.0)  # row within vehicle
    i = np.minimum(np.floor(u + eps).astype(np.int64), np.maximum(traffic.count[slot] - 2, 0))
    w = np.clip(u - i, 0.0, 1.0)
    lo = traffic.offsets[slot] + i
    hi = np.minimum(lo + 1, traffic.offsets[slot + 1] - 1)

    def mix(a):
        return a[lo] * (1.0 - w) + a[hi] * w

    rows = {c: mix(getattr(traffic, c)) for c in CHANNELS if c != "heading"}
    rows["heading"] = np.arctan2(mix(np.sin(traffic.heading)), mix(np.cos(traffic.heading)))
    kept = n > 0
    return Traffic(dt=float(dt), ids=traffic.ids[kept], start=first[kept],
                   offsets=np.concatenate([[0], np.cumsum(n[kept])]).astype(np.int64),
                   length=traffic.length[kept], width=traffic.width[kept], vehicle_class=traffic.vehicle_class[kept],
                   box=None if traffic.box is None else np.stack([mix(traffic.box[:, 0]), mix(traffic.box[:, 1])], axis=1),
                   **rows)


# --------------------------------------------------------------------------- the episode's set-up


@dataclass(frozen=True)
class EnvConfig:
    """How episodes are set up and ended."""

    time_limit: float = 40.0  # [s]
    clear_time: float = 2.0  # [s] see `setup_episode`; 0 takes the cutter's start as it is
    redraws: int = 20  # cuts tried for a clear start before the last one is taken anyway
    sensor_range: float = 100.0  # [m] the vehicles in the observation
    rules: tuple[str, ...] | None = None  # whose robustness `info` reports; default: the rule book's
    prediction: str = "recorded"  # what the planner sees of the others' future: "recorded" or "constant_velocity"
    #: how the others drive: "replay" their recording, or "reactive" (IDM + MOBIL from their recorded
    #: start, see `stlkit.planner.reactive`); reactive traffic has no recorded future, so the planner
    #: then sees a constant-velocity prediction whatever `prediction` says
    traffic: str = "replay"

    def __post_init__(self) -> None:
        if self.prediction not in ("recorded", "constant_velocity"):
            raise ValueError(f"prediction must be 'recorded' or 'constant_velocity', got {self.prediction!r}")
        if self.traffic not in ("replay", "reactive"):
            raise ValueError(f"traffic must be 'replay' or 'reactive', got {self.traffic!r}")


def setup_episode(recording: Scenario, rng: np.random.Generator, config: EnvConfig, length: float, width: float,
                  horizon: int) -> TrainingScenario:
    """A window of the recording with the ego's start, goal and sign, by `stlkit.traffic.training.cut_scenario`.

    The window lasts the time limit and one horizon [samples] (or the whole recording, if shorter).
    Because the others do not react, a start is drawn again (up to `redraws` times) while a vehicle
    replaying its recording would reach the ego's box within `clear_time`, were the ego to keep its
    speed: a fast car right behind would hit the ego before any plan could help. A road that has a
    no-overtaking sign of its own keeps it and gets none added.
    """
    dt = recording.traffic.dt
    duration = min(config.time_limit + horizon * dt, recording.traffic.num_samples * dt)
    for _ in range(max(config.redraws, 1)):
        setup = cut_scenario(recording, rng, duration=duration, ego_length=length, ego_width=width)
        if is_clear(setup, config.clear_time):
            break
    own = [s.x for s in recording.road.signs if s.kind == "no_overtaking"]
    if own:
        setup = replace(setup, scenario=replace(setup.scenario, road=recording.road), sign_x=own[0])
    return setup


def is_clear(setup: TrainingScenario, seconds: float) -> bool:
    """No vehicle's box meets the ego's within `seconds` [s] while the ego keeps its start speed."""
    tr, ego = setup.scenario.traffic, setup.ego
    steps = np.arange(round(seconds / tr.dt) + 1)  # (S,)
    d = tr.window(0, len(steps))  # (N, S), NaN where absent
    ex = ego.x + ego.speed * steps * tr.dt  # (S,) [m]
    with np.errstate(invalid="ignore"):
        meet = ((np.abs(d.x - ex) <= (d.length[:, None] + ego.length) / 2)
                & (np.abs(d.y - ego.y) <= (d.width[:, None] + ego.width) / 2))
    return not meet.any()


def resampled(setup: TrainingScenario, dt: float) -> TrainingScenario:
    """The training scenario with its traffic at dt [s]; its sample 0 (the start) stays at time 0."""
    return replace(setup, scenario=replace(setup.scenario, traffic=resample(setup.scenario.traffic, dt)))


# --------------------------------------------------------------------------- observation


@dataclass(frozen=True)
class EgoState:
    """The ego's state in the road frame."""

    x: float  # [m] centre
    y: float  # [m]
    vx: float  # [m/s]
    vy: float  # [m/s]
    ax: float  # [m/s²]
    ay: float  # [m/s²]
    heading: float  # [rad]
    v: float  # [m/s] speed along the heading
    a: float  # [m/s²] along the heading
    yaw_rate: float  # [rad/s]
    curvature: float  # [1/m]

    def frenet(self) -> FrenetState:
        """Where the next plan starts: s = x, d = y on the straight road."""
        return FrenetState(self.x, self.vx, self.ax, self.y, self.vy, self.ay)


@dataclass(frozen=True, eq=False)
class Others:
    """The M other vehicles present now within the sensor range, nearest first."""

    ids: np.ndarray  # (M,) int
    x: np.ndarray  # (M,) [m] centre
    y: np.ndarray  # (M,) [m]
    vx: np.ndarray  # (M,) [m/s]
    vy: np.ndarray  # (M,) [m/s]
    heading: np.ndarray  # (M,) [rad]
    length: np.ndarray  # (M,) [m]
    width: np.ndarray  # (M,) [m]

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True, eq=False)
class Observation:
    """What the ego senses now: itself, the vehicles around it, the road (with its signs) and the goal."""

    time: float  # [s] since the start of the episode
    ego: EgoState
    others: Others
    road: Road
    goal_x: float  # [m]
    goal_y: float  # [m]


# --------------------------------------------------------------------------- the environment


def zero_reward(info: dict) -> float:
    return 0.0


#: What an environment drives through: recordings, cut anew at every reset, or training scenarios as cut.
Source = Union[Scenario, TrainingScenario]


class ReplayEnv(gymnasium.Env):
    """Episodes of the ego among replayed traffic, one planning interval per step.

    scenarios: recordings (`Scenario`: every reset cuts a window with a start, a goal and a sign
    from it, see `setup_episode`) or training scenarios (`TrainingScenario`: used as they are);
    each reset draws one. planner: chooses when `step(None)` is called, and sets dt, horizon and
    replanning interval (default: the baseline). reward: a function of the step's `info`, default 0.
    The ego is the planner's vehicle; it starts at sample 0 of the training scenario.

    reset(seed=None, options=None) -> (Observation, info); options may hold "scenario": an index
    into `scenarios`, or a `TrainingScenario` to drive instead. step(action) -> (Observation, reward,
    terminated, truncated, info) with action a `Candidates` batch of one that starts at the ego's
    current state (at least replan_interval/dt steps long), or None for the built-in planner.

    info holds, for the n samples just executed (n = 5 but fewer at the end of an episode; in
    reset, n = 1 for the start):
      "t": (n,) [s] since the start; "frame": (n,) sample index of the episode file;
      "ego": {channel: (n,)} with EGO_CHANNELS; "robustness": {rule: (n,)}, each rule's body at
      those samples, judged on the ego's history so far and clipped to [-1, 1];
      "collision", "off_road", "goal_reached": bool; "collisions": [{other, frame, kind,
      ego_at_fault}] of the vehicles touching the ego when it collided (`stlkit.planner.attribution`),
      "ego_at_fault": whether any of them is the ego's fault; "termination": None, "goal",
      "collision", "off_road", "time_limit" or "end_of_recording"; "plan": the `Plan` when the
      planner chose (else None); "fallback": whether that plan was the fallback.

    With `EnvConfig(traffic="reactive")` the others start from their recorded state at sample 0 (or
    their recorded entry) and are driven by `stlkit.planner.reactive.ReactiveTraffic`.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenarios: Source | Sequence[Source], planner: Planner | None = None,
                 config: EnvConfig = EnvConfig(), reward: Callable[[dict], float] = zero_reward,
                 rules: RuleSet | None = None) -> None:
        self.scenarios = [scenarios] if isinstance(scenarios, (Scenario, TrainingScenario)) else list(scenarios)
        if not self.scenarios:
            raise ValueError("give at least one scenario")
        self.planner = planner or baseline()
        self.config = config
        self.reward_fn = reward
        pc = self.planner.config
        self.dt, self.horizon = pc.dt, pc.steps
        self.replan_steps = round(pc.replan_interval / pc.dt)
        self.monitor = RuleCost.compile(pc.dt, rules, names=config.rules, length=pc.length, width=pc.width,
                                        radius=None)  # judges as `stlkit check` judges the episode file
        needs = [self.monitor.history_needed()] + ([self.planner.rules.history_needed()] if self.planner.rules else [])
        self.history_steps = max(needs)
        self._resampled: dict[int, Source] = {}
        self._reactive: ReactiveTraffic | None = None  # the others, when they react
        self.setup: TrainingScenario | None = None  # the episode's window (resampled), start, goal and sign

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        choice = (options or {}).get("scenario")
        if isinstance(choice, TrainingScenario):
            setup = source = resampled(choice, self.dt)
        else:
            index = int(self.np_random.integers(len(self.scenarios))) if choice is None else int(choice)
            source = self._source(index)
            pc = self.planner.config
            setup = source if isinstance(source, TrainingScenario) else setup_episode(
                source, self.np_random, self.config, pc.length, pc.width, self.horizon)
        self.setup = setup
        ids = (source.scenario if isinstance(source, TrainingScenario) else source).traffic.ids
        self.ego_id = int(ids.max()) + 1 if len(ids) else 1  # no vehicle of the recording has it
        if isinstance(setup.ego, MovingStart):  # nor the vehicle the ego replaces
            self.ego_id = max(self.ego_id, setup.ego.vehicle + 1)
        n_max = round(self.config.time_limit / self.dt) + self.replan_steps + 1
        self._ego = {c: np.zeros(n_max) for c in EGO_CHANNELS}
        for c, v in (("x", setup.ego.x), ("y", setup.ego.y), ("vx", setup.ego.speed), ("v", setup.ego.speed)):
            self._ego[c][0] = v
        if isinstance(setup.ego, MovingStart):  # a recorded vehicle's whole state (`stlkit simulate --replace`)
            self._start_moving(setup.ego)
        self._rho = {n: np.zeros(n_max) for n in self.monitor.names}
        self._n = 1  # executed samples, the start included
        self._done = False
        self._reactive = None
        if self.config.traffic == "reactive":
            pc = self.planner.config
            self._reactive = ReactiveTraffic(self.scenario.traffic, self.scenario.road, self.np_random, pc.length,
                                             pc.width)
            self._reactive.advance(self._ego, 0)
        rho = self._judge(0)
        return self._observe(), self._info(slice(0, 1), rho, None)

    def step(self, action: Candidates | None = None):
        if self._done:
            raise RuntimeError("the episode has ended; call reset()")
        plan = None
        if action is None:
            plan = self.plan()
            action = plan.trajectory
        path = self._check_action(action)
        m = self.replan_steps
        first = self._n
        k = first + np.arange(m)  # (m,) samples of the new states
        new = {c: path[c][1:m + 1] for c in EGO_CHANNELS}  # (m,) each
        if self._reactive is not None:  # the others react to where the ego will be at each sample
            for c in EGO_CHANNELS:
                self._ego[c][first:first + m] = new[c]
            self._reactive.advance(self._ego, first + m - 1)
        touching, ids, off, goal = self._events(new, k)
        hit = touching.any(axis=0)
        stop = hit | off | goal
        n_new = int(np.argmax(stop)) + 1 if stop.any() else m  # the episode ends at the first event
        for c in EGO_CHANNELS:
            self._ego[c][first:first + n_new] = new[c][:n_new]
        self._n += n_new
        collisions = self._attribute(first + n_new - 1, ids[touching[:, n_new - 1]]) if hit[n_new - 1] else []
        rho = self._judge(first)
        termination = None
        if stop.any():
            i = n_new - 1
            termination = "collision" if hit[i] else "off_road" if off[i] else "goal"
        elif (self._n - 1) * self.dt >= self.config.time_limit - 1e-9:
            termination = "time_limit"
        elif self._n - 1 + self.horizon >= self.scenario.traffic.num_samples:
            termination = "end_of_recording"
        self._done = termination is not None
        info = self._info(slice(first, first + n_new), rho, plan, termination,
                          collision=bool(hit[:n_new].any()), off_road=bool(off[:n_new].any()),
                          goal_reached=bool(goal[:n_new].any()), collisions=[c.to_json() for c in collisions],
                          ego_at_fault=any(c.ego_at_fault for c in collisions))
        terminated = termination in ("goal", "collision", "off_road")
        truncated = termination in ("time_limit", "end_of_recording")
        return self._observe(), float(self.reward_fn(info)), terminated, truncated, info

    # ------------------------------------------------------------------ planning

    def situation(self) -> Situation:
        """What the planner knows now: the ego, the others over its recent past and the horizon, the goal."""
        i = self._n - 1  # the current sample
        h = min(i, self.history_steps)
        others = self._window(i - h, i + self.horizon + 1)
        if self.config.prediction == "constant_velocity" or self._reactive is not None:
            others = _constant_velocity(others, h, self.dt)
        history = {c: self._ego[c][i - h:i].copy() for c in EGO_SIGNALS}
        return Situation(self.ego().frenet(), self.scenario.road, self.setup.goal_x, self.setup.ego.y, others,
                         history, time=i * self.dt)

    def plan(self) -> Plan:
        """The built-in planner's choice for the current state."""
        return self.planner.plan(self.situation())

    # ------------------------------------------------------------------ the record

    def ego(self, i: int | None = None) -> EgoState:
        """The ego's state at episode sample i (default: now)."""
        i = self._n - 1 if i is None else i
        return EgoState(*(float(self._ego[c][i]) for c in ("x", "y", "vx", "vy", "ax", "ay", "heading", "v", "a",
                                                            "yaw_rate", "curvature")))

    @property
    def trajectory(self) -> dict[str, np.ndarray]:
        """The ego's executed states so far, {channel: (n,)}."""
        return {c: v[:self._n].copy() for c, v in self._ego.items()}

    @property
    def robustness(self) -> dict[str, np.ndarray]:
        """Each rule's body robustness at every executed sample so far, {rule: (n,)}."""
        return {r: v[:self._n].copy() for r, v in self._rho.items()}

    def episode(self) -> Scenario:
        """The episode as a Scenario: the other vehicles over its samples and the ego, id `ego_id`.

        Samples are numbered from the start of the episode, so they are the frames of its plain
        trajectory file.
        """
        n, tr = self._n, self.scenario.traffic
        if self._reactive is None:
            vehicles = np.flatnonzero(tr.start < n)
            d = tr.window(0, n, vehicles)
        else:  # those the reactive traffic showed
            vehicles = np.flatnonzero(self._reactive.present[:, :n].any(axis=1))
            d = self._reactive.window(0, n, vehicles)
        ego = {c: self._ego[c][:n][None] for c in CHANNELS}
        channels = {c: np.vstack([getattr(d, c), ego[c]]) for c in CHANNELS}
        pc = self.planner.config
        present = np.vstack([d.present, np.ones((1, n), dtype=bool)])
        traffic = Traffic.from_dense(self.dt, np.append(d.ids, self.ego_id), present,
                                     np.append(d.length, pc.length), np.append(d.width, pc.width),
                                     np.append(tr.vehicle_class[vehicles], "Car").astype(object), **channels)
        s = self.setup
        source = {"simulation": {"ego_id": self.ego_id, "window_start": s.t0, "start_x": s.ego.x, "start_y": s.ego.y,
                                 "goal_x": s.goal_x, "sign_x": s.sign_x if math.isfinite(s.sign_x) else None,
                                 "dt": self.dt, **({"traffic": "reactive"} if self._reactive is not None else {}),
                                 "source": {k: v for k, v in self.scenario.source.items()
                                            if isinstance(v, (int, float, str))}}}
        return Scenario(self.scenario.road, traffic, source)

    # ------------------------------------------------------------------ internals

    @property
    def scenario(self) -> Scenario:
        """The episode's window, resampled to dt, with its sign; sample 0 is the start."""
        return self.setup.scenario

    def _source(self, index: int) -> Source:
        """Recording or training scenario `index`, resampled to dt once."""
        if index not in self._resampled:
            item = self.scenarios[index]
            self._resampled[index] = (resampled(item, self.dt) if isinstance(item, TrainingScenario) else
                                      replace(item, traffic=resample(item.traffic, self.dt),
                                              source={**item.source, "scenario_index": index}))
        return self._resampled[index]

    def others(self, t0: int, t1: int) -> Dense:
        """The other vehicles over episode samples t0 .. t1-1 as they drove: recorded, or simulated when reactive.

        Reactive traffic is known only up to the samples simulated so far (absent beyond).
        """
        return self._window(t0, t1)

    def _window(self, t0: int, t1: int) -> Dense:
        if self._reactive is not None:
            return self._reactive.window(t0, t1)
        tr = self.scenario.traffic
        vehicles = np.flatnonzero((tr.start < t1) & (tr.end > t0))
        return tr.window(t0, t1, vehicles)

    def _start_moving(self, start: MovingStart) -> None:
        """Sample 0 of the ego from a recorded vehicle's state: its velocity, acceleration and what follows from them."""
        for c in ("vy", "ax", "ay"):
            self._ego[c][0] = getattr(start, c)
        heading, v, a, curvature, yaw_rate = planar_kinematics(*(np.array([getattr(start, c)])
                                                                 for c in ("speed", "ax", "vy", "ay")))
        for c, value in (("heading", heading), ("v", v), ("a", a), ("curvature", curvature), ("yaw_rate", yaw_rate)):
            self._ego[c][0] = float(value[0])

    def _attribute(self, k: int, ids: np.ndarray) -> list[attribution.Collision]:
        """Who is at fault in the ego's collision at episode sample k with the vehicles `ids`."""
        lo = max(k - attribution.history_samples(self.dt), 0)
        d = self._window(lo, k + 1)
        rows = np.flatnonzero(np.isin(d.ids, ids))
        d = replace(d, ids=d.ids[rows], length=d.length[rows], width=d.width[rows], present=d.present[rows],
                    **{c: getattr(d, c)[rows] for c in CHANNELS})
        ego = {c: self._ego[c][lo:k + 1] for c in ("x", "y", "heading")}
        pc = self.planner.config
        return attribution.attribute(ego, pc.length, pc.width, d, self.dt, k)

    def _check_action(self, action: Candidates) -> dict[str, np.ndarray]:
        if not isinstance(action, Candidates) or len(action) != 1:
            raise TypeError("the action is a trajectory: a Candidates batch of one (e.g. Plan.trajectory)")
        if action.x.shape[1] < self.replan_steps + 1:
            raise ValueError(f"the trajectory has {action.x.shape[1]} samples; a step follows {self.replan_steps + 1}")
        now = self.ego()
        if abs(action.x[0, 0] - now.x) > 1e-6 or abs(action.y[0, 0] - now.y) > 1e-6:
            raise ValueError(f"the trajectory starts at ({action.x[0, 0]:.3f}, {action.y[0, 0]:.3f}) m, the ego is at "
                             f"({now.x:.3f}, {now.y:.3f}) m")
        return {"x": action.x[0], "y": action.y[0], "vx": action.s_d[0], "vy": action.d_d[0], "ax": action.s_dd[0],
                "ay": action.d_dd[0], "heading": action.heading[0], "v": action.v[0], "a": action.a[0],
                "yaw_rate": action.yaw_rate[0], "curvature": action.curvature[0]}

    def _events(self, new: dict[str, np.ndarray], k: np.ndarray):
        """Which vehicle touches the ego at each new sample (N, m) and their ids (N,); leaving the road and
        reaching the goal at each new sample, (m,) bool each."""
        pc = self.planner.config
        d = self._window(int(k[0]), int(k[-1]) + 1)  # (N, m)
        present = d.present
        hit = overlap(new["x"][None], new["y"][None], new["heading"][None], pc.length, pc.width,
                      np.where(present, d.x, 1e9), np.where(present, d.y, 1e9), np.nan_to_num(d.heading),
                      d.length[:, None], d.width[:, None]) & present  # (N, m)
        _, half_y = extents(pc.length, pc.width, new["heading"])
        road = self.scenario.road
        off = (new["y"] - half_y < road.bounds[0] - 1e-6) | (new["y"] + half_y > road.bounds[-1] + 1e-6)
        return hit, d.ids, off, new["x"] >= self.setup.goal_x

    def _judge(self, first: int) -> dict[str, np.ndarray]:
        """Robustness of each rule at episode samples first .. n-1, stored and returned."""
        lo = max(first - max(self.monitor.reach.values(), default=0), 0)
        others = self._window(lo, self._n)
        ego = {c: self._ego[c][lo:self._n] for c in EGO_SIGNALS}
        rho = self.monitor.along(ego, others, self.scenario.road, first - lo)
        for name, v in rho.items():
            self._rho[name][first:self._n] = v
        return rho

    def _info(self, s: slice, rho, plan: Plan | None, termination: str | None = None, **flags) -> dict:
        frames = np.arange(s.start, s.stop)
        return {"t": frames * self.dt, "frame": frames, "ego": {c: v[s].copy() for c, v in self._ego.items()},
                "robustness": rho, "collision": False, "off_road": False, "goal_reached": False, "collisions": [],
                "ego_at_fault": False, **flags,
                "termination": termination, "plan": plan,
                "fallback": bool(plan is not None and plan.selection.fallback)}

    def _observe(self) -> Observation:
        i = self._n - 1
        ego = self.ego(i)
        d = self._window(i, i + 1)
        dist = np.hypot(d.x[:, 0] - ego.x, d.y[:, 0] - ego.y)
        near = np.flatnonzero(d.present[:, 0] & (dist <= self.config.sensor_range))
        near = near[np.argsort(dist[near], kind="stable")]
        others = Others(d.ids[near], *(getattr(d, c)[near, 0] for c in ("x", "y", "vx", "vy", "heading")),
                        d.length[near], d.width[near])
        return Observation(i * self.dt, ego, others, self.scenario.road, self.setup.goal_x, self.setup.ego.y)


def _constant_velocity(d: Dense, now: int, dt: float) -> Dense:
    """The window with every column after `now` predicted at constant velocity from column `now`."""
    T = d.x.shape[1]
    tau = (np.arange(T) - now).clip(min=0) * dt  # (T,) [s] after now
    here = d.present[:, now:now + 1]  # (N, 1)
    future = np.arange(T) > now

    def extend(a, rate=None):
        pred = a[:, now:now + 1] + (0.0 if rate is None else rate[:, now:now + 1] * tau)
        return np.where(future, np.where(here, pred, np.nan), a)

    return replace(d, x=extend(d.x, d.vx), y=extend(d.y, d.vy), vx=extend(d.vx), vy=extend(d.vy),
                   ax=np.where(future, np.where(here, 0.0, np.nan), d.ax),
                   ay=np.where(future, np.where(here, 0.0, np.nan), d.ay), heading=extend(d.heading),
                   present=np.where(future, here, d.present))


@dataclass
class Rollout:
    """An episode driven by the built-in planner: its infos step by step, and how it ended."""

    infos: list[dict] = field(default_factory=list)
    termination: str | None = None


def rollout(env: ReplayEnv, seed: int | None = None, options: dict | None = None,
            keep_plans: bool = False) -> Rollout:
    """Run one episode with the built-in planner choosing every trajectory.

    The infos keep their plans (about 1 MB each at level 1) only with `keep_plans`.
    """
    _, info = env.reset(seed=seed, options=options)
    out = Rollout([info])
    done = False
    while not done:  # one iteration per replanning interval
        _, _, terminated, truncated, info = env.step(None)
        out.infos.append(info if keep_plans else {**info, "plan": None})
        done = terminated or truncated
    out.termination = info["termination"]
    return out
