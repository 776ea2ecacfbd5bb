"""Reactive traffic: the other vehicles driven by the generator's IDM and MOBIL, reacting to the ego.

Why: replayed vehicles do not see the ego, so a follower drives through an ego that brakes and a
recorded lane change cuts into it; a planner then looks worse (or better) than it is. Here every
other vehicle starts from its recorded state and is then driven by the traffic generator's driver
models, reacting to the ego and to each other.

Nothing of the models is restated: the vehicles and the ego are rows of the generator's table of
vehicles on the road, and `stlkit.traffic.generator.simulate.Simulation.step` moves them in the
generator's own 0.2 s steps (IDM with the constant-acceleration heuristic, MOBIL lane changes with
their safety criterion, no passing on the right, a vehicle changing lanes occupying both lanes).
Before each model step the ego's row is set to the ego's state at that instant, with the lanes its
box covers: the others follow it, keep their gaps to it and judge their lane changes with it as a
leader or follower, but it never moves by the model (its planner moves it) and never changes lanes
by MOBIL. Nobody starts a lane change below CHANGE_SPEED. Between model instants, at the planner's samples, positions are the model step's exact
ballistic polynomial and lateral positions the lane change's quintic, as in the generator's frames.

Drivers. A vehicle's desired speed is the fastest it drives in its recording within the window (so
a truck recorded at a steady 20 m/s keeps 20 m/s on a free road); its size is the recorded one; the
other parameters are drawn from the generator's car or truck population (`vehicle_class` "Truck"),
from the episode's random generator. A vehicle that moves sideways at ≥ 0.25 m/s between two lane
centres when it enters is mid-way through a lane change to the centre it moves towards.

Entering and leaving. A vehicle joins the model at its recorded state at the first model instant of
its recorded span; one whose recording starts between two model instants is shown at its recorded
entry state until then. A vehicle is shown while its centre is inside the section and simulated on
for the generator's DOWNSTREAM metres, so that the vehicles behind it keep their leader.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from stlkit.traffic.generator import lateral
from stlkit.traffic.generator.fleet import Table, draw_cars, draw_trucks
from stlkit.traffic.generator.simulate import STEP, LaneIndex, Simulation
from stlkit.traffic.world import CHANNELS, Dense, Road, Traffic, extents

CHANGING_VY = 0.25  # [m/s] lateral speed above which an entering vehicle is taken to be changing lanes
T_MIN = 0.3  # [s] the shortest desired time gap a driver is given to keep its recorded gap
SLACK = 0.3  # [m/s²] how much harder than recorded the IDM may brake at a driver's start
#: [m/s] below it nobody starts a lane change: the generator's traffic never crawls, and MOBIL would
#: slide a crawling car sideways over its 3–5 s lane change
CHANGE_SPEED = 5.0
_U = np.linspace(0.0, 1.0, 1001)  # the lane change's normalised time, to invert its quintic
_S = _U**3 * (10.0 - 15.0 * _U + 6.0 * _U**2)


class ReactiveTraffic:
    """The other vehicles of a window (sample 0 = the episode's start) as the models drive them.

    traffic: the window's recorded traffic at the planner's dt (a divisor of the model's 0.2 s step);
    rng: draws the drivers' parameters; ego_length, ego_width [m]: the ego's size in the model.
    `advance(ego, upto)` simulates the samples up to `upto`, given the ego's executed channels x, y,
    vx, ax, heading {name: (≥ upto + 1,)} by episode sample; `window(t0, t1)` gives them as `Dense`.
    """

    def __init__(self, traffic: Traffic, road: Road, rng: np.random.Generator, ego_length: float,
                 ego_width: float) -> None:
        per = STEP / traffic.dt
        if not (per >= 1 and math.isclose(per, round(per), abs_tol=1e-9)):
            raise ValueError(f"reactive traffic needs a dt that divides the model's {STEP} s step, got {traffic.dt}")
        self.traffic, self.road, self.dt, self.per = traffic, road, traffic.dt, round(per)
        N, T = traffic.num_vehicles, traffic.num_samples
        self.ego_row = N  # the ego's row of the drivers' table
        self.values = {c: np.full((N, T), np.nan) for c in CHANNELS}  # (N, T) each, NaN where absent
        self.present = np.zeros((N, T), dtype=bool)
        self.filled = 0  # samples 0 .. filled-1 are known
        self.joined = np.zeros(N, dtype=bool)  # joined the model (or never will)
        self.sim = Simulation(drivers(traffic, road.num_lanes, rng, ego_length, ego_width), road, 0.0, rng)
        self.sim.next = self.sim.lane_end.copy()  # nobody enters from the generator's upstream road

    # ------------------------------------------------------------------ simulating

    def advance(self, ego: Mapping[str, np.ndarray], upto: int) -> None:
        """Simulate until sample `upto` (and at most the window's last) is known."""
        while self.filled <= min(upto, self.present.shape[1] - 1):
            self._step(ego)

    def _step(self, ego: Mapping[str, np.ndarray]) -> None:
        """One model step from model instant s0 = filled: its samples s0 .. s0 + per - 1."""
        s0, sim = self.filled, self.sim
        joined, joined_rows = self._join(s0)
        self._place_ego(ego, s0)
        on = sim.on
        slow = on.v < CHANGE_SPEED  # not free to change lanes in this step
        on.cool_until = np.where(slow, np.maximum(on.cool_until, (s0 + 0.5 * self.per) * self.dt), on.cool_until)
        before = np.full((len(self.joined) + 1, 2), np.nan)  # (N + 1, 2) x, v at s0 by table row
        before[on.k] = np.column_stack([on.x, on.v])
        sim.step(s0 // self.per, record=False)
        on = sim.on  # without those that left the road
        shown = np.flatnonzero(on.k != self.ego_row)
        k, a = on.k[shown], on.acc[shown].copy()  # (n,)
        tau = np.arange(self.per) * self.dt  # (per,) [s] after s0
        x = before[k, 0][:, None] + before[k, 1][:, None] * tau + 0.5 * a[:, None] * tau**2  # (n, per)
        vx = before[k, 1][:, None] + a[:, None] * tau
        t = s0 * self.dt + tau  # model time: the model's step j starts at j·STEP
        y, vy, ay = lateral.profile(t, on.lc_t0[shown, None], on.lc_duration[shown, None], on.y0[shown, None],
                                    on.y1[shown, None])
        cols = s0 + np.arange(self.per)  # (per,)
        keep = (x <= self.road.x_max) & (cols < self.present.shape[1])  # inside the section and the window
        rows, at = np.nonzero(keep)
        values = {"x": x, "y": y, "vx": vx, "vy": vy, "ax": np.broadcast_to(a[:, None], x.shape), "ay": ay}
        values["heading"] = np.arctan2(vy, vx)
        for c in CHANNELS:
            self.values[c][k[rows], cols[at]] = values[c][rows, at]
        self.present[k[rows], cols[at]] = True
        for c in CHANNELS:  # who joins now is shown at its recorded state, the model's from the next sample on
            self.values[c][joined, s0] = getattr(self.traffic, c)[joined_rows]
        self._recorded_until_joining(s0)
        self.filled = s0 + self.per

    def _join(self, s0: int) -> tuple[np.ndarray, np.ndarray]:
        """Put the vehicles whose recording covers model instant s0 and who are not yet driven into the model.

        Returns their indices (n,) and their recorded rows at s0 (n,).
        """
        tr = self.traffic
        due = ~self.joined & (tr.start <= s0)
        k = np.flatnonzero(due & (tr.end > s0))  # (n,) their recording has sample s0
        self.joined |= due  # those whose recording ended before it never join
        row = tr.offsets[k] + s0 - tr.start[k]  # (n,) their rows at s0
        if not len(k):
            return k, row
        new = self.sim._arrive(k, tr.x[row], tr.vx[row], s0 * self.dt)
        new.acc = tr.ax[row].copy()
        lane, lane_from, lc_t0, y0, y1 = lateral_start(tr.y[row], tr.vy[row], self.road, new.lc_duration,
                                                       s0 * self.dt)
        new.lane, new.lane_from, new.lc_t0, new.y0, new.y1 = lane, lane_from, lc_t0, y0, y1
        self.sim.on = self.sim.on.concat(new)
        self._calibrate(len(k))
        return k, row

    def _calibrate(self, n: int) -> None:
        """Shorten the desired time gap T of the n drivers who joined last where their recorded gap needs it.

        The drawn T would often have a driver brake at once behind the leader it follows in the
        recording closer than T. T is lowered, in tenths of the drawn value down to T_MIN, until the
        IDM (`Simulation._follow`) brakes at most SLACK harder than the recording did. Only the other
        vehicles count as leaders here: a driver closing in on the ego is meant to brake.
        """
        sim = self.sim
        whole = sim.on
        sim.on = on = whole.take(whole.k != self.ego_row)  # the newcomers stay the last n rows
        f = len(on) - n + np.arange(n)  # (n,)
        lead = LaneIndex(on.lane, on.lane_from, on.x).ahead(on.lane[f], on.x[f])  # (n,)
        wanted = np.minimum(on.acc[f], 0.0) - SLACK  # (n,) [m/s²]
        drawn, chosen = on.T[f].copy(), np.full(len(f), np.nan)
        for q in np.linspace(1.0, 0.0, 11):  # a loop over a handful of candidate gaps, not over vehicles
            on.T[f] = np.maximum(drawn * q, T_MIN)
            ok = np.isnan(chosen) & (sim._follow(f, lead) >= wanted)
            chosen[ok] = on.T[f][ok]
        on.T[f] = np.where(np.isnan(chosen), T_MIN, chosen)
        whole.T[whole.k != self.ego_row] = on.T
        sim.on = whole

    def _place_ego(self, ego: Mapping[str, np.ndarray], s0: int) -> None:
        """The ego's row at model instant s0: its state, the lanes its box covers, no lane change of its own."""
        sim = self.sim
        others = sim.on.take(sim.on.k != self.ego_row)
        x, y, vx, ax = (float(ego[c][s0]) for c in ("x", "y", "vx", "ax"))
        row = sim._arrive(np.array([self.ego_row]), np.array([x]), np.array([vx]), math.inf)
        row.acc[:] = ax
        _, half_y = extents(row.length, row.width, np.array([float(ego["heading"][s0])]))
        first, last = self.road.occupied_lanes(y - half_y, y + half_y)
        L = self.road.num_lanes
        centre = np.clip(self.road.lane_of(np.array([y])), 0, L - 1)
        other = np.clip(np.where(first != centre, first, last), 0, L - 1)  # a second lane the box reaches into
        row.lane, row.lane_from = centre, other
        sim.on = others.concat(row)

    def _recorded_until_joining(self, s0: int) -> None:
        """Vehicles whose recording starts after s0 but before the next model instant show it until they join."""
        tr = self.traffic
        s1 = s0 + self.per
        k = np.flatnonzero((tr.start > s0) & (tr.start < s1))
        if not len(k):
            return
        c = tr.cut(s0, s1, k)
        for name in CHANNELS:
            self.values[name][k[c.slot], s0 + c.col] = getattr(tr, name)[c.rows]
        self.present[k[c.slot], s0 + c.col] = True

    # ------------------------------------------------------------------ reading

    def window(self, t0: int, t1: int, vehicles: np.ndarray | None = None) -> Dense:
        """Dense (N', t1 − t0) arrays of the simulated samples t0 .. t1-1 (absent where not yet simulated).

        vehicles: indices into the window's traffic; default: every vehicle shown in those samples.
        """
        lo, hi = max(t0, 0), min(t1, self.filled, self.present.shape[1])
        if vehicles is None:
            vehicles = np.flatnonzero(self.present[:, lo:hi].any(axis=1)) if hi > lo else np.zeros(0, np.int64)
        k = np.asarray(vehicles, dtype=np.int64)
        width = max(t1 - t0, 0)
        present = np.zeros((len(k), width), dtype=bool)
        out = {c: np.full((len(k), width), np.nan) for c in CHANNELS}
        if hi > lo:
            present[:, lo - t0:hi - t0] = self.present[k, lo:hi]
            for c in CHANNELS:
                out[c][:, lo - t0:hi - t0] = self.values[c][k, lo:hi]
        tr = self.traffic
        return Dense(ids=tr.ids[k], t0=int(t0), length=tr.length[k], width=tr.width[k], present=present, **out)


def drivers(traffic: Traffic, num_lanes: int, rng: np.random.Generator, ego_length: float, ego_width: float) -> Table:
    """The drivers' table of the generator, one row per vehicle of the traffic (N,) and the ego last.

    Cars and trucks are drawn from the generator's populations; size and desired speed come from the
    recording (v0: the fastest the vehicle drives in it, at least 1 m/s); nobody is an aggressive
    cut-in driver, since the recording does not say who is.
    """
    N = traffic.num_vehicles
    truck = np.append(np.asarray(traffic.vehicle_class, dtype=str) == "Truck", False)  # (N + 1,)
    zero = np.zeros(N + 1)
    cars, trucks = draw_cars(rng, zero, 0.0), draw_trucks(rng, zero, 0.0)
    table = Table(**{name: np.where(truck, trucks.columns[name], col) for name, col in cars.columns.items()})
    table.length = np.append(traffic.length, ego_length).astype(float)
    table.width = np.append(traffic.width, ego_width).astype(float)
    fastest = np.zeros(N)
    has = traffic.count > 0
    if has.any():
        fastest[has] = np.maximum.reduceat(traffic.vx, traffic.offsets[:-1][has])
    table.v0[:N] = np.maximum(fastest, 1.0)
    table.max_lane = np.minimum(table.max_lane, num_lanes - 1)  # as the generator's fleet: no lane beyond the road
    return table


def lateral_start(y: np.ndarray, vy: np.ndarray, road: Road, duration: np.ndarray, t: float):
    """Lateral state (n,) of vehicles entering at y [m] with lateral speed vy [m/s] at model time t [s].

    Returns lane, lane_from, lc_t0 [s], y0, y1 [m] of the generator's table. A vehicle moving sideways
    at ≥ CHANGING_VY between two lane centres is part-way through a lane change of `duration` [s]
    from the centre behind it to the centre ahead of it, at the time where the quintic has it at y
    (so it occupies both lanes until the change ends); any other vehicle keeps the lane of its
    centre at its recorded y.
    """
    centres, L = road.centres, road.num_lanes
    lane = np.clip(road.lane_of(y), 0, L - 1)
    left = vy > 0
    below = np.searchsorted(centres, y, side="right") - 1  # (n,) last centre at or right of y
    above = np.searchsorted(centres, y, side="left")  # first centre at or left of y
    origin = np.where(left, below, above)
    target = np.where(left, origin + 1, origin - 1)
    changing = (np.abs(vy) >= CHANGING_VY) & (origin >= 0) & (origin < L) & (target >= 0) & (target < L)
    o, g = np.clip(origin, 0, L - 1), np.clip(target, 0, L - 1)
    y_from, y_to = centres[o], centres[g]
    share = np.where(changing, (y - y_from) / np.where(changing, y_to - y_from, 1.0), 0.0)
    u = np.interp(np.clip(share, 0.0, 1.0), _S, _U)  # (n,) how far through the quintic
    return (np.where(changing, g, lane), np.where(changing, o, lane), np.where(changing, t - u * duration, -np.inf),
            np.where(changing, y_from, y), np.where(changing, y_to, y))
