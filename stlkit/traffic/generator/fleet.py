"""Who drives: vehicle sizes, driver parameters, entry lanes and arrival times, drawn up front.

Drawing the whole population before simulating keeps random draws out of the time loop (a seed's
traffic does not depend on when a vehicle happens to fit onto the road) and makes every driver a
row of a table whose columns the simulation gathers with one fancy index.

Three kinds of driver:
- cars: 4.0–5.2 m × 1.75–2.0 m, desired speed 28–40 m/s; a share `cut_ins` of them is aggressive;
- trucks: 10–12 m rigid trucks or 15–18 m semi-trailers, 2.45–2.55 m wide, desired speed 23–26 m/s
  (17–21 m/s for the share `slow_trucks`), never in the leftmost lane of a 3-lane road;
- queue drivers (`congested_left`): cars that stay in the leftmost lane at the queue's speed.
"""

from __future__ import annotations

import numpy as np

from stlkit.traffic.generator.config import GeneratorConfig

CAR_SPEED = 37.0  # [m/s] mean desired speed of cars, sd 3 m/s, clipped to [28, 40]
TRUCK_SPEED = 24.5  # [m/s] mean desired speed of trucks (uniform in [23, 26])
QUEUE_OVERLOAD = 1.5  # queue drivers arrive this many times faster than their lane can take them


class Table:
    """Columns of equal length, one row per vehicle; attribute access by column name."""

    def __init__(self, **columns: np.ndarray) -> None:
        self.__dict__.update(columns)

    @property
    def columns(self) -> dict[str, np.ndarray]:
        return dict(self.__dict__)

    def __len__(self) -> int:
        return len(next(iter(self.__dict__.values())))

    def take(self, rows: np.ndarray) -> Table:
        return Table(**{name: col[rows] for name, col in self.__dict__.items()})

    def concat(self, other: Table) -> Table:
        return Table(**{name: np.concatenate([col, other.__dict__[name]]) for name, col in self.__dict__.items()})


def draw_fleet(rng: np.random.Generator, config: GeneratorConfig, t0: float, t1: float, span: float) -> Table:
    """Every vehicle that may drive on a road `span` [m] long between t0 and t1 [s], sorted by
    (lane, t_arr).

    Columns: is_truck, length, width [m]; IDM v0 [m/s], T [s], s0 [m], a_max, b [m/s²]; MOBIL
    politeness, threshold, bias, b_safe [m/s²], s_min [m], time_gap [s]; min_lane, max_lane (the
    lanes it may use), offset [m] (lateral offset from the lane centre), lc_duration [s], lane (the
    entry lane) and t_arr [s] (the time it reaches the start of the road). Arrivals before t0 are
    the traffic already on the road at t0 (see `simulate._Simulation.fill`).
    """
    L = config.lanes
    regular_lanes = L - 1 if config.congested_left is not None else L
    mean_speed = (1 - config.truck_share) * CAR_SPEED + config.truck_share * TRUCK_SPEED
    flow = config.density / 1000.0 * mean_speed * regular_lanes  # [veh/s] regular inflow
    # The road must be full at t0: arrivals start early enough for slow traffic to cover it.
    early = t0 - span / 10.0
    cars = draw_cars(rng, _arrivals(rng, flow * (1 - config.truck_share), early, t1), config.cut_ins)
    cars.lane = _entry_lanes(rng, cars.v0, regular_lanes, config.truck_share)
    trucks = draw_trucks(rng, _arrivals(rng, flow * config.truck_share, early, t1), config.slow_trucks)
    fleet = cars.concat(trucks)
    if config.congested_left is not None:
        v = config.congested_left
        capacity = v / (2.0 + 1.2 * v + 4.6)  # [veh/s] of a lane at speed v (s0 + vT + length)
        queue = _queue(rng, _arrivals(rng, QUEUE_OVERLOAD * capacity, t0 - span / v, t1), v, L - 1)
        fleet.max_lane = np.minimum(fleet.max_lane, L - 2)
        fleet = fleet.concat(queue)
    fleet.max_lane = np.minimum(fleet.max_lane, L - 1)
    return fleet.take(np.lexsort((fleet.t_arr, fleet.lane)))


