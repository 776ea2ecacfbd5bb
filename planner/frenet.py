"""Polynomial motion primitives in the Frenet frame, for whole batches at once.

Longitudinal motion keeps a velocity: a quartic s(t) from the start state (s, ṡ, s̈) to a target
speed with zero acceleration at the end time T. Lateral motion is a quintic d(t) from (d, ḋ, d̈)
to a target offset with zero lateral speed and acceleration at T. Both minimise the integrated
squared jerk for their boundary conditions (Werling et al. 2010), which is why the lattice uses
them: every sample of the fan is already the most comfortable way to reach its end state.

After T a primitive is continued along its tangent: the longitudinal one at the constant target
speed, the lateral one at the constant target offset (its tangent is flat because ḋ(T) = 0). The
boundary conditions make this extension continuous up to the second derivative.

Coefficients are stored lowest power first, shape (..., P) with P = 5 (quartic) or 6 (quintic).
"""

from __future__ import annotations

import numpy as np


def quartic_velocity_keeping(s0, v0, a0, v_target, T) -> np.ndarray:
    """Coefficients (..., 5) of s(t) with s(0)=s0, ṡ(0)=v0, s̈(0)=a0, ṡ(T)=v_target, s̈(T)=0.

    All arguments broadcast against each other: s0 [m], v0 [m/s], a0 [m/s²], v_target [m/s],
    T [s] > 0.
    """
    s0, v0, a0, v_target, T = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (s0, v0, a0, v_target, T)))
    # Two linear conditions on (c3, c4):  3T² c3 + 4T³ c4 = Δv,  6T c3 + 12T² c4 = -a0
    dv = v_target - v0 - a0 * T
    c3 = dv / T**2 + a0 / (3.0 * T)
    c4 = (-a0 - 6.0 * T * c3) / (12.0 * T**2)
    return np.stack([s0, v0, 0.5 * a0, c3, c4], axis=-1)


def quintic(d0, dv0, da0, d_target, T) -> np.ndarray:
    """Coefficients (..., 6) of d(t) with d(0)=d0, ḋ(0)=dv0, d̈(0)=da0, d(T)=d_target, ḋ(T)=d̈(T)=0.

    All arguments broadcast against each other: d0 [m], dv0 [m/s], da0 [m/s²], d_target [m],
    T [s] > 0.
    """
    d0, dv0, da0, d_target, T = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (d0, dv0, da0, d_target, T)))
    # What the first three coefficients leave to do at T, in position, speed and acceleration.
    h = d_target - d0 - dv0 * T - 0.5 * da0 * T**2
    g = -dv0 - da0 * T
    k = -da0
    c3 = (10.0 * h - 4.0 * g * T + 0.5 * k * T**2) / T**3
    c4 = (-15.0 * h + 7.0 * g * T - k * T**2) / T**4
    c5 = (6.0 * h - 3.0 * g * T + 0.5 * k * T**2) / T**5
    return np.stack([d0, dv0, 0.5 * da0, c3, c4, c5], axis=-1)


def _derivative(coeffs: np.ndarray) -> np.ndarray:
    """Coefficients of the derivative, one power fewer."""
    return coeffs[..., 1:] * np.arange(1, coeffs.shape[-1], dtype=float)


def _horner(coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Polynomials (N, P) at times (N, K) or (K,) → (N, K)."""
    out = np.broadcast_to(coeffs[:, -1:], (coeffs.shape[0], np.shape(t)[-1])).copy()
    for p in range(coeffs.shape[-1] - 2, -1, -1):
        out *= t
        out += coeffs[:, p : p + 1]
    return out


def evaluate(coeffs: np.ndarray, T: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Value and first three derivatives of polynomials over a time grid, extended after T.

    coeffs (N, P); T (N,) end times [s]; t (K,) time grid [s] starting at 0.
    Returns (4, N, K): value, first, second and third derivative. For t > T the value follows the
    tangent at T (value(T) + first(T)·(t - T)), the first derivative stays at first(T) and the
    second and third are zero.
    """
    coeffs = np.atleast_2d(np.asarray(coeffs, dtype=float))
    T = np.asarray(T, dtype=float).reshape(-1, 1)  # (N, 1)
    t = np.asarray(t, dtype=float)
    tc = np.minimum(t, T)  # (N, K) time clamped to the polynomial's own span
    d1 = _derivative(coeffs)
    d2 = _derivative(d1)
    d3 = _derivative(d2)
    out = np.empty((4, coeffs.shape[0], t.shape[-1]))
    out[0] = _horner(coeffs, tc)
    out[1] = _horner(d1, tc)
    out[2] = _horner(d2, tc)
    out[3] = _horner(d3, tc)
    after = t > T  # (N, K)
    out[0] += out[1] * (t - tc)  # tangent continuation; zero where t <= T
    out[2][after] = 0.0
    out[3][after] = 0.0
    return out
