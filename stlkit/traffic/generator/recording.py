"""A synthetic highD recording: two independently simulated driving directions at 25 Hz.

Each direction becomes a `Scenario` in its own road frame; laying the two carriageways out in
highD coordinates and deriving the highD columns is the writer's job (`stlkit.traffic.highd`). Vehicle
ids are numbered over both directions in order of appearance, as in highD.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from stlkit.errors import UsageError
from stlkit.traffic.generator import lateral
from stlkit.traffic.generator.config import GeneratorConfig
from stlkit.traffic.generator.fleet import Table
from stlkit.traffic.generator.simulate import STEP, Steps, simulate
from stlkit.traffic.world import Road, Scenario, Traffic

FRAME_RATE = 25  # [1/s] highD
FRAME = 1.0 / FRAME_RATE  # [s]
_PER_STEP = round(STEP / FRAME)  # frames per simulation step
_WEEKDAYS = ("Mon", "Tue", "Wed", "Thu", "Fri")


def generate_recording(config: GeneratorConfig, recording_id: int = 1,
                       progress: Callable[[float], None] | None = None) -> list[Scenario]:
    """Simulate recording `recording_id` of `config`: one Scenario per driving direction (1, 2).

    The random draws depend only on (config.seed, recording_id), so recording 3 of a seed is the
    same whether or not recordings 1 and 2 were generated. `progress` is called with simulated
    seconds as the simulation advances (warm-up included).
    """
    if not (isinstance(recording_id, int) and recording_id >= 1):
        raise UsageError(f"recording_id must be a positive integer, got {recording_id!r}")
    meta_seed, *direction_seeds = np.random.SeedSequence([config.seed, recording_id]).spawn(3)
    rng = np.random.default_rng(meta_seed)
    road = make_road(config, rng)
    meta = _recording_meta(recording_id, rng)
    n_frames = round(config.duration * FRAME_RATE)
    parts = []
    for seed in direction_seeds:
        fleet, steps = simulate(config, road, np.random.default_rng(seed), progress)
        parts.append((fleet, frames(steps, road, n_frames)))
    ids = _number([rows for _, rows in parts])
    return [Scenario(road, _traffic(fleet, rows, vehicle_ids),
                     {"direction": direction, "recording_meta": dict(meta),
                      "generator": {**config.as_dict(), "recording": recording_id}})
            for direction, (fleet, rows), vehicle_ids in zip((1, 2), parts, ids)]


def make_road(config: GeneratorConfig, rng: np.random.Generator) -> Road:
    """The carriageway of one direction: `lanes` lanes of equal width from y = 0, x in [0, length]."""
    width = config.lane_width if config.lane_width is not None else round(float(rng.uniform(3.6, 4.0)), 2)
    return Road(tuple(round(width * i, 9) for i in range(config.lanes + 1)), 0.0, float(config.length))


def frames(steps: Steps, road: Road, n_frames: int) -> dict[str, np.ndarray]:
    """The 25 Hz rows of the vehicles inside the section, shape (R,), in no particular order.

    Each step's polynomials are evaluated at its frames, so nothing is interpolated: within a step
    x = x0 + v·τ + a·τ²/2 and vx = v + a·τ exactly, and y follows the quintic of the lane change.
    A vehicle is in the recording while its centre is within the section; since no vehicle ever
    reverses, those frames are consecutive.
    """
    tau = np.arange(_PER_STEP) * FRAME  # (S,) [s] frame times within a step
    a = steps.a[:, None]  # (r, 1)
    x = steps.x[:, None] + steps.v[:, None] * tau + 0.5 * a * tau**2  # (r, S)
    frame = steps.step[:, None] * _PER_STEP + np.arange(_PER_STEP)  # (r, S)
    y, vy, ay = lateral.profile(frame * FRAME, steps.lc_t0[:, None], steps.lc_duration[:, None],
                                steps.y0[:, None], steps.y1[:, None])
    keep = (x >= road.x_min) & (x <= road.x_max) & (frame < n_frames)
    rows = {
        "vehicle": np.broadcast_to(steps.vehicle[:, None], x.shape)[keep],
        "frame": frame[keep],
        "x": x[keep],
        "y": y[keep],
        "vx": (steps.v[:, None] + a * tau)[keep],
        "vy": vy[keep],
        "ax": np.broadcast_to(a, x.shape)[keep],
        "ay": ay[keep],
    }
    rows["heading"] = np.arctan2(rows["vy"], rows["vx"])
    return rows


def _number(parts: list[dict[str, np.ndarray]]) -> list[np.ndarray]:
    """highD-style ids 1, 2, … over all directions by first frame, then direction; per part (N_d,)."""
    firsts = []
    for d, rows in enumerate(parts):
        vehicles, first = np.unique(rows["vehicle"], return_index=True)
        firsts.append((rows["frame"][first], np.full(len(vehicles), d), vehicles))
    frame, direction, vehicle = (np.concatenate(c) for c in zip(*firsts))
    order = np.lexsort((vehicle, direction, frame))
    ids = np.empty(len(order), np.int64)
    ids[order] = np.arange(1, len(order) + 1)
    bounds = np.cumsum([0] + [len(f[0]) for f in firsts])
    return [ids[bounds[d]:bounds[d + 1]] for d in range(len(parts))]


def _traffic(fleet: Table, rows: dict[str, np.ndarray], ids: np.ndarray) -> Traffic:
    """Row-wise Traffic of one direction; `ids` (N,) belong to the sorted unique fleet rows."""
    vehicles = np.unique(rows["vehicle"])  # (N,) fleet rows, sorted
    row_id = ids[np.searchsorted(vehicles, rows["vehicle"])]  # (R,)
    order = np.lexsort((rows["frame"], row_id))  # by id, then frame
    by_id = np.argsort(ids)
    count = np.bincount(np.searchsorted(vehicles, rows["vehicle"]), minlength=len(vehicles))[by_id]
    offsets = np.concatenate([[0], np.cumsum(count)]).astype(np.int64)
    f = fleet.take(vehicles[by_id])
    return Traffic(
        dt=FRAME, ids=ids[by_id], start=rows["frame"][order][offsets[:-1]].astype(np.int64), offsets=offsets,
        **{name: rows[name][order] for name in ("x", "y", "vx", "vy", "ax", "ay", "heading")},
        length=f.length, width=f.width, vehicle_class=np.where(f.is_truck, "Truck", "Car").astype(object))


def _recording_meta(recording_id: int, rng: np.random.Generator) -> dict:
    """Plausible highD recordingMeta fields that do not follow from the trajectories."""
    hour, minute = int(rng.integers(7, 19)), int(rng.integers(0, 60))
    return {"id": recording_id, "frameRate": FRAME_RATE, "locationId": int(rng.integers(1, 7)),
            "speedLimit": -1.0, "month": f"{int(rng.integers(1, 13)):02d}.{int(rng.integers(2017, 2019))}",
            "weekDay": _WEEKDAYS[int(rng.integers(len(_WEEKDAYS)))], "startTime": f"{hour:02d}:{minute:02d}"}
