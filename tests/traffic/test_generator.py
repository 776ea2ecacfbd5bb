"""The traffic generator: the physics that must hold for every seed and option, the situations each
scenario feature is there to produce, and the highD files it writes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from stlkit.cli import main
from stlkit.errors import UsageError
from stlkit.traffic.generator import GeneratorConfig, generate_recording
from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.world import Scenario
from tests.examples import examples
from tests.recordings import SHORT_WARM_UP, generated

SHORT = 20.0  # [s] recorded per property example: enough traffic to test, cheap to simulate
FEATURE = 60.0  # [s] recorded for the feature tests


def simulated(config: GeneratorConfig) -> list[Scenario]:
    """The feature tests' recordings, simulated once per test run (`tests.recordings`); the
    properties and the determinism tests below call the generator itself."""
    return generated(config)


def dense(s: Scenario):
    return s.traffic.window(0, s.traffic.num_samples)


def lanes_of(s: Scenario, d) -> np.ndarray:
    """(N, T) lane index of each vehicle's centre, −1 where absent."""
    return np.where(d.present, s.road.lane_of(np.nan_to_num(d.y)), -1)


def is_truck(s: Scenario) -> np.ndarray:
    return s.traffic.vehicle_class == "Truck"


# Every example is a simulation, so shrinking a failure would take minutes: report it unshrunk.
NO_SHRINK = (Phase.explicit, Phase.reuse, Phase.generate)

configs = st.builds(
    GeneratorConfig, duration=st.just(SHORT), lanes=st.sampled_from([2, 3]), density=st.floats(4.0, 30.0),
    truck_share=st.floats(0.0, 0.5), seed=st.integers(0, 2**32 - 1), slow_trucks=st.floats(0.0, 1.0),
    cut_ins=st.floats(0.0, 1.0), congested_left=st.none() | st.floats(1.0, 16.0), hard_braking=st.floats(0.0, 10.0))


# --- physics, for every seed and option --------------------------------------------------------

def assert_no_overlap(s: Scenario) -> None:
    """No two boxes intersect, and along the road every gap between boxes side by side is positive."""
    d = dense(s)
    for t in range(d.present.shape[1]):
        p = np.flatnonzero(d.present[:, t])
        x, y, L, W = d.x[p, t], d.y[p, t], d.length[p], d.width[p]
        gap_x = np.abs(x[:, None] - x[None]) - (L[:, None] + L[None]) / 2  # (n, n) [m] bumper gap
        beside = np.abs(y[:, None] - y[None]) < (W[:, None] + W[None]) / 2  # lateral extents overlap
        np.fill_diagonal(beside, False)
        assert not beside.any() or gap_x[beside].min() > 0, f"boxes overlap at sample {t}"


def assert_kinematics_consistent(s: Scenario) -> None:
    """Velocities are the derivatives of positions and accelerations those of velocities.

    Longitudinally the acceleration is constant from a frame to the next, so the relations are
    exact; laterally the quintic's are exact only in the limit, hence the tolerances.
    """
    tr = s.traffic
    same = np.diff(tr.row_vehicle) == 0  # (R − 1,) consecutive rows of one vehicle
    dt = tr.dt
    for pos, vel, acc, tol_v, tol_a in (("x", "vx", "ax", 1e-6, 1e-6), ("y", "vy", "ay", 5e-3, 5e-2)):
        p, v, a = getattr(tr, pos), getattr(tr, vel), getattr(tr, acc)
        np.testing.assert_allclose((np.diff(p) / dt)[same], ((v[1:] + v[:-1]) / 2)[same], atol=tol_v)
        np.testing.assert_allclose((np.diff(v) / dt)[same], (a[:-1] if pos == "x" else (a[1:] + a[:-1]) / 2)[same],
                                   atol=tol_a)
    np.testing.assert_allclose(tr.heading, np.arctan2(tr.vy, tr.vx))


