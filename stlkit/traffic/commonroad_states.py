"""The obstacles of a CommonRoad scenario as row arrays: one row per obstacle and time step.

commonroad-io hands out one Python object per state, so the states are read once, obstacle by
obstacle, into flat arrays; everything after that (the curvilinear transform, the road frame) is
whole-array numpy. Rows are sorted by obstacle id, then time step, as `Traffic` stores them.

A state's `velocity` and `acceleration` are along its `orientation` (the vehicle's longitudinal
axis, as in CommonRoad's kinematic models); `velocity_y` and `acceleration_y`, where present, are
across it, to the left. A state without velocity or acceleration gets it from the positions
(velocities) or velocities (accelerations) by differences over the obstacle's time steps.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from stlkit.errors import DataError

__all__ = ["Rows", "obstacle_rows", "rates"]


@dataclass(frozen=True)
class Rows:
    """The obstacles' states in the file's global frame; (N,) per obstacle, (R,) per row."""

    ids: np.ndarray  # (N,) int64
    vehicle_class: np.ndarray  # (N,) str: the obstacle type, capitalised as stlkit's classes ("Car", "Truck")
    length: np.ndarray  # (N,) [m]
    width: np.ndarray  # (N,) [m]
    start: np.ndarray  # (N,) int64 first time step
    offsets: np.ndarray  # (N + 1,) int64
    xy: np.ndarray  # (R, 2) [m] centre
    orientation: np.ndarray  # (R,) [rad]
    velocity: np.ndarray  # (R, 2) [m/s] global x, y
    acceleration: np.ndarray  # (R, 2) [m/s²] global x, y

    @property
    def time_step(self) -> np.ndarray:
        """(R,) time step of every row."""
        count = np.diff(self.offsets)
        k = np.repeat(np.arange(len(self.ids)), count)
        return self.start[k] + np.arange(len(k)) - self.offsets[k]


def _size(obstacle, file: str) -> tuple[float, float]:
    """Length and width [m] of an obstacle's shape: a rectangle's own, else its bounding rectangle."""
    shape = obstacle.obstacle_shape
    name = type(shape).__name__
    if "Rect" in name and hasattr(shape, "length"):
        return float(shape.length), float(shape.width)
    if hasattr(shape, "radius"):
        size = (2.0 * float(shape.radius),) * 2
    elif hasattr(shape, "vertices"):
        v = np.asarray(shape.vertices, dtype=float)
        size = tuple(np.ptp(v, axis=0))
    elif hasattr(shape, "length") and hasattr(shape, "width"):
        size = (float(shape.length), float(shape.width))
    else:
        raise DataError(f"obstacle {obstacle.obstacle_id}: a {name} has no size stlkit can use; expected a "
                        "rectangle, circle or polygon", file=file)
    warnings.warn(f"{file}: obstacle {obstacle.obstacle_id}: its {name} is replaced by its bounding rectangle "
                  f"{size[0]:.2f} m × {size[1]:.2f} m", stacklevel=3)
    return float(size[0]), float(size[1])


def _class(obstacle) -> str:
    value = str(getattr(obstacle.obstacle_type, "value", obstacle.obstacle_type))
    return value[:1].upper() + value[1:]


def _states(obstacle, steps: int, file: str) -> list:
    """The states of an obstacle: its initial state and its trajectory; a static obstacle's initial
    state repeated over the scenario's `steps` time steps."""
    oid = obstacle.obstacle_id
    if obstacle.initial_state is None:
        raise DataError(f"obstacle {oid}: expected an <initialState>", file=file)
    if not hasattr(obstacle, "prediction"):  # static: standing still from time step 0
        return [obstacle.initial_state] * steps
    trajectory = getattr(obstacle.prediction, "trajectory", None)
    if trajectory is None:
        raise DataError(f"dynamic obstacle {oid}: expected a <trajectory> of states, found "
                        f"{'none' if obstacle.prediction is None else 'only occupancies'}", file=file)
    return [obstacle.initial_state] + list(trajectory.state_list)


def _number(state, name: str, oid: int, file: str) -> float:
    value = getattr(state, name, None)
    if value is None:
        return np.nan
    if not isinstance(value, (int, float, np.floating, np.integer)):
        raise DataError(f"obstacle {oid}, time step {state.time_step}: {name} is {type(value).__name__}; expected an "
                        "exact number (intervals are not supported)", file=file)
    return float(value)


