"""Training scenarios cut from a recording: a 40 s window, an ego start, a goal and a sign.

The planner is trained in closed loop against recorded traffic: an ego vehicle is added at 15 m/s
150–350 m before its goal, in a gap at least 3 m from every vehicle (box to box) when the window
starts, and a no-overtaking sign is placed at a random x in 100–350 m so that the rule that it
switches on is exercised. Everything is drawn from a seeded generator, so a seed names a set of
scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlkit.errors import TraceError, UsageError
from stlkit.traffic.world import CHANNELS, EGO_LENGTH, EGO_WIDTH, Scenario, Sign, Traffic

__all__ = ["WINDOW", "EGO_SPEED", "GOAL_DISTANCE", "SIGN_RANGE", "CLEARANCE", "ATTEMPTS", "EgoStart",
           "TrainingScenario", "cut_scenarios", "cut_scenario", "free_start", "cut"]

WINDOW = 40.0  # [s] length of a training scenario
EGO_SPEED = 15.0  # [m/s] the ego's speed at the start
GOAL_DISTANCE = (150.0, 350.0)  # [m] how far before its goal the ego starts
SIGN_RANGE = (100.0, 350.0)  # [m] road-frame x of the no-overtaking sign
CLEARANCE = 3.0  # [m] least distance between the ego's box and any vehicle's box at the start
ATTEMPTS = 100  # windows tried before giving up on a recording without room for the ego


@dataclass(frozen=True)
class EgoStart:
    """The ego's state at the first sample of the window, in the road frame."""

    x: float  # [m] centre
    y: float  # [m] centre, on the centre line of `lane`
    lane: int  # 0 = rightmost
    speed: float  # [m/s] along x
    length: float  # [m]
    width: float  # [m]


@dataclass(frozen=True)
class TrainingScenario:
    """A window of a recording with where the ego starts, where it must go, and the sign."""

    scenario: Scenario  # the window: sample 0 is its first sample; the road holds the sign
    ego: EgoStart
    goal_x: float  # [m] road-frame x the ego must reach
    sign_x: float  # [m] road-frame x of the no-overtaking sign
    t0: int  # sample of the recording at which the window starts


def cut_scenarios(scenario: Scenario, count: int, seed: int = 0, *, duration: float = WINDOW,
                  ego_length: float = EGO_LENGTH, ego_width: float = EGO_WIDTH) -> list[TrainingScenario]:
    """`count` training scenarios from one recording's Scenario (one driving direction)."""
    if not (isinstance(count, int) and count >= 0):
        raise UsageError(f"count must be a non-negative integer, got {count!r}")
    rng = np.random.default_rng(seed)
    return [cut_scenario(scenario, rng, duration=duration, ego_length=ego_length, ego_width=ego_width)
            for _ in range(count)]


def cut_scenario(scenario: Scenario, rng: np.random.Generator, *, duration: float = WINDOW,
                 ego_length: float = EGO_LENGTH, ego_width: float = EGO_WIDTH) -> TrainingScenario:
    """One training scenario: a random window of `duration` [s] and a random free ego start in it.

    Raises TraceError when the recording is shorter than the window or the road is too short for
    the goal distance, or when no window among ATTEMPTS tries leaves room for the ego.
    """
    if not (np.isfinite(duration) and duration > 0):
        raise UsageError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (0 < ego_length <= 20 and 0 < ego_width <= 3):
        raise UsageError(f"ego size must be in (0, 20] x (0, 3] m, got {ego_length!r} x {ego_width!r}")
    road, traffic = scenario.road, scenario.traffic
    width = round(duration / traffic.dt)
    T = traffic.num_samples
    if T < width:
        raise TraceError(f"the recording has {T * traffic.dt:g} s of traffic, fewer than the {duration:g} s window")
    x_lo, x_hi = road.x_min + ego_length / 2, road.x_max - GOAL_DISTANCE[0]
    if x_hi < x_lo:
        raise TraceError(f"the road section [{road.x_min:g}, {road.x_max:g}] m is shorter than the "
                         f"{GOAL_DISTANCE[0]:g} m goal distance")
    for _ in range(ATTEMPTS):
        t0 = int(rng.integers(0, T - width + 1))
        start = free_start(scenario, t0, rng, x_lo, x_hi, ego_length, ego_width)
        if start is not None:
            break
    else:
        raise TraceError(f"no window of {duration:g} s in {ATTEMPTS} tries leaves a gap of {CLEARANCE:g} m "
                         f"around the ego")
    lane, x = start
    goal_x = x + rng.uniform(GOAL_DISTANCE[0], min(GOAL_DISTANCE[1], road.x_max - x))
    sign_x = rng.uniform(max(SIGN_RANGE[0], road.x_min), min(SIGN_RANGE[1], road.x_max))
    window = Scenario(road.with_signs(road.signs + (Sign("no_overtaking", float(sign_x)),)),
                      cut(traffic, t0, t0 + width), {**scenario.source, "window": {"t0": t0, "t1": t0 + width}})
    ego = EgoStart(float(x), float(road.centres[lane]), int(lane), EGO_SPEED, float(ego_length), float(ego_width))
    return TrainingScenario(window, ego, float(goal_x), float(sign_x), t0)


