"""The experiment's scenarios: seeded 40 s windows of highD-format traffic, split into train and held out.

Every window is a `TrainingScenario` (traffic resampled to the planner's 0.1 s, an ego start, a
goal, a no-overtaking sign) that both planners drive from the same start. Generated windows each
come from a recording of their own, so no held-out window shares a vehicle with a training one.
A share of them is built around the situations the rules are about:

========================  =====  ===================================================  ======
kind                      share  generator options                                    rule
========================  =====  ===================================================  ======
``free``                  40 %   free-flowing traffic, 8–16 veh/km/lane               all
``slow_trucks``           30 %   70 % of the trucks want 17–21 m/s, trucks 35 %       R_I6
``hard_braking``          15 %   6 hard-braking events per minute, 14–18 veh/km/lane  R_G1
``slow_left``             15 %   the left lane a queue at 6–20 m/s                    R_I2
========================  =====  ===================================================  ======

The held-out share (20 % by default; the experiment holds out half) is drawn per kind, so both parts have the same mix. Window i depends only on
(seed, i): the demo builds a few held-out windows without generating the other ninety-odd.

The sign. It stands at a random x in 100–350 m as in the paper, but never so close to the ego's
start that the zone (which begins `detection_range` = 50 m before it and runs to the end of the
section) has already begun or starts within 30 m: an ego that starts in the left lane inside the
zone breaks R_I6 at its first sample whatever it does, and such episodes would measure nothing.

With real highD recordings (`from_recordings`), windows are cut in turn from every driving
direction of every recording; training windows from the first part of a recording's time (80 % by
default) and held-out windows from the rest, so that the two never overlap.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from stlkit.errors import TraceError, UsageError
from stlkit.planner.sim import EnvConfig, resample, setup_episode
from stlkit.traffic.generator import GeneratorConfig, generate_recording
from stlkit.traffic.training import SIGN_RANGE, TrainingScenario, cut
from stlkit.traffic.world import EGO_LENGTH, EGO_WIDTH, Scenario, Sign

KINDS = {"free": 0.40, "slow_trucks": 0.30, "hard_braking": 0.15, "slow_left": 0.15}
HELD_OUT = 0.2  # share of the windows kept for evaluation
DT = 0.1  # [s] the planner's step
HORIZON = 20  # samples of the planner's horizon; a window covers the time limit and one horizon
DETECTION_RANGE = 50.0  # [m] a no-overtaking zone begins this far before its sign
LEAD = 30.0  # [m] least distance from the ego's start to the beginning of the zone
RECORDED = 45.0  # [s] of generated traffic per window: 40 s, one 2 s horizon and some slack
#: [s] no replayed vehicle may reach the ego's box within this time were the ego to keep its start
#: speed: twice the closed loop's default, because a car closing in at 15 m/s from 40 m behind, which
#: does not react, leaves a planner at 15 m/s no escape.
CLEAR_TIME = 4.0


@dataclass(frozen=True)
class Window:
    """What window `index` of a scenario set is, before it is built."""

    index: int
    kind: str  # a key of KINDS, or "highd"
    held_out: bool
    seed: int  # of its recording and of its cut


@dataclass(frozen=True)
class ScenarioSet:
    """The windows and the scenarios built from them, in the same order."""

    windows: list[Window]
    scenarios: list[TrainingScenario]

    def part(self, held_out: bool) -> list[tuple[Window, TrainingScenario]]:
        return [(w, s) for w, s in zip(self.windows, self.scenarios) if w.held_out == held_out]

    @property
    def train(self) -> list[TrainingScenario]:
        return [s for _, s in self.part(False)]

    @property
    def held_out(self) -> list[TrainingScenario]:
        return [s for _, s in self.part(True)]


def plan_windows(count: int, seed: int, kinds: dict[str, float] | None = KINDS, held_out: float = HELD_OUT) -> list[Window]:
    """The kind and the split of each of `count` windows, from the seed alone (kinds=None: all "highd");
    a share `held_out` of each kind is held out."""
    if not (isinstance(count, int) and count >= 2):
        raise UsageError(f"a scenario set needs at least 2 windows (one to train on, one held out), got {count!r}")
    rng = np.random.default_rng([seed, 0])
    shares = kinds or {"highd": 1.0}
    names = list(shares)
    counts = np.floor(np.array(list(shares.values())) * count).astype(int)
    counts[0] += count - counts.sum()  # what rounding leaves goes to the first kind
    kind = rng.permutation(np.repeat(np.arange(len(names)), counts))  # (count,)
    held = np.zeros(count, dtype=bool)
    for k in range(len(names)):  # a loop over kinds: the held-out share of each
        members = np.flatnonzero(kind == k)
        held[rng.permutation(members)[:round(held_out * len(members))]] = True
    if held.all() or not held.any():  # tiny sets: keep one window on each side
        held[:] = False
        held[-1] = True
    seeds = rng.integers(0, 2**31 - 1, count)
    return [Window(i, names[kind[i]], bool(held[i]), int(seeds[i])) for i in range(count)]


def generator_config(window: Window, rng: np.random.Generator) -> GeneratorConfig:
    """The generator's options for a window of its kind (2 or 3 lanes, drawn)."""
    base = dict(duration=RECORDED, lanes=int(rng.choice([2, 3])), seed=window.seed)
    match window.kind:
        case "free":
            return GeneratorConfig(**base, density=float(rng.uniform(8, 16)))
        case "slow_trucks":
            return GeneratorConfig(**base, density=float(rng.uniform(10, 16)), truck_share=0.35, slow_trucks=0.7)
        case "hard_braking":
            return GeneratorConfig(**base, density=float(rng.uniform(14, 18)), hard_braking=6.0)
        case "slow_left":
            return GeneratorConfig(**base, density=float(rng.uniform(10, 16)), congested_left=float(rng.uniform(6, 20)))
    raise ValueError(f"unknown kind of window {window.kind!r}")


