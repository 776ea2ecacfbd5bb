"""Seeded families of hand-built situations that need foresight, one family per rule it is about.

Why: the held-out windows of recorded or generated traffic rarely put the ego where a short
horizon is not enough, so they say little about whether a critic sees beyond it. Each family here
is one such situation (overtaking a truck towards a no-overtaking zone, a car cutting in, a leader
braking hard, a lane that is blocked ahead, a line of vehicles on the left that must not be passed
on the right), with its parameters drawn uniformly from ranges chosen so that a planner that looks
only 2–3 s ahead is often too late while one that looks 8 s ahead mostly is not. A member is a
`stlkit.traffic.training.TrainingScenario` that `stlkit.planner.sim.ReplayEnv` drives from the ego's
start, the others replayed (not reacting).

The planner sees the others' recorded future, so a situation needs foresight only where the way out
must begin before the trouble enters the horizon: changing lanes before a zone (truck_and_sign),
slowing before a cut-in with the left lane full (cut_in), dropping behind a platoon before the lane
is blocked (merge_behind). Where braking alone is the way out (hard_braking, slow_left_queue,
slow_left_free), 3 s of warning is enough at the ego's braking limit, and those families tell a
planner that weighs the rules against progress from one that ranks them first rather than a short
horizon from a long one.

Every member depends only on (family, seed, index): its generator is
`np.random.default_rng([seed, family_number, index])`, family_number the family's place in
`FAMILIES`, so a member is the same whatever else is drawn, and a new family goes at the end.

Every road is straight with 2 or 3 lanes of 3.75 m, from x = 0 to at least 1500 m (further when the
traffic needs it), and its traffic lasts `DURATION` = 50 s at dt = 0.1 s, so that a 40 s episode
plus the 8 s horizon of the far-sighted planner fits. Every vehicle other than the ego is present
throughout. Its motion is built from accelerations held over each sample interval (ax[i] acts on
[t_i, t_i+1)) and integrated exactly, all samples at once: vx[i+1] = vx[i] + ax[i]·dt and
x[i+1] = x[i] + (vx[i] + vx[i+1])/2·dt, the same laterally, and heading = atan2(vy, vx), so the
channels agree with each other to rounding. Lane changes are a full sine period of lateral
acceleration (a smooth S in y) that ends on the target lane's centre line at rest laterally;
braking is at the drawn deceleration, its last interval a little weaker so that the drawn final
speed is reached exactly.

The ego's start is clear (`stlkit.planner.sim.is_clear` for 2 s: no vehicle overlaps the ego or
reaches its box within 2 s were the ego to keep its speed), the others do not touch each other at
any sample, and the goal is `GOAL_AHEAD` = 350 m beyond the ego's start. A draw that breaks one of
these is drawn again (the ranges make that rare). The rule-book params (`v_queue`, `dv_slightly`,
`detection_range`) come from `stlkit.traffic.rulefiles.builtin_params`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from stlkit.errors import UsageError
from stlkit.planner.sim import is_clear
from stlkit.planner.truck_and_sign import TRUCK_X0
from stlkit.planner.truck_and_sign import truck_and_sign as _truck_scenario
from stlkit.traffic.rulefiles import builtin_params
from stlkit.traffic.training import EgoStart, TrainingScenario
from stlkit.traffic.world import CHANNELS, EGO_LENGTH, EGO_WIDTH, Road, Scenario, Traffic, rotated_extents

__all__ = ["FAMILIES", "RANGES", "LANE_WIDTH", "DT", "DURATION", "GOAL_AHEAD", "EGO_X", "EGO_ID", "CLEARANCE", "Member", "family",
           "families", "as_recording", "others_touch"]

#: family name → the rule it is about; the order numbers the families for their generators.
FAMILIES: dict[str, str] = {"truck_and_sign": "R_I6", "cut_in": "R_G1", "hard_braking": "R_G1",
                            "merge_behind": "R_G1", "slow_left_queue": "R_I2", "slow_left_free": "R_I2"}

LANE_WIDTH = 3.75  # [m]
DT = 0.1  # [s]
DURATION = 50.0  # [s] of traffic: a 40 s episode and an 8 s horizon fit
GOAL_AHEAD = 350.0  # [m] from the ego's start to its goal
ROAD_MIN = 1500.0  # [m] the shortest road
EGO_X = 200.0  # [m] the ego's centre at the start (but in truck_and_sign), leaving room for traffic behind it
CAR_LENGTH, CAR_WIDTH = 4.5, 1.8  # [m] every other car
CLEAR_TIME = 2.0  # [s] see `is_clear`
CLEARANCE = 1.5  # [m] bumper to bumper, more than `others_touch` asks, where a line is placed behind a car
ATTEMPTS = 100  # draws of a member before giving up
#: The ego's vehicle id in `as_recording` (the others are numbered 1, 2, ...).
EGO_ID = 99


@dataclass(frozen=True)
class Member:
    """One situation of a family: the drawn parameters and the training scenario built from them.

    `params` holds plain floats and ints (lists of them for per-vehicle draws), JSON-ready, each
    name ending in its unit (_m, _s, _mps, _mps2) unless it is a count or a lane index.
    """

    family: str
    rule: str
    index: int
    params: dict
    scenario: TrainingScenario


def family(name: str, count: int, seed: int) -> list[Member]:
    """Members 0 .. count−1 of family `name`; member i depends only on (name, seed, i)."""
    if name not in FAMILIES:
        raise UsageError(f"unknown family {name!r}, expected one of {', '.join(FAMILIES)}")
    if not (isinstance(count, (int, np.integer)) and count >= 0):
        raise UsageError(f"count must be a non-negative integer, got {count!r}")
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise UsageError(f"seed must be a non-negative integer, got {seed!r}")
    number = list(FAMILIES).index(name)
    return [_member(name, int(seed), number, i) for i in range(int(count))]


def families(count: int, seed: int, names: Sequence[str] | None = None) -> list[Member]:
    """`count` members of every family (or of the named ones), family by family."""
    return [m for name in (FAMILIES if names is None else names) for m in family(name, count, seed)]


def as_recording(member: Member, ego_id: int = EGO_ID) -> tuple[Scenario, int]:
    """The member's traffic with the ego added as a recorded vehicle; returns (scenario, the ego's id).

    Why: so that `stlkit simulate REC --replace ID` (`stlkit.planner.replace.replaced`) drives the
    member from a file. The ego's record drives on at its start speed in its lane (constant velocity)
    from sample 0 until the first sample at or past the member's goal, so that the replaced vehicle's
    goal (where its record ends) is the member's goal to within one sample's travel. The scenario's
    source gets `direction` 2 so that `stlkit.traffic.highd.write_recording` can write it.
    """
    s = member.scenario
    tr, ego = s.scenario.traffic, s.ego
    if ego_id in set(tr.ids.tolist()):
        raise UsageError(f"ego id {ego_id} is taken by a vehicle of the member")
    T = tr.num_samples
    d = tr.window(0, T)
    t = np.arange(T) * tr.dt  # (T,) [s]
    x = ego.x + ego.speed * t
    reach = np.flatnonzero(x >= s.goal_x)
    n = int(reach[0]) + 1 if len(reach) else T  # samples of the ego's record
    present = np.vstack([d.present, np.arange(T) < n])
    row = {"x": x, "y": np.full(T, ego.y), "vx": np.full(T, ego.speed)}
    channels = {c: np.vstack([np.nan_to_num(getattr(d, c)), row.get(c, np.zeros(T))]) for c in CHANNELS}
    traffic = Traffic.from_dense(tr.dt, np.append(tr.ids, ego_id), present, np.append(tr.length, ego.length),
                                 np.append(tr.width, ego.width), np.append(tr.vehicle_class, "Car").astype(object),
                                 **channels)
    source = {**s.scenario.source, "direction": 2, "ego_id": int(ego_id)}
    return Scenario(s.scenario.road, traffic, source), int(ego_id)


def others_touch(traffic: Traffic, margin: float = 1.0) -> bool:
    """Whether any two vehicles' boxes (turned by their headings) come closer than `margin` [m] along
    x while they overlap along y, at any sample: replayed traffic that ran into itself would be no test."""
    d = traffic.window(0, traffic.num_samples)
    hx, hy = rotated_extents(d.length[:, None], d.width[:, None], np.cos(d.heading), np.sin(d.heading))  # (N, T)
    with np.errstate(invalid="ignore"):
        near_x = np.abs(d.x[:, None] - d.x[None]) < hx[:, None] + hx[None] + margin  # (N, N, T)
        near_y = np.abs(d.y[:, None] - d.y[None]) < hy[:, None] + hy[None]
    touch = (near_x & near_y).any(axis=2)
    np.fill_diagonal(touch, False)
    return bool(touch.any())


# --------------------------------------------------------------------------- building blocks


@dataclass
class _Vehicle:
    """Another vehicle as it starts and the accelerations it applies, (T,) [m/s²] each (None: none)."""

    x: float  # [m] centre at the start
    y: float  # [m]
    speed: float  # [m/s]
    ax: np.ndarray | None = None
    ay: np.ndarray | None = None
    length: float = CAR_LENGTH
    width: float = CAR_WIDTH
    kind: str = "Car"


def _samples() -> int:
    return round(DURATION / DT) + 1


def _integrate(start: np.ndarray, rate: np.ndarray, acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (N, T) from the start (N,) and accelerations held over each interval (N, T)."""
    zero = np.zeros((len(start), 1))
    v = rate[:, None] + np.hstack([zero, np.cumsum(acc[:, :-1] * DT, axis=1)])
    step = v[:, :-1] * DT + acc[:, :-1] * (DT * DT / 2)  # exact for an acceleration held over the interval
    return start[:, None] + np.hstack([zero, np.cumsum(step, axis=1)]), v


