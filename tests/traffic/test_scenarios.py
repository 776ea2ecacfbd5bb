"""The training-scenario cutter: every window satisfies its constraints, the vectorised gap search
agrees with a brute-force one, and impossible requests fail clearly."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.errors import TraceError, UsageError
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.training import CLEARANCE, WINDOW, cut, cut_scenario, cut_scenarios, free_start
from stlkit.traffic.world import CHANNELS, Road, Scenario, Sign, Traffic
from tests.examples import examples
from tests.recordings import SHORT_WARM_UP, generated


@functools.lru_cache(maxsize=None)
def recording(density: float) -> Scenario:
    return generated(GeneratorConfig(duration=60.0, seed=8, density=density, warm_up=SHORT_WARM_UP))[1]


def box_distance(x: float, y: float, length: float, width: float, xs, ys, lengths, widths) -> np.ndarray:
    """Euclidean distance [m] between one axis-aligned box and many, 0 where they overlap."""
    gx = np.maximum(np.abs(xs - x) - (lengths + length) / 2, 0.0)
    gy = np.maximum(np.abs(ys - y) - (widths + width) / 2, 0.0)
    return np.hypot(gx, gy)


def snapshot(x, y, length, width, road: Road) -> Scenario:
    """A one-sample scenario with vehicles at the given positions [m] and sizes."""
    n = len(x)
    zeros = np.zeros((n, 1))
    channels = {name: zeros for name in CHANNELS}
    channels.update(x=np.asarray(x, float)[:, None], y=np.asarray(y, float)[:, None])
    traffic = Traffic.from_dense(0.04, np.arange(1, n + 1), np.ones((n, 1), bool), np.asarray(length, float),
                                 np.asarray(width, float), **channels)
    return Scenario(road, traffic)


ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 420.0)


@settings(max_examples=examples(40), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.sampled_from([8.0, 25.0]))
def test_every_window_satisfies_its_constraints(seed, density):
    rec = recording(density)
    (ts,) = cut_scenarios(rec, 1, seed)
    road, window, ego = ts.scenario.road, ts.scenario.traffic, ts.ego
    width = round(WINDOW / rec.traffic.dt)
    assert 0 <= ts.t0 <= rec.traffic.num_samples - width and window.num_samples <= width
    assert ego.speed == 15.0 and 0 <= ego.lane < road.num_lanes and ego.y == pytest.approx(road.centres[ego.lane])
    assert road.x_min + ego.length / 2 <= ego.x and 150.0 <= ts.goal_x - ego.x <= 350.0 and ts.goal_x <= road.x_max
    assert 100.0 <= ts.sign_x <= 350.0 and Sign("no_overtaking", ts.sign_x) in road.signs
    # The window holds the recording's samples t0 … t0 + width − 1, renumbered from 0.
    a, b = window.window(0, width), rec.traffic.window(ts.t0, ts.t0 + width)
    keep = b.present.any(axis=1)
    np.testing.assert_array_equal(a.ids, b.ids[keep])
    np.testing.assert_array_equal(a.present, b.present[keep])
    np.testing.assert_array_equal(np.nan_to_num(a.x), np.nan_to_num(b.x[keep]))
    # At its first sample the ego is at least CLEARANCE from every vehicle, box to box.
    first = a.present[:, 0]
    d = box_distance(ego.x, ego.y, ego.length, ego.width, a.x[first, 0], a.y[first, 0], a.length[first], a.width[first])
    assert (d >= CLEARANCE - 1e-9).all()


def test_a_seed_names_a_set_of_scenarios():
    rec = recording(8.0)
    a, b, c = cut_scenarios(rec, 5, 1), cut_scenarios(rec, 5, 1), cut_scenarios(rec, 5, 2)
    assert [(s.t0, s.ego, s.goal_x, s.sign_x) for s in a] == [(s.t0, s.ego, s.goal_x, s.sign_x) for s in b]
    assert [(s.t0, s.ego) for s in a] != [(s.t0, s.ego) for s in c]
    assert len({s.t0 for s in a}) > 1  # windows are spread over the recording


scattered = st.lists(st.tuples(st.floats(-20.0, 300.0), st.integers(0, 2), st.floats(-0.6, 0.6),
                               st.sampled_from([(4.5, 1.9), (16.5, 2.5), (4.0, 1.75)])), max_size=90)


@st.composite
def columns(draw):
    """A column of cars in every lane, 5–16 m apart: some lanes have room for the ego, some none."""
    cars = []
    for lane in range(3):
        x = draw(st.floats(-30.0, 0.0))
        while x < 300.0:
            cars.append((x, lane, 0.0, (4.5, 1.9)))
            x += draw(st.floats(5.0, 16.0))
    return cars


vehicles = st.one_of(scattered, columns())


@settings(max_examples=examples(150), deadline=None)
@given(vehicles, st.integers(0, 2**32 - 1))
def test_gap_search_agrees_with_brute_force(cars, seed):
    x = np.array([c[0] for c in cars])
    y = np.array([ROAD.centres[c[1]] + c[2] for c in cars])
    length, width = np.array([c[3][0] for c in cars]), np.array([c[3][1] for c in cars])
    s = snapshot(x, y, length, width, ROAD)
    x_lo, x_hi = 2.25, 270.0
    grid = np.linspace(x_lo, x_hi, 2000)[:, None]  # (G, 1) candidate ego centres [m]
    free_on_grid = any((box_distance(grid, c, 4.5, 1.8, x, y, length, width).min(axis=1, initial=np.inf)
                        >= CLEARANCE).any() for c in ROAD.centres)
    rng = np.random.default_rng(seed)
    found = [free_start(s, 0, rng, x_lo, x_hi, 4.5, 1.8) for _ in range(5)]
    if free_on_grid:
        assert all(f is not None for f in found)
    for f in found:
        if f is None:
            assert not free_on_grid
            continue
        lane, x_ego = f
        assert x_lo <= x_ego <= x_hi
        d = box_distance(x_ego, ROAD.centres[lane], 4.5, 1.8, x, y, length, width)
        assert d.min(initial=np.inf) >= CLEARANCE - 1e-9


def test_an_empty_road_gives_starts_spread_over_every_lane_and_place():
    s = snapshot([], [], [], [], ROAD)
    rng = np.random.default_rng(0)
    starts = [free_start(s, 0, rng, 10.0, 200.0, 4.5, 1.8) for _ in range(600)]
    lanes, xs = np.array([f[0] for f in starts]), np.array([f[1] for f in starts])
    assert set(lanes) == {0, 1, 2} and np.histogram(xs, bins=4, range=(10, 200))[0].min() > 100


def test_a_full_road_has_no_gap():
    x = np.repeat(np.arange(-10.0, 430.0, 7.0), 3)
    lanes = np.tile([0, 1, 2], len(x) // 3)
    s = snapshot(x, ROAD.centres[lanes], np.full(len(x), 4.5), np.full(len(x), 1.8), ROAD)
    assert free_start(s, 0, np.random.default_rng(0), 2.25, 270.0, 4.5, 1.8) is None
    with pytest.raises(TraceError, match="gap"):
        cut_scenario(s, np.random.default_rng(0), duration=0.04)


def test_cut_keeps_the_samples_of_the_window():
    rec = recording(8.0)
    t = cut(rec.traffic, 100, 600)
    a, b = t.window(0, 500), rec.traffic.window(100, 600)
    keep = b.present.any(axis=1)
    for name in ("x", "y", "vx", "ax", "heading"):
        np.testing.assert_array_equal(np.nan_to_num(getattr(a, name)), np.nan_to_num(getattr(b, name)[keep]))
    assert t.num_samples <= 500 and (t.start >= 0).all()


def test_impossible_requests_fail_clearly():
    rec = recording(8.0)
    with pytest.raises(TraceError, match="window"):
        cut_scenario(rec, np.random.default_rng(0), duration=120.0)
    short_road = Scenario(Road(ROAD.lane_bounds, 0.0, 120.0), rec.traffic)
    with pytest.raises(TraceError, match="goal distance"):
        cut_scenario(short_road, np.random.default_rng(0))
    for bad in ({"duration": 0.0}, {"duration": float("nan")}, {"ego_length": -1.0}, {"ego_width": 5.0}):
        with pytest.raises(UsageError):
            cut_scenario(rec, np.random.default_rng(0), **bad)
    with pytest.raises(UsageError):
        cut_scenarios(rec, -1)