def assert_lane_changes_smooth(s: Scenario) -> None:
    """Lateral motion is gentle and every lane change seen whole lasts 3–5 s."""
    tr = s.traffic
    assert np.abs(tr.vy).max(initial=0) <= 3.0 and np.abs(tr.ay).max(initial=0) <= 3.0
    moving = np.abs(tr.vy) > 1e-9
    first = np.r_[True, np.diff(tr.row_vehicle) != 0]
    last = np.r_[first[1:], True]
    starts = np.flatnonzero(moving & ~np.r_[False, moving[:-1]] & ~first)
    ends = np.flatnonzero(moving & ~np.r_[moving[1:], False] & ~last)
    for a in starts:  # runs that start and end inside the record, in order per vehicle
        b = ends[np.searchsorted(ends, a)] if (ends >= a).any() else None
        if b is not None and tr.row_vehicle[a] == tr.row_vehicle[b] and not first[a + 1: b + 1].any():
            assert 3.0 - 2 * tr.dt <= (b - a + 1) * tr.dt <= 5.0 + 2 * tr.dt


def assert_plausible(s: Scenario, config: GeneratorConfig) -> None:
    tr, road = s.traffic, s.road
    k = tr.row_vehicle
    truck = is_truck(s)
    assert tr.dt == pytest.approx(0.04) and tr.num_samples <= round(config.duration * 25)
    assert ((tr.x >= road.x_min) & (tr.x <= road.x_max)).all()
    assert ((road.lane_of(tr.y) >= 0) & (road.lane_of(tr.y) < config.lanes)).all()
    assert road.num_lanes == config.lanes and 3.6 <= np.diff(road.bounds).min() <= 4.0
    assert (tr.vx >= 0).all() and tr.vx.max(initial=0) <= 40.0 + 1e-9
    assert tr.vx[truck[k]].max(initial=0) <= 26.0 + 1e-9
    assert ((tr.length[~truck] >= 4.0) & (tr.length[~truck] <= 5.2) & (tr.width[~truck] >= 1.75)
            & (tr.width[~truck] <= 2.0)).all()
    assert ((tr.length[truck] >= 10.0) & (tr.length[truck] <= 18.0) & (tr.width[truck] >= 2.45)
            & (tr.width[truck] <= 2.55)).all()


@settings(max_examples=examples(6), deadline=None, phases=NO_SHRINK)
@given(configs)
def test_physics_holds_for_every_seed_and_option(config):
    scenarios = generate_recording(config)
    assert [s.source["direction"] for s in scenarios] == [1, 2]
    ids = np.concatenate([s.traffic.ids for s in scenarios])
    assert len(np.unique(ids)) == len(ids) and (np.sort(ids) == np.arange(1, len(ids) + 1)).all()
    for s in scenarios:
        assert_plausible(s, config)
        assert_no_overlap(s)
        assert_kinematics_consistent(s)
        assert_lane_changes_smooth(s)


@settings(max_examples=examples(3), deadline=None, phases=NO_SHRINK)
@given(st.integers(0, 2**32 - 1), st.sampled_from([2, 3]))
def test_a_seed_gives_the_same_traffic_and_another_seed_other_traffic(seed, lanes):
    config = GeneratorConfig(duration=8.0, lanes=lanes, seed=seed, warm_up=SHORT_WARM_UP)
    a, b = generate_recording(config), generate_recording(config)
    c = generate_recording(dataclasses.replace(config, seed=seed + 1))
    for s, t in zip(a, b):
        assert s.road == t.road and s.source == t.source
        for name in ("ids", "start", "offsets", "x", "y", "vx", "vy", "ax", "ay", "length", "width"):
            np.testing.assert_array_equal(getattr(s.traffic, name), getattr(t.traffic, name))
    assert not all(len(s.traffic.x) == len(u.traffic.x) and np.array_equal(s.traffic.x, u.traffic.x)
                   for s, u in zip(a, c))


def test_recording_k_does_not_depend_on_the_others():
    config = GeneratorConfig(duration=5.0, seed=7, warm_up=SHORT_WARM_UP)
    third = generate_recording(config, 3)[0].traffic.x
    np.testing.assert_array_equal(generate_recording(config, 3)[0].traffic.x, third)
    assert not np.array_equal(generate_recording(config, 2)[0].traffic.x[:50], third[:50])


