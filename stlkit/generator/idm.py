"""Car following by the Intelligent Driver Model (Treiber, Hennecke and Helbing, 2000).

    a = a_max · [1 − (v / v0)^δ − (s* / s)²],   s* = s0 + max(0, v·T + v·Δv / (2·√(a_max·b)))

The IDM is collision free as long as its deceleration is not limited; real brakes are, so the
result is clipped at B_MAX. Lane changes and the insertion of vehicles keep gaps large enough
that the IDM never asks for more than B_MAX in a state that could lead to a collision.
"""

from __future__ import annotations

import numpy as np

DELTA = 4.0  # acceleration exponent δ
B_MAX = 9.0  # [m/s²] physical braking limit
MIN_GAP = 0.01  # [m] guards the division; gaps are kept far above it


def acceleration(v: np.ndarray, v0: np.ndarray, T: np.ndarray, s0: np.ndarray, a_max: np.ndarray,
                 b: np.ndarray, gap: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """IDM acceleration [m/s²], shape (n,).

    v, v0 [m/s] speed and desired speed; T [s] desired time gap; s0 [m] jam distance; a_max, b
    [m/s²] maximum acceleration and comfortable deceleration; gap [m] bumper-to-bumper distance to
    the leader (inf on a free road); dv = v − v_leader [m/s] (0 on a free road). All shape (n,).
    """
    s_star = s0 + np.maximum(v * T + v * dv / (2.0 * np.sqrt(a_max * b)), 0.0)
    interaction = (s_star / np.maximum(gap, MIN_GAP)) ** 2
    return np.maximum(a_max * (1.0 - (v / v0) ** DELTA - interaction), -B_MAX)
