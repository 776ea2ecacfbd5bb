"""Lateral motion of a lane change: a quintic from rest in one lane to rest in the other.

The quintic s(u) = 10u³ − 15u⁴ + 6u⁵ has zero slope and curvature at both ends, so lateral
velocity and acceleration are continuous when a lane change starts and ends, and the lateral
position, velocity and acceleration of every frame are evaluated exactly rather than differenced.
"""

from __future__ import annotations

import numpy as np


def profile(t: np.ndarray, t0: np.ndarray, duration: np.ndarray, y0: np.ndarray,
            y1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lateral position [m], velocity [m/s] and acceleration [m/s²] at times t [s], shape (r,).

    A lane change starts at t0 [s] in y0 [m] and ends `duration` [s] later in y1 [m]; before t0
    the vehicle is at y0 (never used: a vehicle's rows start at or after its lane change starts),
    after it at y1. t0 = −inf means "no lane change yet": the vehicle stays at y1 (= y0).
    """
    u = np.clip((t - t0) / duration, 0.0, 1.0)
    dy = y1 - y0
    y = y0 + dy * u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    vy = dy * 30.0 * u**2 * (1.0 - u) ** 2 / duration
    ay = dy * 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / duration**2
    return y, vy, ay
