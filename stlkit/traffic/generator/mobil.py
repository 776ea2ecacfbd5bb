"""Lane-change decisions by MOBIL (Kesting, Treiber and Helbing, 2007), European variant.

A driver c changes lanes when it gains more acceleration than it costs the others, weighted by
its politeness p, plus a keep-right bias:

    ã_c − a_c + p·[(ã_n − a_n) + (ã_o − a_o)] ± Δa_bias > Δa_th      (+ to the right, − to the left)

where n is the new follower in the target lane and o the old follower, a the accelerations now
and ã after the change. The safety criterion keeps the change from forcing anyone to brake harder
than b_safe and adds kinematic gap checks, so that the IDM never has to brake beyond its limit.
The European rule "do not pass on the right" is not part of the decision but of the acceleration
a driver may use in a lane (see `simulate`).
"""

from __future__ import annotations

import numpy as np

B_KIN = 4.0  # [m/s²] deceleration that must suffice to match the speed of a slower vehicle ahead


def incentive(a_c: np.ndarray, a_c_new: np.ndarray, a_n: np.ndarray, a_n_new: np.ndarray,
              a_o: np.ndarray, a_o_new: np.ndarray, politeness: np.ndarray, bias: np.ndarray,
              to_right: bool) -> np.ndarray:
    """MOBIL incentive [m/s²] of each candidate, shape (n,); change when it exceeds Δa_th.

    Accelerations of absent followers are given as 0 (a change does not affect them).
    """
    gain = a_c_new - a_c + politeness * ((a_n_new - a_n) + (a_o_new - a_o))
    return gain + (bias if to_right else -bias)


def safe(gap_front: np.ndarray, gap_back: np.ndarray, v_c: np.ndarray, v_lead: np.ndarray,
         v_follow: np.ndarray, a_c_new: np.ndarray, a_n_new: np.ndarray, b_safe: np.ndarray,
         s_min: np.ndarray, time_gap: np.ndarray) -> np.ndarray:
    """Whether a change into the target lane is safe, shape (n,).

    gap_front, gap_back [m] to the new leader and from the new follower (inf when absent);
    v_lead, v_follow [m/s] their speeds (inf and 0 when absent); b_safe [m/s²] the most braking
    the change may ask of the changer and the new follower; s_min [m] and time_gap [s] the smallest
    gap accepted behind the changer (s_min + time_gap · v_follow), plus the distance the follower
    needs to match the changer's speed at B_KIN when it is faster (and likewise in front).
    """
    closing_back = np.maximum(v_follow - v_c, 0.0) ** 2 / (2.0 * B_KIN)
    closing_front = np.maximum(v_c - v_lead, 0.0) ** 2 / (2.0 * B_KIN)
    back_ok = gap_back >= s_min + time_gap * v_follow + closing_back
    front_ok = gap_front >= s_min + closing_front
    return back_ok & front_ok & (a_c_new >= -b_safe) & (a_n_new >= -b_safe)