# --- the traffic looks like highD ----------------------------------------------------------------

@pytest.mark.parametrize("lanes", [2, 3])
def test_trucks_keep_right_and_cars_are_faster(lanes):
    for s in simulated(GeneratorConfig(duration=FEATURE, lanes=lanes, seed=11)):
        tr = s.traffic
        truck = is_truck(s)[tr.row_vehicle]
        lane = s.road.lane_of(tr.y)
        assert (lane[truck] == 0).mean() >= 0.8
        if lanes == 3:
            assert (lane[truck] < 2).all()  # never in the leftmost of three lanes
        assert 19.0 <= np.median(tr.vx[truck]) <= 25.0
        assert 24.0 <= np.median(tr.vx[~truck]) <= 36.0
        assert np.median(tr.vx[lane == lanes - 1]) > np.median(tr.vx[lane == 0])


# --- each scenario feature produces its situation -----------------------------------------------

def passes(s: Scenario, fast: np.ndarray, slow: np.ndarray, side: int) -> np.ndarray:
    """(F, S) whether vehicle fast[i] passes vehicle slow[j] while in the lane `side` lanes to its left."""
    d = dense(s)
    lane = lanes_of(s, d)
    both = d.present[fast][:, None] & d.present[slow][None]  # (F, S, T)
    beside = both & (lane[fast][:, None] == lane[slow][None] + side)
    ahead = np.nan_to_num(d.x[fast][:, None] - d.x[slow][None]) > 0
    overtaken = beside[..., 1:] & beside[..., :-1] & ~ahead[..., :-1] & ahead[..., 1:]
    return overtaken.any(axis=-1)


def test_slow_trucks_are_overtaken_on_their_left():
    s = simulated(GeneratorConfig(duration=FEATURE, seed=3, slow_trucks=1.0))[1]
    tr = s.traffic
    mean_speed = np.add.reduceat(tr.vx, tr.offsets[:-1]) / tr.count
    slow = np.flatnonzero(is_truck(s) & (mean_speed < 21.5))
    cars = np.flatnonzero(~is_truck(s))
    assert len(slow) > 0 and passes(s, cars, slow, side=1).any()


def close_cut_ins(s: Scenario, time_gap: float) -> int:
    """How many vehicles entered a lane less than `time_gap` [s] in front of the vehicle behind them
    there (its bumper gap over its speed, when the changer's centre crosses the lane marking)."""
    d = dense(s)
    lane = lanes_of(s, d)
    count = 0
    for i, t in zip(*np.nonzero((lane[:, 1:] != lane[:, :-1]) & (lane[:, 1:] >= 0) & (lane[:, :-1] >= 0))):
        t += 1
        behind = (lane[:, t] == lane[i, t]) & (np.nan_to_num(d.x[:, t], nan=np.inf) < d.x[i, t])
        if behind.any():
            j = np.flatnonzero(behind)[np.argmax(d.x[behind, t])]
            gap = d.x[i, t] - d.x[j, t] - (d.length[i] + d.length[j]) / 2
            count += gap < time_gap * d.vx[j, t]
    return count


def test_cut_ins_come_closer_than_anyone_else_would():
    on = simulated(GeneratorConfig(duration=FEATURE, seed=11, cut_ins=0.6))
    off = simulated(GeneratorConfig(duration=FEATURE, seed=11))  # as the trucks' test
    assert sum(close_cut_ins(s, 0.5) for s in on) > 0
    assert sum(close_cut_ins(s, 0.5) for s in off) == 0


@pytest.mark.parametrize("speed", [2.5, 7.0, 14.0])
def test_congested_left_lane_moves_at_its_speed_and_is_passed_on_the_right(speed):
    s = simulated(GeneratorConfig(duration=FEATURE, seed=5, congested_left=speed))[0]
    tr = s.traffic
    lane = s.road.lane_of(tr.y)
    left = lane == s.road.num_lanes - 1
    assert 0.8 * speed <= np.median(tr.vx[left]) <= speed
    assert np.median(tr.vx[~left]) >= 18.0
    in_left = np.unique(tr.row_vehicle[left])
    others = np.setdiff1d(np.arange(tr.num_vehicles), in_left)
    assert passes(s, others, in_left, side=-1).any()  # passing the queue on its right