def _entry_lanes(rng: np.random.Generator, v0: np.ndarray, lanes: int, truck_share: float) -> np.ndarray:
    """Entry lanes of cars, shape (n,): every lane gets the same inflow, trucks (all entering in
    lane 0) included, and faster cars enter further left, roughly where MOBIL would sort them.
    Entering already sorted keeps lane changes near the entry few; many of them would slow the
    entering traffic down for the first kilometre."""
    share = np.full(lanes, 1.0 / lanes)  # (lanes,) share of the cars entering each lane
    if lanes > 1:  # cars · share[0] + trucks = 1 / lanes of the inflow, if the trucks leave room
        share[0] = max((1.0 / lanes - truck_share) / max(1.0 - truck_share, 1e-9), 0.05 / lanes)
        share[1:] = (1.0 - share[0]) / (lanes - 1)
    rank = np.argsort(np.argsort(v0 + rng.normal(0.0, 3.0, len(v0))))
    quantile = (rank + 0.5) / max(len(v0), 1)
    return np.minimum(np.searchsorted(np.cumsum(share), quantile), lanes - 1)


def _arrivals(rng: np.random.Generator, rate: float, t0: float, t1: float) -> np.ndarray:
    """Poisson arrival times [s] at `rate` [1/s] in [t0, t1), sorted."""
    return np.sort(rng.uniform(t0, t1, rng.poisson(rate * (t1 - t0))))


def draw_cars(rng: np.random.Generator, t_arr: np.ndarray, aggressive_share: float) -> Table:
    n = len(t_arr)
    aggressive = rng.random(n) < aggressive_share
    return Table(
        is_truck=np.zeros(n, bool),
        length=np.clip(rng.normal(4.6, 0.3, n), 4.0, 5.2),
        width=rng.uniform(1.75, 2.0, n),
        v0=np.clip(rng.normal(CAR_SPEED, 3.0, n), 28.0, 40.0),
        T=rng.uniform(0.8, 1.5, n),
        s0=np.full(n, 2.0),
        a_max=rng.uniform(1.0, 1.5, n),
        b=rng.uniform(1.5, 2.0, n),
        politeness=np.where(aggressive, 0.0, rng.uniform(0.0, 0.3, n)),
        threshold=np.where(aggressive, 0.0, 0.1),
        bias=np.where(aggressive, 0.6, 0.2),
        # An aggressive driver accepts any braking of its new follower that the gap checks allow.
        b_safe=np.where(aggressive, 9.0, 2.0),
        s_min=np.where(aggressive, 1.0, 2.0),
        time_gap=np.where(aggressive, rng.uniform(0.1, 0.3, n), 0.8),
        min_lane=np.zeros(n, np.int64),
        max_lane=np.full(n, 99, np.int64),
        offset=np.clip(rng.normal(0.0, 0.12, n), -0.3, 0.3),
        lc_duration=rng.uniform(3.0, 5.0, n),
        lane=np.zeros(n, np.int64),
        t_arr=t_arr,
    )


def draw_trucks(rng: np.random.Generator, t_arr: np.ndarray, slow_share: float) -> Table:
    n = len(t_arr)
    semi = rng.random(n) < 0.75
    slow = rng.random(n) < slow_share
    return Table(
        is_truck=np.ones(n, bool),
        length=np.where(semi, rng.uniform(15.0, 18.0, n), rng.uniform(10.0, 12.0, n)),
        width=rng.uniform(2.45, 2.55, n),
        v0=np.where(slow, rng.uniform(17.0, 21.0, n), rng.uniform(23.0, 26.0, n)),
        T=rng.uniform(1.3, 1.8, n),
        s0=np.full(n, 3.0),
        a_max=rng.uniform(0.5, 0.8, n),
        b=np.full(n, 1.5),
        politeness=np.full(n, 0.5),
        threshold=np.full(n, 0.4),
        bias=np.full(n, 0.5),
        b_safe=np.full(n, 2.0),
        s_min=np.full(n, 3.0),
        time_gap=np.full(n, 0.8),
        min_lane=np.zeros(n, np.int64),
        max_lane=np.ones(n, np.int64),  # trucks keep out of the leftmost of three lanes
        offset=np.clip(rng.normal(0.0, 0.08, n), -0.2, 0.2),
        lc_duration=rng.uniform(4.0, 5.0, n),
        lane=np.zeros(n, np.int64),
        t_arr=t_arr,
    )


def _queue(rng: np.random.Generator, t_arr: np.ndarray, speed: float, lane: int) -> Table:
    """Cars bound to the leftmost lane at about `speed` [m/s], e.g. queueing for a left exit."""
    q = draw_cars(rng, t_arr, 0.0)
    # Saturated lanes enter at 90 % of the desired speed (see `simulate`) and keep that speed.
    q.v0 = speed / 0.9 * rng.uniform(0.97, 1.03, len(q))
    q.T = rng.uniform(1.0, 1.4, len(q))
    q.min_lane[:] = lane
    q.max_lane[:] = lane
    q.lane[:] = lane
    return q
