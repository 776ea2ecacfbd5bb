"""Microscopic traffic on one carriageway: IDM car following and MOBIL lane changes in 0.2 s steps.

The simulated road reaches UPSTREAM metres before the recorded section, so that entering vehicles
have sorted themselves into lanes when they reach it, and DOWNSTREAM metres beyond it, so that
leaders do not vanish at its end. Every step is a fixed number of array operations over all
vehicles on the road: a sorted index of (lane, x) answers every "who is ahead of / behind this
point in lane l" with one `searchsorted`.

Accelerations are constant within a step (the ballistic update), so positions are exactly
quadratic and velocities linear in time: the 25 Hz frames evaluated from the steps have velocities
that are the derivatives of positions and accelerations that are the derivatives of velocities.

A vehicle changing lanes occupies both lanes until its lateral move ends: it follows the leaders
of both and leads the followers in both, which is what keeps vehicle boxes from overlapping.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stlkit.traffic.generator import idm, mobil
from stlkit.traffic.generator.config import GeneratorConfig
from stlkit.traffic.generator.fleet import Table, draw_fleet
from stlkit.traffic.world import Road

STEP = 0.2  # [s] simulation step: 5 frames at 25 Hz, so frames fall on known polynomials
UPSTREAM = 500.0  # [m] road before the section
DOWNSTREAM = 150.0  # [m] road after the section
COOL_DOWN = 3.0  # [s] after a lane change ends before the next may start
V_CRIT = 60.0 / 3.6  # [m/s] left-lane speed below which passing on the right is allowed (StVO §7)
_STRIDE = 1e5  # [m] lane spacing of the (lane, x) sort key; far more than any road is long


@dataclass(frozen=True)
class Steps:
    """The recorded steps: one row per vehicle and step that touches the section, shape (r,).

    Within step j (time j·STEP … (j+1)·STEP [s]) a vehicle moves with constant acceleration `a`
    from `x`, `v`; its lateral position follows the lane change that started at `lc_t0` [s]
    (−inf: none yet) from `y0` to `y1` [m] over `lc_duration` [s].
    """

    vehicle: np.ndarray  # (r,) row of the fleet table
    step: np.ndarray  # (r,) step index, 0 at the start of the recording
    x: np.ndarray  # (r,) [m] centre
    v: np.ndarray  # (r,) [m/s]
    a: np.ndarray  # (r,) [m/s²]
    lc_t0: np.ndarray  # (r,) [s]
    lc_duration: np.ndarray  # (r,) [s]
    y0: np.ndarray  # (r,) [m]
    y1: np.ndarray  # (r,) [m]


def simulate(config: GeneratorConfig, road: Road, rng: np.random.Generator,
             progress: Callable[[float], None] | None = None) -> tuple[Table, Steps]:
    """Simulate one driving direction for `config.duration` seconds after a warm-up.

    Returns the fleet table (every vehicle that was drawn) and the recorded steps. `progress`,
    when given, is called after every step with the simulated seconds of that step.
    """
    n_steps = math.ceil(config.duration / STEP - 1e-9)
    warm_steps = round(config.warm_up / STEP)
    span = UPSTREAM + (road.x_max - road.x_min) + DOWNSTREAM
    fleet = draw_fleet(rng, config, -warm_steps * STEP, n_steps * STEP, span)
    sim = Simulation(fleet, road, config.hard_braking, rng)
    sim.fill(-warm_steps * STEP)
    for j in range(-warm_steps, n_steps):
        sim.step(j, record=j >= 0)
        if progress is not None:
            progress(STEP)
    return fleet, sim.steps()


class LaneIndex:
    """The vehicles on the road sorted by (lane, x); a vehicle changing lanes is in both lanes."""

    def __init__(self, lane: np.ndarray, lane_from: np.ndarray, x: np.ndarray) -> None:
        changing = np.flatnonzero(lane_from != lane)
        veh = np.concatenate([np.arange(len(x)), changing])  # (E,) vehicle of each entry
        entry_lane = np.concatenate([lane, lane_from[changing]])
        key = entry_lane * _STRIDE + x[veh]
        order = np.argsort(key, kind="stable")
        self.key, self.veh, self.lane = key[order], veh[order], entry_lane[order]

    def ahead(self, lane: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The nearest vehicle strictly ahead of x [m] in each lane, −1 for none, shape (n,)."""
        return self._at(np.searchsorted(self.key, lane * _STRIDE + x, side="right"), lane)

    def behind(self, lane: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The nearest vehicle strictly behind x [m] in each lane, −1 for none, shape (n,)."""
        return self._at(np.searchsorted(self.key, lane * _STRIDE + x, side="left") - 1, lane)

    def ahead_each(self, *queries: tuple[np.ndarray, np.ndarray]) -> list[np.ndarray]:
        """`ahead` of several (lane, x) queries in one search: the same values as one call each."""
        return _each(self.ahead, queries)

    def behind_each(self, *queries: tuple[np.ndarray, np.ndarray]) -> list[np.ndarray]:
        """`behind` of several (lane, x) queries in one search: the same values as one call each."""
        return _each(self.behind, queries)

    def _at(self, j: np.ndarray, lane: np.ndarray) -> np.ndarray:
        if len(self.key) == 0:
            return np.full(np.shape(j), -1)
        jj = np.minimum(np.maximum(j, 0), len(self.key) - 1)  # np.clip, without its overhead per call
        hit = (j >= 0) & (j < len(self.key)) & (self.lane[jj] == lane)
        return np.where(hit, self.veh[jj], -1)


def _each(find: Callable, queries: tuple[tuple[np.ndarray, np.ndarray], ...]) -> list[np.ndarray]:
    """`find(lane, x)` of several queries in one call, split back into one result per query."""
    lanes, xs = zip(*queries)
    return np.split(find(np.concatenate(lanes), np.concatenate(xs)), np.cumsum([len(x) for x in xs])[:-1])


class Simulation:
    """The vehicles on the road (a `Table`) and the rules that move them by one step."""

    def __init__(self, fleet: Table, road: Road, braking_rate: float, rng: np.random.Generator) -> None:
        self.fleet, self.road, self.rng = fleet, road, rng
        self.braking_rate = braking_rate  # [1/min]
        self.centres = road.centres  # (L,) [m]
        self.x_entry, self.x_exit = road.x_min - UPSTREAM, road.x_max + DOWNSTREAM
        L = road.num_lanes
        self.lane_begin = np.searchsorted(fleet.lane, np.arange(L), side="left")  # (L,) fleet rows
        self.lane_end = np.searchsorted(fleet.lane, np.arange(L), side="right")
        self.next = self.lane_begin.copy()  # (L,) next fleet row waiting to enter each lane
        self.on = self._arrive(np.zeros(0, np.int64), np.zeros(0), np.zeros(0), -np.inf)
        self.records: list[tuple[np.ndarray, ...]] = []

    # --- vehicles entering ------------------------------------------------------------------

    def _arrive(self, rows: np.ndarray, x: np.ndarray, v: np.ndarray, cool_until: float) -> Table:
        """Table rows for fleet vehicles `rows` placed at x [m] with speed v [m/s] in their lane,
        free to change lanes from `cool_until` [s] on."""
        new = self.fleet.take(rows)
        y = self.centres[new.lane] + new.offset
        n = len(rows)
        return Table(**new.columns, k=rows, x=np.asarray(x, float), v=np.asarray(v, float), acc=np.zeros(n),
                     lane_from=new.lane.copy(), lc_t0=np.full(n, -np.inf), y0=y, y1=y.copy(),
                     cool_until=np.full(n, cool_until), brake_until=np.full(n, -np.inf), brake_decel=np.zeros(n))

    def fill(self, t: float) -> None:
        """Put the vehicles that arrived before t [s] on the road, as if they had driven in a column.

        In each lane, in order of arrival, a vehicle drives at 90 % of the lowest desired speed of
        those ahead of it and keeps at least its IDM equilibrium gap; whoever would have left the
        road is gone, whoever does not fit waits to enter. One loop over lanes (2 or 3).
        """
        f = self.fleet
        placed = []
        for lane in range(len(self.centres)):
            b = self.lane_begin[lane]
            rows = b + np.flatnonzero(f.t_arr[b:self.lane_end[lane]] < t)  # (m,) in arrival order
            v = 0.9 * np.minimum.accumulate(f.v0[rows])
            wanted = self.x_entry + v * (t - f.t_arr[rows])
            # IDM equilibrium behind a leader at the same speed: (s*/s)² = 1 − (v/v0)^δ
            s_eq = (f.s0[rows] + v * f.T[rows]) / np.sqrt(1.0 - (v / f.v0[rows]) ** idm.DELTA)
            gap = np.zeros(len(rows))
            gap[1:] = 0.5 * (f.length[rows][1:] + f.length[rows][:-1]) + s_eq[1:]
            # x_i = min(wanted_i, x_{i-1} − gap_i), i.e. a running minimum of wanted + cumsum(gap)
            total = np.cumsum(gap)
            x = np.minimum.accumulate(wanted + total) - total
            on_road = (x >= self.x_entry) & (x <= self.x_exit)
            waiting = np.flatnonzero(x < self.x_entry)
            self.next[lane] = rows[waiting[0]] if len(waiting) else b + len(rows)
            placed.append((rows[on_road], x[on_road], v[on_road]))
        rows, x, v = (np.concatenate(parts) for parts in zip(*placed))
        self.on = self._arrive(rows, x, v, t)

    def _enter(self, index: LaneIndex, t: float) -> bool:
        """Let the first waiting vehicle of each lane enter when it has arrived and fits.

        It enters at its desired speed when the IDM would then brake at most b/2 behind the last
        vehicle of the lane, else at the last vehicle's speed (at most 90 % of its desired speed,
        where the IDM's equilibrium gap is finite) when the IDM would not brake there, and waits
        otherwise. Entering braking would start a column of vehicles that enter ever slower.
        """
        lanes = np.flatnonzero(self.next < self.lane_end)
        rows = self.next[lanes]
        arrived = self.fleet.t_arr[rows] <= t
        lanes, rows = lanes[arrived], rows[arrived]
        if len(lanes) == 0:
            return False
        f, on = self.fleet, self.on
        last = index.ahead(lanes, np.full(len(lanes), self.x_entry - 1.0))  # upstream-most vehicle
        seen = last >= 0
        lj = np.where(seen, last, 0)
        gap = np.where(seen, on.x[lj] - 0.5 * on.length[lj] - self.x_entry - 0.5 * f.length[rows], np.inf)
        v_last = np.where(seen, on.v[lj], 0.0)
        a_last = np.where(seen, on.acc[lj], f.a_max[rows])

        v_follow = np.minimum(v_last, 0.9 * f.v0[rows])
        v = np.stack([f.v0[rows], v_follow])  # (2, n): entering at the desired speed, or following
        a = idm.acceleration(v, f.v0[rows], f.T[rows], f.s0[rows], f.a_max[rows], f.b[rows], gap, v - v_last, a_last)
        fast = a[0] >= -0.5 * f.b[rows]
        fits = fast | (a[1] >= 0.0)
        if not fits.any():
            return False
        v_in = np.where(fast, f.v0[rows], v_follow)
        self.next[lanes[fits]] += 1
        new = self._arrive(rows[fits], np.full(fits.sum(), self.x_entry), v_in[fits], t + COOL_DOWN)
        self.on = self.on.concat(new)
        return True

    # --- one step ---------------------------------------------------------------------------

    def step(self, j: int, record: bool) -> None:
        t = j * STEP
        index = LaneIndex(self.on.lane, self.on.lane_from, self.on.x)
        if self._enter(index, t):
            index = LaneIndex(self.on.lane, self.on.lane_from, self.on.x)
        on = self.on
        n = len(on)
        everyone = np.arange(n)
        self._start_braking(index, t)
        changing = np.flatnonzero(on.lane_from != on.lane)  # also follow the leader of the lane being left
        lead, left, old_lead = index.ahead_each((on.lane, on.x), (on.lane + 1, on.x),
                                                (on.lane_from[changing], on.x[changing]))
        a, behind_left, behind_old = self._follow_each([(everyone, lead), (everyone, left), (changing, old_lead)])
        a = self._keep_behind_slower_left(everyone, a, left, behind_left)
        a[changing] = np.minimum(a[changing], behind_old)
        braking = t < on.brake_until
        a = np.where(braking, np.minimum(a, -on.brake_decel), a)
        # Left and right changes alternate between steps: two vehicles can then never move into
        # the same lane from both sides at once without seeing each other.
        self._change_lanes(index, a, lead, braking, t, to_right=j % 2 == 1)
        a = np.maximum(a, -on.v / STEP)  # brake to a stop at the end of the step, never reverse
        x_next = on.x + on.v * STEP + 0.5 * a * STEP**2
        if record:
            self._record(j, a, x_next)
        on.x, on.v, on.acc = x_next, on.v + a * STEP, a
        done = (on.lane_from != on.lane) & (t + STEP >= on.lc_t0 + on.lc_duration - 1e-9)
        on.lane_from = np.where(done, on.lane, on.lane_from)
        on.cool_until = np.where(done, t + STEP + COOL_DOWN, on.cool_until)
        gone = on.x - 0.5 * on.length > self.x_exit
        if gone.any():
            self.on = on.take(~gone)

    def _follow(self, f: np.ndarray, lead: np.ndarray) -> np.ndarray:
        """IDM acceleration [m/s²] of vehicles f behind vehicles `lead` (−1: free road), shape (n,)."""
        on = self.on
        has = lead >= 0
        lj = np.where(has, lead, 0)
        gap = np.where(has, on.x[lj] - on.x[f] - 0.5 * (on.length[lj] + on.length[f]), np.inf)
        dv = np.where(has, on.v[f] - on.v[lj], 0.0)
        a_lead = np.where(has, on.acc[lj], on.a_max[f])
        return idm.acceleration(on.v[f], on.v0[f], on.T[f], on.s0[f], on.a_max[f], on.b[f], gap, dv, a_lead)

    def _follow_each(self, pairs: list[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
        """`_follow` of several (followers, leaders) pairs in one evaluation of the IDM, which works
        element by element: the same values as one call per pair, for a fraction of the calls."""
        sizes = np.cumsum([len(f) for f, _ in pairs])[:-1]
        a = self._follow(np.concatenate([f for f, _ in pairs]), np.concatenate([lead for _, lead in pairs]))
        return np.split(a, sizes)

    def _gap(self, back: np.ndarray, front: np.ndarray) -> np.ndarray:
        """Bumper-to-bumper gap [m] from vehicles `back` to `front`; inf where either is −1."""
        on = self.on
        has = (back >= 0) & (front >= 0)
        bj, fj = np.where(has, back, 0), np.where(has, front, 0)
        return np.where(has, on.x[fj] - on.x[bj] - 0.5 * (on.length[fj] + on.length[bj]), np.inf)

    def _keep_behind_slower_left(self, c: np.ndarray, a: np.ndarray, left: np.ndarray,
                                 behind_left: np.ndarray) -> np.ndarray:
        """Acceleration [m/s²] of vehicles c, shape (n,), given `a`, the IDM's towards the leader of
        their lane, and `behind_left`, the IDM's towards `left`, the leader of the lane to their left.

        A driver above V_CRIT does not pass a slower leader of the lane to its left while that lane
        moves faster than V_CRIT: it brakes to that leader's speed (at most comfortably), as the
        European rule asks.
        """
        on = self.on
        lj = np.where(left >= 0, left, 0)
        slower_left = (left >= 0) & (on.v[lj] > V_CRIT) & (on.v[c] > on.v[lj]) & (self._gap(c, left) > 0)
        limit = np.maximum(behind_left, -on.b[c])
        return np.where(slower_left, np.minimum(a, limit), a)

    def _change_lanes(self, index: LaneIndex, a: np.ndarray, lead: np.ndarray, braking: np.ndarray,
                      t: float, to_right: bool) -> None:
        on = self.on
        target = on.lane + (-1 if to_right else 1)
        free = (on.lane_from == on.lane) & (t >= on.cool_until) & ~braking
        c = np.flatnonzero(free & (target >= on.min_lane) & (target <= on.max_lane))
        if len(c) == 0:
            return
        m, x = target[c], on.x[c]
        new_lead, new_left = index.ahead_each((m, x), (m + 1, x))
        new_follow, old_follow = index.behind_each((m, x), (on.lane[c], x))
        old_lead = lead[c]
        n_has, o_has = new_follow >= 0, old_follow >= 0
        nj, oj = np.where(n_has, new_follow, 0), np.where(o_has, old_follow, 0)
        a_c_new, behind_new_left, a_n, a_n_new, a_o, a_o_new = self._follow_each(
            [(c, new_lead), (c, new_left), (nj, new_lead), (nj, c), (oj, c), (oj, old_lead)])
        a_c_new = self._keep_behind_slower_left(c, a_c_new, new_left, behind_new_left)
        a_n, a_n_new = np.where(n_has, a_n, 0.0), np.where(n_has, a_n_new, 0.0)
        a_o, a_o_new = np.where(o_has, a_o, 0.0), np.where(o_has, a_o_new, 0.0)
        lj = np.where(new_lead >= 0, new_lead, 0)
        ok = mobil.safe(self._gap(c, new_lead), self._gap(new_follow, c), on.v[c],
                        np.where(new_lead >= 0, on.v[lj], np.inf), np.where(n_has, on.v[nj], 0.0),
                        a_c_new, a_n_new, on.b_safe[c], on.s_min[c], on.time_gap[c])
        gain = mobil.incentive(a[c], a_c_new, a_n, a_n_new, a_o, a_o_new, on.politeness[c], on.bias[c], to_right)
        go, lanes = c[ok & (gain > on.threshold[c])], m[ok & (gain > on.threshold[c])]
        on.lane_from[go] = on.lane[go]
        on.lane[go] = lanes
        on.lc_t0[go] = t
        on.y0[go] = on.y1[go]
        on.y1[go] = self.centres[lanes] + on.offset[go]

    def _start_braking(self, index: LaneIndex, t: float) -> None:
        """Now and then, a vehicle in the section with a follower close behind brakes hard."""
        if self.braking_rate == 0 or self.rng.random() >= self.braking_rate * STEP / 60.0:
            return
        on = self.on
        follower = index.behind(on.lane, on.x)
        candidates = np.flatnonzero((on.x > self.road.x_min + 30.0) & (on.x < self.road.x_max - 150.0)
                                    & (on.v > 15.0) & (on.lane_from == on.lane) & (t >= on.brake_until)
                                    & (self._gap(follower, np.arange(len(on))) < 60.0))
        if len(candidates) == 0:
            return
        k = candidates[self.rng.integers(len(candidates))]
        on.brake_until[k] = t + self.rng.uniform(1.5, 2.5)
        on.brake_decel[k] = self.rng.uniform(5.5, 7.5)

    # --- recording --------------------------------------------------------------------------

    def _record(self, j: int, a: np.ndarray, x_next: np.ndarray) -> None:
        on = self.on
        seen = (on.x <= self.road.x_max) & (x_next >= self.road.x_min)
        self.records.append((on.k[seen], np.full(seen.sum(), j), on.x[seen], on.v[seen], a[seen],
                             on.lc_t0[seen], on.lc_duration[seen], on.y0[seen], on.y1[seen]))

    def steps(self) -> Steps:
        if not self.records:
            cols = [np.zeros(0, np.int64)] * 2 + [np.zeros(0)] * 7
        else:
            cols = [np.concatenate(c) for c in zip(*self.records)]
        return Steps(*cols)