def test_hard_braking_happens_in_front_of_a_follower():
    on = simulated(GeneratorConfig(duration=FEATURE, seed=11, hard_braking=4.0))
    off = simulated(GeneratorConfig(duration=FEATURE, seed=11))
    found = 0
    for s in on:
        d = dense(s)
        lane = lanes_of(s, d)
        hard = np.nan_to_num(d.ax) <= -5.5  # (N, T)
        onset = hard[:, 1:] & ~hard[:, :-1]
        for i, t in zip(*np.nonzero(onset)):
            t += 1
            lasting = hard[i, t: t + 37].all()  # ≥ 1.5 s
            behind = (lane[:, t] == lane[i, t]) & (np.nan_to_num(d.x[:, t], nan=np.inf) < d.x[i, t])
            gaps = d.x[i, t] - d.x[behind, t] - (d.length[i] + d.length[behind]) / 2
            found += bool(lasting and (gaps < 60.0).any())
    assert found > 0
    assert min(s.traffic.ax.min() for s in off) > -5.0


# --- options ------------------------------------------------------------------------------------

@pytest.mark.parametrize("warm_up", [0.0, 10.0, 60.0])
def test_the_warm_up_is_simulated_before_the_recording(warm_up):
    simulated_s = []
    config = GeneratorConfig(duration=2.0, seed=1, warm_up=warm_up)
    generate_recording(config, progress=simulated_s.append)
    assert sum(simulated_s) == pytest.approx(2 * (warm_up + 2.0))  # both directions, in 0.2 s steps


@pytest.mark.parametrize("bad", [
    {"lanes": 4}, {"lanes": 1}, {"lanes": 2.0}, {"duration": 0.0}, {"duration": float("nan")},
    {"density": 0.0}, {"density": -3.0}, {"density": float("inf")}, {"truck_share": 1.5}, {"slow_trucks": -0.1},
    {"cut_ins": 2.0}, {"congested_left": 0.0}, {"congested_left": float("nan")}, {"hard_braking": -1.0},
    {"seed": -1}, {"seed": 1.5}, {"length": 50.0}, {"lane_width": 5.0}, {"truck_share": True},
    {"warm_up": -0.2}, {"warm_up": 3600.2}, {"warm_up": float("nan")}])
def test_bad_options_are_rejected(bad):
    with pytest.raises(UsageError):
        GeneratorConfig(**bad)


@pytest.mark.parametrize("argv, word", [
    (["--lanes", "4"], "--lanes"), (["--density", "-1"], "--density"), (["--truck-share", "2"], "--truck-share"),
    (["--congested-left", "0"], "--congested-left"), (["--recordings", "0"], "--recordings"),
    (["--duration", "0"], "--duration"), (["--warm-up", "-1"], "--warm-up")])