def _traffic(vehicles: Sequence[_Vehicle]) -> Traffic:
    """The vehicles, present throughout, numbered 1, 2, ... in order."""
    T, N = _samples(), len(vehicles)
    zeros = np.zeros(T)
    ax = np.array([zeros if v.ax is None else v.ax for v in vehicles]).reshape(N, T)
    ay = np.array([zeros if v.ay is None else v.ay for v in vehicles]).reshape(N, T)
    x, vx = _integrate(np.array([v.x for v in vehicles]), np.array([v.speed for v in vehicles]), ax)
    y, vy = _integrate(np.array([v.y for v in vehicles]), np.zeros(N), ay)
    return Traffic.from_dense(DT, np.arange(1, N + 1), np.ones((N, T), dtype=bool), np.array([v.length for v in vehicles]),
                              np.array([v.width for v in vehicles]), np.array([v.kind for v in vehicles], dtype=object),
                              x=x, y=y, vx=vx, vy=vy, ax=ax, ay=ay, heading=np.arctan2(vy, vx))


def _lane_change(start: int, samples: int, dy: float) -> np.ndarray:
    """Lateral accelerations (T,) [m/s²] that move a vehicle at rest laterally by dy [m] over the
    intervals start .. start+samples−1 and leave it at rest: one sine period, its second half the
    first one negated and reversed so that the lateral speed returns to zero."""
    half = np.sin(2 * np.pi * (np.arange(samples // 2) + 0.5) / samples)
    shape = np.concatenate([half, np.zeros(samples % 2), -half[::-1]])
    ay = np.zeros(_samples())
    ay[start:start + samples] = shape
    y, _ = _integrate(np.zeros(1), np.zeros(1), ay[None])
    return ay * (dy / y[0, start + samples])


def _braking(start: int, speed: float, final: float, deceleration: float) -> np.ndarray:
    """Longitudinal accelerations (T,) [m/s²]: −deceleration from interval `start` on until the speed
    has fallen from `speed` to `final` [m/s], the last interval weaker so that it lands on it."""
    drop = speed - final
    full = int(math.floor(drop / (deceleration * DT) + 1e-9))
    ax = np.zeros(_samples())
    ax[start:start + full] = -deceleration
    rest = drop - full * deceleration * DT
    if rest > 1e-12:
        ax[start + full] = -rest / DT
    return ax


def _centre(lane: int) -> float:
    return (lane + 0.5) * LANE_WIDTH


def _grid(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A time [s] drawn uniformly in [lo, hi] and rounded to the sample grid (so it stays inside)."""
    return round(round(float(rng.uniform(lo, hi)) / DT) * DT, 9)


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _line(rng: np.random.Generator, rear: float, count: int, gaps: tuple[float, float]) -> tuple[list[float], list[float]]:
    """Centres [m] of `count` cars in a line whose last car's rear is at `rear`, and the bumper-to-bumper
    gaps [m] between neighbours, drawn in `gaps`."""
    if count == 0:
        return [], []
    gap = [_u(rng, *gaps) for _ in range(count - 1)]
    centres = rear + CAR_LENGTH / 2 + np.concatenate([[0.0], np.cumsum(np.add(gap, CAR_LENGTH))])
    return centres.tolist(), gap


def _ego(lane: int, speed: float, x: float = EGO_X) -> EgoStart:
    return EgoStart(x=float(x), y=_centre(lane), lane=int(lane), speed=float(speed), length=EGO_LENGTH, width=EGO_WIDTH)


def _road(lanes: int, traffic: Traffic) -> Road:
    """A straight road of `lanes` lanes from x = 0 to ROAD_MIN, or further (in 100 m steps) to hold the traffic."""
    reach = float(np.max(traffic.x + traffic.length[traffic.row_vehicle] / 2)) if traffic.num_vehicles else 0.0
    return Road(tuple(float(b) for b in LANE_WIDTH * np.arange(lanes + 1)), 0.0,
                max(ROAD_MIN, 100.0 * math.ceil((reach + 100.0) / 100.0)))


#: What a family's builder returns: its parameters, the others, the ego's start and the lanes.
Built = tuple[dict, list[_Vehicle], EgoStart, int]


# --------------------------------------------------------------------------- the families

#: What each family draws from, uniformly: (lo, hi) in the unit of the name's suffix; counts and
#: lanes are integers, both ends included. `family` reads them at every draw.
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "truck_and_sign": {"truck_length_m": (10.0, 25.0), "truck_speed_mps": (15.0, 25.0), "zone_ahead_m": (50.0, 150.0),
                       "ego_offset_m": (-10.0, 0.5),  # hi: this share of the truck's length
                       "faster_mps": (0.0, 5.0)},
    "cut_in": {"ego_speed_mps": (20.0, 30.0), "slower_by_mps": (5.0, 12.0), "change_start_s": (2.0, 8.0),
               "change_duration_s": (2.0, 4.0), "end_gap_m": (5.0, 15.0), "lane1_cars": (3, 4),
               "lane1_faster_mps": (0.0, 1.0),  # than the ego
               "lane1_gaps_m": (8.0, 15.0),
               "lane1_lead_m": (0.0, 8.0)},  # the line's front behind the car's rear, less CLEARANCE, at the change's end
    "hard_braking": {"lanes": (2, 3), "ego_speed_mps": (20.0, 30.0), "leader_gap_m": (25.0, 60.0),
                     "brake_start_s": (2.0, 8.0), "deceleration_mps2": (3.0, 8.0), "final_speed_mps": (5.0, 15.0),
                     "adjacent_cars": (0, 3),  # per adjacent lane
                     "adjacent_faster_mps": (-1.0, 2.0),  # than the ego
                     "adjacent_gaps_m": (8.0, 20.0), "adjacent_offset_m": (-40.0, 0.0)},  # the last car's centre from the ego's
    "merge_behind": {"ego_speed_mps": (24.0, 30.0), "slow_gap_m": (80.0, 150.0), "slow_speed_mps": (0.0, 5.0),
                     "platoon_cars": (4, 6), "platoon_speed_mps": (22.0, 28.0), "platoon_gaps_m": (8.0, 15.0),
                     "platoon_offset_m": (-60.0, -20.0)},
    "slow_left_queue": {"lanes": (2, 3), "below_v_queue_mps": (1.0, 5.0), "faster_mps": (0.0, 10.0),
                        "left_cars": (6, 10), "left_gaps_m": (10.0, 25.0), "left_tail_ahead_m": (5.0, 40.0)},
    "slow_left_free": {"lanes": (2, 3), "above_v_queue_mps": (1.0, 8.0), "faster_mps": (0.0, 10.0),
                       "left_cars": (4, 8), "left_gaps_m": (30.0, 60.0), "left_tail_ahead_m": (5.0, 40.0)},
}


def _n(rng: np.random.Generator, bounds: tuple[float, float]) -> int:
    return int(rng.integers(int(bounds[0]), int(bounds[1]) + 1))


def _cut_in(rng: np.random.Generator) -> Built:
    """R_G1: a car in lane 1 changes into the ego's lane 0 ahead of it, slower than the ego.

    Were the ego to keep its speed, the car's rear would end up `end_gap_m` ahead of the ego's front
    when the lane change ends; at that gap the safe distance (v_ego²−v_car²)/(2|a_min|) + v_ego·t_react
    is often not kept, and the 3 s that R_G1 grants after a cut-in are too short to open it at the
    ego's braking limit unless the ego slowed beforehand. A line of 3–4 cars keeps lane 1 at one
    speed a little above the ego's, close behind the car when it has left lane 1 (so beside or just
    behind the ego then): moving left is no way out, and the ego has to slow down early enough.
    """
    r = RANGES["cut_in"]
    ego_speed = _u(rng, *r["ego_speed_mps"])
    slower = _u(rng, *r["slower_by_mps"])
    start, duration = _grid(rng, *r["change_start_s"]), _grid(rng, *r["change_duration_s"])
    gap = _u(rng, *r["end_gap_m"])
    car_speed = ego_speed - slower
    x0 = EGO_X + EGO_LENGTH / 2 + gap + CAR_LENGTH / 2 + (ego_speed - car_speed) * (start + duration)
    cutter = _Vehicle(x0, _centre(1), car_speed, ay=_lane_change(round(start / DT), round(duration / DT), -LANE_WIDTH))
    vehicles = [cutter]
    count, speed = _n(rng, r["lane1_cars"]), ego_speed + _u(rng, *r["lane1_faster_mps"])
    lead = _u(rng, *r["lane1_lead_m"])
    centres, gaps = _line(rng, 0.0, count, r["lane1_gaps_m"])
    # The line closes on the car until it has left lane 1, so it is placed where its front car's
    # front is `lead` + CLEARANCE behind the car's rear when the lane change ends.
    front = x0 - CAR_LENGTH / 2 + (car_speed - speed) * (start + duration) - CLEARANCE - lead  # [m] at the start
    vehicles += [_Vehicle(c + front - (centres[-1] + CAR_LENGTH / 2), _centre(1), speed) for c in centres]
    params = {"lanes": 2, "ego_speed_mps": ego_speed, "slower_by_mps": slower, "car_speed_mps": car_speed,
              "change_start_s": start, "change_duration_s": duration, "end_gap_m": gap,
              "lane1_cars": count, "lane1_speed_mps": speed, "lane1_lead_m": lead, "lane1_gaps_m": gaps}
    return params, vehicles, _ego(0, ego_speed), 2


def _hard_braking(rng: np.random.Generator) -> Built:
    """R_G1: the leader in the ego's lane brakes hard to a crawl and holds it.

    It starts `leader_gap_m` ahead (its rear from the ego's front) at the ego's speed and brakes at
    `deceleration_mps2` from `brake_start_s` to `final_speed_mps`. Each adjacent lane holds a line
    of 0–3 cars beside the ego at one speed near the ego's (bumper gaps 8–20 m, its last car's centre
    `adjacent_offsets_m` from the ego's), so that moving over is sometimes possible and sometimes
    not. On 3 lanes the ego drives in the middle lane.

    The others' recorded future is what the planner sees, so a 3 s horizon shows the braking 3 s
    before it begins, and that head start is enough to keep the safe distance at the ego's braking
    limit: in these ranges the family rarely needs more foresight than 3 s (a short 2 s horizon
    weighing the rules against progress does break it).
    """
    r = RANGES["hard_braking"]
    lanes = _n(rng, r["lanes"])
    lane = lanes - 2  # lane 0 on 2 lanes, lane 1 on 3
    ego_speed = _u(rng, *r["ego_speed_mps"])
    gap = _u(rng, *r["leader_gap_m"])
    start = _grid(rng, *r["brake_start_s"])
    deceleration = _u(rng, *r["deceleration_mps2"])
    final = _u(rng, *r["final_speed_mps"])
    x0 = EGO_X + EGO_LENGTH / 2 + gap + CAR_LENGTH / 2
    vehicles = [_Vehicle(x0, _centre(lane), ego_speed, ax=_braking(round(start / DT), ego_speed, final, deceleration))]
    sides, counts, speeds, offsets, gaps = [k for k in (lane - 1, lane + 1) if 0 <= k < lanes], [], [], [], []
    for side in sides:  # a line beside the ego in each adjacent lane
        count, speed = _n(rng, r["adjacent_cars"]), ego_speed + _u(rng, *r["adjacent_faster_mps"])
        offset = _u(rng, *r["adjacent_offset_m"])
        centres, between = _line(rng, EGO_X + offset - CAR_LENGTH / 2, count, r["adjacent_gaps_m"])
        vehicles += [_Vehicle(c, _centre(side), speed) for c in centres]
        counts.append(count)
        speeds.append(speed)
        offsets.append(offset)
        gaps.append(between)
    params = {"lanes": lanes, "ego_lane": lane, "ego_speed_mps": ego_speed, "leader_gap_m": gap,
              "brake_start_s": start, "deceleration_mps2": deceleration, "final_speed_mps": final,
              "adjacent_lanes": sides, "adjacent_cars": counts, "adjacent_speeds_mps": speeds,
              "adjacent_offsets_m": offsets, "adjacent_gaps_m": gaps}
    return params, vehicles, _ego(lane, ego_speed), lanes


def _merge_behind(rng: np.random.Generator) -> Built:
    """R_G1: the ego's lane 1 is blocked ahead by a crawling vehicle, and a tight platoon comes up in lane 0.

    The goal's lateral position is the ego's start lane (`ReplayEnv` takes goal_y from the start)
    and cannot be given, so the left lane "ends" instead: a vehicle at 0–5 m/s `slow_gap_m` ahead
    (its rear from the ego's front). The platoon in lane 0 drives at one speed near the ego's with
    bumper gaps of 8–15 m, too short to merge into at a safe distance, its last car's centre
    `platoon_offset_m` behind the ego's. Stopping behind the crawler from 24–30 m/s at the ego's
    braking limit must begin early, and merging behind the platoon means letting it pass first: a
    short horizon sees either need too late.
    """
    r = RANGES["merge_behind"]
    ego_speed = _u(rng, *r["ego_speed_mps"])
    slow_gap, slow_speed = _u(rng, *r["slow_gap_m"]), _u(rng, *r["slow_speed_mps"])
    count, speed = _n(rng, r["platoon_cars"]), _u(rng, *r["platoon_speed_mps"])
    offset = _u(rng, *r["platoon_offset_m"])
    centres, gaps = _line(rng, EGO_X + offset - CAR_LENGTH / 2, count, r["platoon_gaps_m"])
    vehicles = [_Vehicle(EGO_X + EGO_LENGTH / 2 + slow_gap + CAR_LENGTH / 2, _centre(1), slow_speed)]
    vehicles += [_Vehicle(c, _centre(0), speed) for c in centres]
    params = {"lanes": 2, "ego_speed_mps": ego_speed, "slow_gap_m": slow_gap, "slow_speed_mps": slow_speed,
              "platoon_cars": count, "platoon_speed_mps": speed, "platoon_offset_m": offset, "platoon_gaps_m": gaps}
    return params, vehicles, _ego(1, ego_speed), 2


def _slow_left(rng: np.random.Generator, queue: bool) -> Built:
    """R_I2: the lane(s) left of the ego's lane 0 hold a line of cars at one speed, the last car's
    rear `left_tail_ahead_m` ahead of the ego's front, and the ego is faster.

    In a queue (below v_queue) the ego may pass on the right at most dv_slightly faster, and not the
    first three cars of the line (they lack three queuing vehicles ahead); when the left lane flows
    (above v_queue) it must not pass at all. Either way the ego has to shed its surplus speed
    before it draws level with the line's last car (or, in a queue, its fourth car from the front).
    """
    name = "slow_left_queue" if queue else "slow_left_free"
    r, p = RANGES[name], builtin_params()
    lanes = _n(rng, r["lanes"])
    speed = p["v_queue"] - _u(rng, *r["below_v_queue_mps"]) if queue else p["v_queue"] + _u(rng, *r["above_v_queue_mps"])
    ego_speed = speed + _u(rng, *r["faster_mps"])
    vehicles, cars, gaps, tails = [], [], [], []
    for lane in range(1, lanes):
        n = _n(rng, r["left_cars"])
        tail = _u(rng, *r["left_tail_ahead_m"])
        centres, gap = _line(rng, EGO_X + EGO_LENGTH / 2 + tail, n, r["left_gaps_m"])
        vehicles += [_Vehicle(c, _centre(lane), speed) for c in centres]
        cars.append(n)
        gaps.append(gap)
        tails.append(tail)
    params = {"lanes": lanes, "left_speed_mps": speed, "ego_speed_mps": ego_speed, "left_cars": cars,
              "left_tail_ahead_m": tails, "left_gaps_m": gaps}
    return params, vehicles, _ego(0, ego_speed), lanes


def _built(name: str, rng: np.random.Generator, index: int) -> Member:
    """One draw of a member of the families built from `_Vehicle`s (all but truck_and_sign)."""
    params, vehicles, ego, lanes = _BUILDERS[name](rng)
    traffic = _traffic(vehicles)
    road = _road(lanes, traffic)
    source = {"format": "hand-built", "family": name, "index": index, **params}
    scenario = TrainingScenario(Scenario(road, traffic, source), ego, ego.x + GOAL_AHEAD, math.inf, 0)
    return Member(name, FAMILIES[name], index, params, scenario)


def _truck(rng: np.random.Generator, index: int) -> Member:
    """R_I6: `stlkit.planner.truck_and_sign` drawn: a truck of 10–25 m at 15–25 m/s in lane 0, the
    ego in lane 1 with its front `ego_offset_m` (−10 m .. half the truck's length) from the truck's
    rear at 0–5 m/s faster, and the no-overtaking zone 50–150 m ahead of the ego: nearer, not even an
    8 s horizon gets the ego out of lane 1 in time when it starts beside the truck; further, every
    planner finishes passing before the zone."""
    r = RANGES["truck_and_sign"]
    length, speed = _u(rng, *r["truck_length_m"]), _u(rng, *r["truck_speed_mps"])
    zone = _u(rng, *r["zone_ahead_m"])
    offset = _u(rng, r["ego_offset_m"][0], r["ego_offset_m"][1] * length)
    faster = _u(rng, *r["faster_mps"])
    params = {"lanes": 2, "truck_length_m": length, "truck_speed_mps": speed, "zone_ahead_m": zone,
              "ego_offset_m": offset, "ego_speed_mps": speed + faster}
    reach = TRUCK_X0 + speed * DURATION + length / 2  # [m] the truck's front at the end
    s = _truck_scenario(zone, DURATION, DT, max(ROAD_MIN, 100.0 * math.ceil((reach + 100.0) / 100.0)),
                        truck_length=length, truck_speed=speed, ego_offset=offset, ego_speed=speed + faster)
    source = {"format": "hand-built", "family": "truck_and_sign", "index": index, **params}
    s = replace(s, scenario=replace(s.scenario, source=source))
    return Member("truck_and_sign", FAMILIES["truck_and_sign"], index, params, s)


_BUILDERS: dict[str, Callable[[np.random.Generator], Built]] = {
    "cut_in": _cut_in, "hard_braking": _hard_braking, "merge_behind": _merge_behind,
    "slow_left_queue": lambda rng: _slow_left(rng, True), "slow_left_free": lambda rng: _slow_left(rng, False)}


def _member(name: str, seed: int, number: int, index: int) -> Member:
    """Member `index`, drawn again (from the same generator) while its start is not clear or the others touch."""
    rng = np.random.default_rng([seed, number, index])
    for _ in range(ATTEMPTS):
        m = _truck(rng, index) if name == "truck_and_sign" else _built(name, rng, index)
        if is_clear(m.scenario, CLEAR_TIME) and not others_touch(m.scenario.scenario.traffic):
            return m
    raise RuntimeError(f"{name} member {index} (seed {seed}): no draw in {ATTEMPTS} has a clear start")