def _position(state, oid: int, file: str) -> tuple[float, float]:
    p = getattr(state, "position", None)
    try:
        x, y = np.asarray(p, dtype=float).reshape(2)
    except (TypeError, ValueError):
        raise DataError(f"obstacle {oid}, time step {getattr(state, 'time_step', '?')}: expected an exact <position> "
                        f"point, got {type(p).__name__}", file=file) from None
    return float(x), float(y)


def obstacle_rows(obstacles, steps: int, dt: float, file: str, extra: dict[int, dict[str, float]]) -> Rows:
    """The rows of every obstacle (dynamic and static), sorted by id. `extra` holds, per obstacle id,
    the initial state's velocity_y and acceleration_y, which commonroad-io does not read."""
    obstacles = sorted(obstacles, key=lambda o: int(o.obstacle_id))
    names = ("orientation", "velocity", "velocity_y", "acceleration", "acceleration_y")
    ids, classes, length, width, start, count, cols = [], [], [], [], [], [], []
    for ob in obstacles:  # commonroad-io's objects, one by one; one array per obstacle
        oid = int(ob.obstacle_id)
        states = _states(ob, steps, file)
        static = not hasattr(ob, "prediction")
        t = np.arange(steps) if static else np.array([int(s.time_step) for s in states])
        if len(t) > 1 and np.any(np.diff(t) != 1):
            k = int(np.flatnonzero(np.diff(t) != 1)[0])
            raise DataError(f"obstacle {oid}, time step {t[k + 1]}: follows time step {t[k]}; expected consecutive "
                            "time steps", file=file)
        block = np.array([[*_position(s, oid, file), *(_number(s, n, oid, file) for n in names)] for s in states])
        for j, name in ((4, "velocity_y"), (6, "acceleration_y")):
            if oid in extra and name in extra[oid]:
                block[0, j] = extra[oid][name]
        if np.isnan(block[:, 2]).any():
            bad = int(np.flatnonzero(np.isnan(block[:, 2]))[0])
            raise DataError(f"obstacle {oid}, time step {t[bad]}: expected an <orientation>", file=file)
        ids.append(oid)
        classes.append(_class(ob))
        size = _size(ob, file)
        length.append(size[0])
        width.append(size[1])
        start.append(int(t[0]))
        count.append(len(t))
        cols.append(block)
    block = np.vstack(cols) if cols else np.zeros((0, 7))
    offsets = np.r_[0, np.cumsum(count)].astype(np.int64)
    theta = block[:, 2]
    c, s = np.cos(theta), np.sin(theta)

    def along(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:  # vehicle frame -> global, (R, 2)
        lat = np.nan_to_num(lat)
        return np.c_[lon * c - lat * s, lon * s + lat * c]

    velocity = along(block[:, 3], block[:, 4])
    missing = np.isnan(block[:, 3])
    if missing.any():  # from the positions
        velocity[missing] = rates(block[:, :2], offsets, dt)[missing]
    acceleration = along(block[:, 5], block[:, 6])
    missing = np.isnan(block[:, 5])
    if missing.any():  # from the velocities
        acceleration[missing] = rates(velocity, offsets, dt)[missing]
    return Rows(np.asarray(ids, dtype=np.int64), np.asarray(classes, dtype=object), np.asarray(length, float),
                np.asarray(width, float), np.asarray(start, dtype=np.int64), offsets, block[:, :2], theta,
                velocity, acceleration)


def rates(values: np.ndarray, offsets: np.ndarray, dt: float) -> np.ndarray:
    """Time derivative (R, C) of per-row values (R, C) by differences within each vehicle's rows:
    central inside, one-sided at a vehicle's first and last row, 0 for a vehicle of one row."""
    values = np.asarray(values, dtype=float)
    R = len(values)
    out = np.zeros_like(values)
    if R < 2:
        return out
    first = np.zeros(R, dtype=bool)
    first[offsets[:-1][offsets[:-1] < R]] = True
    last = np.zeros(R, dtype=bool)
    last[offsets[1:][offsets[1:] > 0] - 1] = True
    i = np.arange(R)
    lo = np.where(first, i, i - 1)
    hi = np.where(last, i, i + 1)
    span = (hi - lo)[:, None] * dt
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(span > 0, (values[np.clip(hi, 0, R - 1)] - values[np.clip(lo, 0, R - 1)]) / span, 0.0)
    return out