def test_cli_rejects_bad_options_in_one_line(tmp_path, capsys, argv, word):
    assert main(["generate", str(tmp_path / "out"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and word in err


def test_cli_writes_numbered_highd_recordings(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["generate", str(out), "--recordings", "2", "--duration", "6", "--seed", "3", "--lanes", "2",
                 "--warm-up", str(SHORT_WARM_UP), "--quiet"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"{k:02d}_{n}.csv" for k in (1, 2) for n in ("recordingMeta", "tracks", "tracksMeta")]
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and "01_tracks.csv" in lines[0] and "vehicles" in lines[0]
    scenarios = read_recording(out / "02_tracks.csv")
    assert [s.road.num_lanes for s in scenarios] == [2, 2]


# --- the highD files: derived columns consistent with the trajectories -------------------------

def reference_tracks(tracks: pd.DataFrame, markings: np.ndarray, x_range: tuple[float, float]) -> pd.DataFrame:
    """The derived highD columns recomputed one frame and vehicle at a time (slow on purpose).

    `tracks` carries each row's drivingDirection; direction 1 drives towards −x, 2 towards +x.
    """
    x0, x1 = x_range
    out = []
    for _, f in tracks.groupby("frame"):
        c = {name: f[name].to_numpy() for name in ("frame", "id", "x", "y", "width", "height", "xVelocity",
                                                     "drivingDirection")}
        lane = 1 + (markings[None] < (c["y"] + c["height"] / 2)[:, None]).sum(axis=1)
        for i in range(len(lane)):
            sx = 1.0 if c["drivingDirection"][i] == 2 else -1.0
            s = sx * (c["x"] + c["width"] / 2)  # centres along the driving direction
            front, rear, v = s + c["width"] / 2, s - c["width"] / 2, sx * c["xVelocity"]
            own = (lane == lane[i]) & (np.arange(len(lane)) != i)
            ahead, behind = np.flatnonzero(own & (s > s[i])), np.flatnonzero(own & (s < s[i]))
            lead = ahead[np.argmin(s[ahead])] if len(ahead) else None
            row = {"frame": c["frame"][i], "id": c["id"][i], "laneId": lane[i],
                   "precedingId": c["id"][lead] if lead is not None else 0,
                   "followingId": c["id"][behind[np.argmax(s[behind])]] if len(behind) else 0,
                   # towards +x the front bumper is the box's right edge, towards −x its left edge
                   "frontSightDistance": x1 - (c["x"][i] + c["width"][i]) if sx > 0 else c["x"][i] - x0,
                   "backSightDistance": c["x"][i] - x0 if sx > 0 else x1 - (c["x"][i] + c["width"][i])}
            if lead is not None:
                dhw = rear[lead] - front[i]
                row.update(dhw=dhw, thw=dhw / v[i] if v[i] > 0 else 0.0, precedingXVelocity=c["xVelocity"][lead],
                           ttc=dhw / (v[i] - v[lead]) if v[i] > v[lead] else 0.0)
            else:
                row.update(dhw=0.0, thw=0.0, ttc=0.0, precedingXVelocity=0.0)
            # Looking along the driving direction, left is towards smaller laneId for direction 2.
            row["touching"] = False
            for side, step in (("left", -1 if sx > 0 else 1), ("right", 1 if sx > 0 else -1)):
                there = lane == lane[i] + step
                # Bumpers level to 0.01 m (the file's precision) are both alongside and not: either is right.
                level = (np.abs(rear - front[i]) < 1e-6) | (np.abs(front - rear[i]) < 1e-6)
                row["touching"] |= bool((there & level).any())
                wholly_ahead = np.flatnonzero(there & (rear >= front[i]))
                wholly_behind = np.flatnonzero(there & (front <= rear[i]))
                overlapping = np.flatnonzero(there & (rear < front[i]) & (front > rear[i]))
                pick = {f"{side}PrecedingId": (wholly_ahead, -rear), f"{side}FollowingId": (wholly_behind, front),
                        f"{side}AlongsideId": (overlapping, rear)}  # the nearest / the furthest ahead
                for name, (cand, score) in pick.items():
                    row[name] = c["id"][cand[np.argmax(score[cand])]] if len(cand) else 0
            out.append(row)
    return pd.DataFrame(out).sort_values(["id", "frame"]).reset_index(drop=True)


def test_written_derived_columns_match_the_trajectories(tmp_path):
    config = GeneratorConfig(duration=8.0, seed=21, cut_ins=0.5, density=20.0, warm_up=SHORT_WARM_UP)
    scenarios = generate_recording(config)
    path = tmp_path / "01_tracks.csv"
    write_recording(scenarios, path)
    tracks = pd.read_csv(path).sort_values(["id", "frame"]).reset_index(drop=True)
    meta = pd.read_csv(tmp_path / "01_tracksMeta.csv")
    rec = pd.read_csv(tmp_path / "01_recordingMeta.csv", dtype={"month": str}).iloc[0]
    markings = np.sort(np.r_[[float(m) for m in rec["upperLaneMarkings"].split(";")],
                             [float(m) for m in rec["lowerLaneMarkings"].split(";")]])
    lane_widths = np.diff(np.array([float(m) for m in rec["lowerLaneMarkings"].split(";")]))
    np.testing.assert_allclose(lane_widths, np.diff(scenarios[1].road.bounds), atol=0.006)

    # Trajectories as generated (highD rounds to 0.01): direction 2 drives towards +x from x = 0.
    s2 = scenarios[1].traffic
    mine = tracks[tracks["id"].isin(s2.ids)]
    np.testing.assert_allclose(mine["x"] + mine["width"] / 2, s2.x, atol=0.011)
    np.testing.assert_allclose(mine["xVelocity"], s2.vx, atol=0.006)

    direction = meta.set_index("id")["drivingDirection"]
    ref = reference_tracks(tracks.assign(drivingDirection=tracks["id"].map(direction)), markings, (0.0, config.length))
    clear = ~ref["touching"]
    assert clear.mean() > 0.99
    for column in ("laneId", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
                   "rightPrecedingId", "rightAlongsideId", "rightFollowingId"):
        np.testing.assert_array_equal(tracks[column][clear], ref[column][clear], err_msg=column)
        assert (ref[column] > 0).any(), column  # the recording exercises every kind of neighbour
    for column in ("dhw", "thw", "ttc", "precedingXVelocity", "frontSightDistance", "backSightDistance"):
        np.testing.assert_allclose(tracks[column], ref[column], atol=0.011, err_msg=column)

    by_id = tracks.groupby("id")
    meta = meta.set_index("id").loc[by_id.size().index]
    v = tracks["xVelocity"].abs()
    np.testing.assert_array_equal(meta["numFrames"], by_id.size())
    np.testing.assert_array_equal(meta["initialFrame"], by_id["frame"].min())
    np.testing.assert_array_equal(meta["finalFrame"], by_id["frame"].max())
    np.testing.assert_allclose(meta["minXVelocity"], v.groupby(tracks["id"]).min(), atol=0.006)
    np.testing.assert_allclose(meta["maxXVelocity"], v.groupby(tracks["id"]).max(), atol=0.006)
    np.testing.assert_allclose(meta["meanXVelocity"], v.groupby(tracks["id"]).mean(), atol=0.006)
    np.testing.assert_allclose(meta["traveledDistance"], (by_id["x"].last() - by_id["x"].first()).abs(), atol=0.011)
    led = tracks["precedingId"] > 0
    np.testing.assert_allclose(meta["minDHW"], tracks["dhw"].where(led).groupby(tracks["id"]).min().fillna(-1),
                               atol=0.011)
    np.testing.assert_array_equal(meta["numLaneChanges"], by_id["laneId"].agg(lambda a: int((np.diff(a) != 0).sum())))
    assert (meta["numLaneChanges"] > 0).any()  # the check above saw lane changes
    assert rec["numVehicles"] == len(meta) and rec["numTrucks"] == (meta["class"] == "Truck").sum()
    assert rec["numCars"] == (meta["class"] == "Car").sum()
    assert rec["duration"] == pytest.approx(tracks["frame"].max() / 25, abs=0.006)
    assert rec["totalDrivenTime"] == pytest.approx(meta["numFrames"].sum() / 25, abs=0.011)
    assert rec["totalDrivenDistance"] == pytest.approx(meta["traveledDistance"].sum(), abs=0.01 * len(meta))


def test_behind_a_standing_leader_the_heuristic_brakes_to_a_stop_within_the_gap():
    """The constant-acceleration heuristic at a leader that stands and does not accelerate is the
    limit of v² a_l / (-2 s a_l): -v² / 2s, here -20² / (2 · 50) = -4 m/s² (it read 0/0 as 0 before)."""
    from stlkit.traffic.generator.idm import _constant_acceleration_heuristic as cah

    v, s = np.array([20.0, 20.0]), np.array([50.0, 50.0])
    np.testing.assert_allclose(cah(v, s, dv=v, a_l=np.array([0.0, -1e-6])), [-4.0, -4.0], rtol=1e-5)
