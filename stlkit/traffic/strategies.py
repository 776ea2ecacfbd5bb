"""Hypothesis strategies for the traffic world: scenarios built by hand and drawn at random.

`scenario_of({...})` builds a situation a rule is about; `scenarios(...)` draws straight-road
traffic (vehicles at constant speed, in a lane or changing lanes once; vehicle 1 always present).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from hypothesis import strategies as st

__all__ = ["scenario_of", "scenarios"]


def scenario_of(vehicles, dt: float = 0.1, lanes: Sequence[float] = (0.0, 3.5, 7.0, 10.5),
                x_range: tuple[float, float] = (0.0, 500.0), signs=()):
    """A Scenario from a dict id -> {"x", "y", "vx", optional "vy", "present", "length", "width"}.

    Arrays are (T,) and share one length; "present" defaults to all samples. Handy for building
    the situations a rule is about by hand.
    """
    from stlkit.traffic.world import Road, Scenario, Traffic

    ids = np.array(list(vehicles), dtype=np.int64)
    rows = list(vehicles.values())
    T = len(np.atleast_1d(rows[0]["x"]))

    def channel(name, default=0.0):
        return np.array([np.broadcast_to(np.asarray(r.get(name, default), float), (T,)) for r in rows])

    present = np.array([np.broadcast_to(np.asarray(r.get("present", True), bool), (T,)) for r in rows])
    vx, vy = channel("vx"), channel("vy")
    traffic = Traffic.from_dense(
        dt, ids, present, np.array([r.get("length", 4.5) for r in rows], float),
        np.array([r.get("width", 1.8) for r in rows], float),
        np.array([r.get("class", "Car") for r in rows], dtype=object),
        x=channel("x"), y=channel("y"), vx=vx, vy=vy, ax=np.gradient(vx, dt, axis=1) if T > 1 else 0 * vx,
        ay=np.gradient(vy, dt, axis=1) if T > 1 else 0 * vy, heading=np.arctan2(vy, vx))
    return Scenario(Road(tuple(lanes), *x_range, tuple(signs)), traffic, {"format": "test"})


@st.composite
def scenarios(draw, max_vehicles: int = 5, min_length: int = 2, max_length: int = 25, dt: float = 0.2,
              lanes: int = 3, lane_width: float = 3.5, min_speed: float = 0.0, max_speed: float = 40.0):
    """Straight-road traffic: vehicles at constant speed, each in a lane or changing lanes once,
    each present on one run of consecutive samples. Vehicle 1 is always present (use it as ego)."""
    T = draw(st.integers(min_length, max_length))
    N = draw(st.integers(1, max_vehicles))
    t = np.arange(T) * dt
    vehicles = {}
    for i in range(1, N + 1):
        lane = draw(st.integers(0, lanes - 1))
        target = draw(st.integers(max(lane - 1, 0), min(lane + 1, lanes - 1)))
        y0, y1 = (lane + 0.5) * lane_width, (target + 0.5) * lane_width
        t_change = draw(st.integers(0, T - 1)) * dt
        duration = draw(st.sampled_from([1.0, 2.0, 4.0]))
        share = np.clip((t - t_change) / duration, 0.0, 1.0)
        y = y0 + (y1 - y0) * (10 * share ** 3 - 15 * share ** 4 + 6 * share ** 5)
        vy = np.gradient(y, dt) if T > 1 else np.zeros(T)
        speed = draw(st.integers(int(min_speed * 2), int(max_speed * 2))) / 2
        x0 = draw(st.integers(0, 300))
        if i == 1:
            present = np.ones(T, dtype=bool)
        else:
            a = draw(st.integers(0, T - 1))
            b = draw(st.integers(a + 1, T))
            present = (np.arange(T) >= a) & (np.arange(T) < b)
        length = draw(st.sampled_from([4.5, 5.0, 12.0]))
        vehicles[i] = {"x": x0 + speed * t, "y": y, "vx": np.full(T, speed), "vy": vy, "present": present,
                       "length": length, "width": 2.5 if length > 10 else 1.8}
    lanes_y = tuple(k * lane_width for k in range(lanes + 1))
    return scenario_of(vehicles, dt, lanes_y, (-100.0, 900.0))