def free_start(scenario: Scenario, t: int, rng: np.random.Generator, x_lo: float, x_hi: float,
               ego_length: float, ego_width: float) -> tuple[int, float] | None:
    """A uniformly random (lane, x) for the ego's centre in [x_lo, x_hi] [m] on a lane's centre line
    whose box keeps CLEARANCE from every vehicle's box at sample t; None when there is none.

    Each (lane, vehicle) pair forbids an interval of ego x; the free set of every lane is what the
    union of its intervals leaves of [x_lo, x_hi], found for all lanes at once by sorting the
    intervals by (lane, start) and a running maximum of their ends.
    """
    road, traffic = scenario.road, scenario.traffic
    rows = np.flatnonzero(traffic.row_sample == t)  # (V,) rows of the vehicles present at t
    k = traffic.row_vehicle[rows]
    x, y = traffic.x[rows], traffic.y[rows]  # (V,) [m]
    length, width = traffic.length[k], traffic.width[k]
    L = road.num_lanes
    centres = road.centres  # (L,) [m]
    lateral = np.maximum(np.abs(y[None] - centres[:, None]) - (width[None] + ego_width) / 2, 0.0)  # (L, V)
    near = lateral < CLEARANCE
    reach = (length[None] + ego_length) / 2 + np.sqrt(np.maximum(CLEARANCE**2 - lateral**2, 0.0))  # (L, V)
    lane = np.broadcast_to(np.arange(L)[:, None], near.shape)[near]
    lo, hi = (x[None] - reach)[near], (x[None] + reach)[near]
    # Per lane, [-inf, x_lo] and [x_hi, inf] are forbidden too; a lane's keys are offset by its index
    # times a stride larger than any road, so that one sort and one running max serve all lanes.
    stride = 4.0 * (abs(x_lo) + abs(x_hi) + reach.max(initial=0.0) + np.abs(x).max(initial=0.0) + 1.0)
    edge = np.arange(L)
    lane = np.concatenate([lane, edge, edge])
    lo = np.concatenate([lo, np.full(L, x_lo - stride / 4), np.full(L, x_hi)]) + lane * stride
    hi = np.concatenate([hi, np.full(L, x_lo), np.full(L, x_hi + stride / 4)]) + lane * stride
    order = np.argsort(lo, kind="stable")
    lo, hi, lane = lo[order], hi[order], lane[order]
    covered = np.maximum.accumulate(hi)  # (I,) end of the union of intervals so far
    gap_lo, gap_hi = covered[:-1], lo[1:]  # free between what is covered and the next interval
    free = (gap_hi > gap_lo) & (lane[1:] == lane[:-1])
    if not free.any():
        return None
    gap_lo, gap_hi, gap_lane = gap_lo[free], gap_hi[free], lane[1:][free]
    size = gap_hi - gap_lo
    g = rng.choice(len(size), p=size / size.sum())
    x_ego = rng.uniform(gap_lo[g], gap_hi[g]) - gap_lane[g] * stride
    return int(gap_lane[g]), float(np.clip(x_ego, x_lo, x_hi))


def cut(traffic: Traffic, t0: int, t1: int) -> Traffic:
    """The samples t0 … t1−1 of the traffic as Traffic of their own (sample 0 = t0); vehicles
    without a sample in the window are left out."""
    s = traffic.row_sample
    keep = (s >= t0) & (s < t1)  # (R,)
    count = np.bincount(traffic.row_vehicle[keep], minlength=traffic.num_vehicles)  # (N,)
    on = count > 0
    return Traffic(dt=traffic.dt, ids=traffic.ids[on], start=np.maximum(traffic.start[on], t0) - t0,
                   offsets=np.concatenate([[0], np.cumsum(count[on])]).astype(np.int64),
                   length=traffic.length[on], width=traffic.width[on], vehicle_class=traffic.vehicle_class[on],
                   box=None if traffic.box is None else traffic.box[keep],
                   **{name: getattr(traffic, name)[keep] for name in CHANNELS})