def build_generated(window: Window) -> TrainingScenario:
    """The window's own recording, generated and cut."""
    rng = np.random.default_rng([window.seed, 1])
    directions = generate_recording(generator_config(window, rng))
    recording = directions[int(rng.integers(len(directions)))]
    return cut_window(recording, rng, kind=window.kind)


def cut_window(recording: Scenario, rng: np.random.Generator, **source) -> TrainingScenario:
    """A clear start in the recording (see `stlkit.planner.sim.setup_episode`), with the sign placed as the
    module says; `source` is added to the window's source metadata."""
    recording = replace(recording, traffic=resample(recording.traffic, DT))  # a no-op when it is at DT already
    setup = setup_episode(recording, rng, EnvConfig(clear_time=CLEAR_TIME), EGO_LENGTH, EGO_WIDTH, HORIZON)
    road = recording.road
    own = [s for s in road.signs if s.kind == "no_overtaking"]
    if own:  # a road with a sign of its own keeps it
        sign_x = own[0].x
    else:
        lo = max(SIGN_RANGE[0], setup.ego.x + DETECTION_RANGE + LEAD, road.x_min)
        hi = max(min(SIGN_RANGE[1], road.x_max), lo)
        sign_x = float(rng.uniform(lo, hi))
        road = road.with_signs(road.signs + (Sign("no_overtaking", sign_x),))
    scenario = replace(setup.scenario, road=road, source={**setup.scenario.source, **source})
    return replace(setup, scenario=scenario, sign_x=float(sign_x))


def generated(count: int = 100, seed: int = 0, only: Callable[[Window], bool] | None = None,
              progress: Callable[[int], None] | None = None, held_out: float = HELD_OUT) -> ScenarioSet:
    """`count` generated windows (or only those that `only` accepts, e.g. a few held-out ones)."""
    windows = [w for w in plan_windows(count, seed, held_out=held_out) if only is None or only(w)]
    scenarios = []
    for w in windows:  # a loop over windows: each is one short recording
        scenarios.append(build_generated(w))
        if progress:
            progress(1)
    return ScenarioSet(windows, scenarios)


def from_recordings(recordings: Sequence[Scenario], count: int = 100, seed: int = 0,
                    progress: Callable[[int], None] | None = None, held_out: float = HELD_OUT) -> ScenarioSet:
    """`count` windows cut in turn from the given driving directions (e.g. real highD recordings)."""
    recordings = [replace(r, traffic=resample(r.traffic, DT)) for r in recordings if r.traffic.num_vehicles]
    if not recordings:
        raise UsageError("the recordings hold no vehicles")
    windows = plan_windows(count, seed, kinds=None, held_out=held_out)
    scenarios = []
    for w in windows:  # a loop over windows
        k = w.index % len(recordings)
        rec = recordings[k]
        T = rec.traffic.num_samples
        split = int(round((1.0 - held_out) * T))
        t0, t1 = (split, T) if w.held_out else (0, split)
        part = Scenario(rec.road, cut(rec.traffic, t0, t1), rec.source)
        try:
            s = cut_window(part, np.random.default_rng([w.seed, 1]), kind=w.kind, recording_index=k)
        except TraceError as err:
            raise TraceError(f"recording {k} ({rec.source.get('direction', '?')}): the "
                             f"{'last' if w.held_out else 'first'} {100 * (held_out if w.held_out else 1 - held_out):.0f} % "
                             f"of its time: {err}") from None
        scenarios.append(replace(s, t0=s.t0 + t0))
        if progress:
            progress(1)
    return ScenarioSet(windows, scenarios)
