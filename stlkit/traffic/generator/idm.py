"""Car following by the Intelligent Driver Model with the constant-acceleration heuristic.

The IDM (Treiber, Hennecke and Helbing, 2000)

    a_IDM = a_max · [1 − (v / v0)^δ − (s* / s)²],   s* = s0 + max(0, v·T + v·Δv / (2·√(a_max·b)))

overreacts when a vehicle cuts in closely: s* / s explodes and it brakes at its limit although the
new leader is faster and nothing is dangerous. The "enhanced IDM" of Kesting, Treiber and Helbing
(2010) blends it with the constant-acceleration heuristic (CAH), the acceleration that just avoids
a collision if the leader keeps its acceleration, so that such a driver brakes about b instead:

    a = a_IDM                                               if a_IDM ≥ a_CAH
    a = (1 − c)·a_IDM + c·[a_CAH + b·tanh((a_IDM − a_CAH) / b)]   otherwise (coolness c)

The result is at most the free-road acceleration a_max·[1 − (v/v0)^δ], so that nobody exceeds v0
(the CAH of a far or accelerating leader would allow more), and at least −B_MAX, the physical
limit. Lane changes and the insertion of vehicles keep gaps large enough that this never has to
brake beyond B_MAX to avoid a collision.
"""

from __future__ import annotations

import numpy as np

DELTA = 4.0  # acceleration exponent δ
COOLNESS = 0.99  # c, weight of the CAH when the IDM brakes harder than the CAH would
B_MAX = 9.0  # [m/s²] physical braking limit
MIN_GAP = 0.01  # [m] guards the divisions; gaps are kept far above it


def acceleration(v: np.ndarray, v0: np.ndarray, T: np.ndarray, s0: np.ndarray, a_max: np.ndarray,
                 b: np.ndarray, gap: np.ndarray, dv: np.ndarray, a_lead: np.ndarray) -> np.ndarray:
    """Acceleration [m/s²] of followers behind their leaders, shape (n,) (or any common shape).

    v, v0 [m/s] speed and desired speed; T [s] desired time gap; s0 [m] jam distance; a_max, b
    [m/s²] maximum acceleration and comfortable deceleration; gap [m] bumper-to-bumper distance to
    the leader; dv = v − v_leader [m/s]; a_lead [m/s²] the leader's acceleration. On a free road
    pass gap = inf, dv = 0 and a_lead = a_max.
    """
    s = np.maximum(gap, MIN_GAP)
    s_star = s0 + np.maximum(v * T + v * dv / (2.0 * np.sqrt(a_max * b)), 0.0)
    a_free = a_max * (1.0 - (v / v0) ** DELTA)
    a_idm = a_free - a_max * (s_star / s) ** 2
    a_cah = _constant_acceleration_heuristic(v, s, dv, np.minimum(a_lead, a_max))
    cool = (1.0 - COOLNESS) * a_idm + COOLNESS * (a_cah + b * np.tanh((a_idm - a_cah) / b))
    # Following an accelerating leader never drives anyone faster than the free road would.
    return np.minimum(np.maximum(np.where(a_idm >= a_cah, a_idm, cool), -B_MAX), a_free)  # np.clip, fewer calls


def _constant_acceleration_heuristic(v: np.ndarray, s: np.ndarray, dv: np.ndarray, a_l: np.ndarray) -> np.ndarray:
    """The CAH [m/s²]: the braking that just avoids a collision if the leader keeps accelerating
    at a_l [m/s²], assuming the leader's speed v − dv stays ≥ 0."""
    v_l = v - dv
    stops_first = v_l * dv <= -2.0 * s * a_l  # the leader would stop before the gap closes
    denominator = v_l**2 - 2.0 * s * a_l
    # A leader that stands and does not accelerate is the limit a_l -> 0 of v² a_l / (-2 s a_l):
    # braking to a stop within the gap, -v² / 2s (0/0 otherwise, which read as "no need to brake").
    a_stop = np.where(denominator > 1e-9, v**2 * a_l / np.maximum(denominator, 1e-9), -(v**2) / (2.0 * s))
    a_run = a_l - np.maximum(dv, 0.0) ** 2 / (2.0 * s)
    return np.where(stops_first, a_stop, a_run)
