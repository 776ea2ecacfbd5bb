"""Sliding-window operators over the last (time) axis, in O(T) whatever the window width.

All functions take arrays of shape (..., T) without NaN and window bounds in samples, and look
into the future: sample t sees [t + lo, t + hi]. Past windows are the same operators on the
time-reversed array. Samples past the end of the trace are padded with the operator's identity
(+inf for min, -inf for max), so a window that runs off the end is judged only on what was
observed, and an empty window gives the identity.
"""

from __future__ import annotations

import numpy as np

__all__ = ["shift", "window_reduce", "future_min", "future_max", "past", "until", "since", "window_count"]


def shift(a: np.ndarray, k: int, fill: float) -> np.ndarray:
    """out[..., t] = a[..., t + k], and `fill` where t + k falls outside [0, T-1]; k may be negative."""
    T = a.shape[-1]
    out = np.full(a.shape, fill, dtype=a.dtype)
    if abs(k) < T:
        if k >= 0:
            out[..., : T - k] = a[..., k:]
        else:
            out[..., -k:] = a[..., : T + k]
    return out


def _block_reduce(a: np.ndarray, w: int, ufunc: np.ufunc, identity: float) -> np.ndarray:
    """out[..., t] = ufunc over a[..., t : t + w] (van Herk / Gil-Werman).

    The padded trace is cut into blocks of w samples; a window of w samples starting at t spans
    the suffix of t's block and the prefix of the next one, so it is one `ufunc` of a suffix scan
    and a prefix scan, each computed with `ufunc.accumulate` over the blocks.
    """
    T = a.shape[-1]
    blocks = -(-(T + w - 1) // w)  # the last window ends at sample T + w - 2
    padded = np.full(a.shape[:-1] + (blocks * w,), identity, dtype=a.dtype)
    padded[..., :T] = a
    shaped = padded.reshape(a.shape[:-1] + (blocks, w))
    prefix = ufunc.accumulate(shaped, axis=-1).reshape(padded.shape)
    suffix = ufunc.accumulate(shaped[..., ::-1], axis=-1)[..., ::-1].reshape(padded.shape)
    return ufunc(suffix[..., :T], prefix[..., w - 1 : w - 1 + T])


def window_reduce(a: np.ndarray, lo: int, hi: int | None, ufunc: np.ufunc, identity: float) -> np.ndarray:
    """out[..., t] = ufunc over a[..., t+lo : t+hi+1] clipped to the trace; hi None means to the end."""
    T = a.shape[-1]
    if T == 0:
        return a.copy()
    w = None if hi is None else hi - lo + 1
    if w is None or w >= T:  # the window reaches the end of the trace: a reverse cumulative scan
        reduced = ufunc.accumulate(a[..., ::-1], axis=-1)[..., ::-1]
    elif w == 1:
        reduced = a
    else:
        reduced = _block_reduce(a, w, ufunc, identity)
    return shift(reduced, lo, identity)


def future_min(a: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    return window_reduce(a, lo, hi, np.minimum, np.inf)


def future_max(a: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    return window_reduce(a, lo, hi, np.maximum, -np.inf)


def past(op, a: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    """A past window [t - hi, t - lo] as the future window of the time-reversed trace."""
    return op(a[..., ::-1], lo, hi)[..., ::-1]


# --------------------------------------------------------------------------- until
#
# The robustness of `phi U[0, w] psi` over the window [t, t + w] is a fold of the pairs
# e_k = (psi_k, phi_k) with the associative combination
#     (u1, m1) . (u2, m2) = (max(u1, min(m1, u2)), min(m1, m2)),
# where u is the until value of a segment and m the minimum of phi over it. Its identity is
# (-inf, +inf). Because it is associative, the van Herk block scheme applies; because it is also
# idempotent (A . A = A), a window aligned with a block may count that block twice.


def _combine(u1, m1, u2, m2):
    return np.maximum(u1, np.minimum(m1, u2)), np.minimum(m1, m2)


def _until_blocks(phi: np.ndarray, psi: np.ndarray, w: int) -> np.ndarray:
    """u[..., t] = max over k in [t, t+w-1] of min(psi[k], min phi[t .. k-1]), identity-padded."""
    T = phi.shape[-1]
    blocks = -(-(T + w - 1) // w)  # the last window ends at sample T + w - 2
    shape = phi.shape[:-1] + (blocks, w)
    pphi = np.full(phi.shape[:-1] + (blocks * w,), np.inf)
    ppsi = np.full(pphi.shape, -np.inf)
    pphi[..., :T], ppsi[..., :T] = phi, psi
    bphi, bpsi = pphi.reshape(shape), ppsi.reshape(shape)

    # Prefix of each block, forward: both parts are cumulative scans.
    m_pre = np.minimum.accumulate(bphi, axis=-1)
    m_before = np.concatenate([np.full(shape[:-1] + (1,), np.inf), m_pre[..., :-1]], axis=-1)
    u_pre = np.maximum.accumulate(np.minimum(bpsi, m_before), axis=-1)

    # Suffix of each block, backward: u_k = max(psi_k, min(phi_k, u_{k+1})) is a recurrence with no
    # cumulative-scan form, so it steps through the w positions of a block, all blocks at once.
    u_suf = np.empty(shape)
    u_suf[..., w - 1] = bpsi[..., w - 1]
    for k in range(w - 2, -1, -1):
        u_suf[..., k] = np.maximum(bpsi[..., k], np.minimum(bphi[..., k], u_suf[..., k + 1]))
    m_suf = np.minimum.accumulate(bphi[..., ::-1], axis=-1)[..., ::-1]

    flat = pphi.shape
    u_s, m_s = u_suf.reshape(flat)[..., :T], m_suf.reshape(flat)[..., :T]
    u_p = u_pre.reshape(flat)[..., w - 1 : w - 1 + T]
    return np.maximum(u_s, np.minimum(m_s, u_p))


def _until_suffix(phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """u[..., t] = max over k >= t of min(psi[k], min phi[t .. k-1]): a doubling scan, log2(T) steps."""
    T = phi.shape[-1]
    u, m = psi.copy(), phi.copy()
    d = 1
    while d < T:
        u, m = _combine(u, m, shift(u, d, -np.inf), shift(m, d, np.inf))
        d *= 2
    return u


def until(phi: np.ndarray, psi: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    """Robustness of `phi U[lo, hi] psi` (samples): max over t' in [t+lo, t+hi] of
    min(psi[t'], min phi[t .. t'-1]); the inner min over an empty range is +inf."""
    T = phi.shape[-1]
    phi, psi = np.broadcast_arrays(phi, psi)
    if T == 0:
        return np.array(phi, dtype=float)
    if hi is None or hi - lo + 1 > T:
        tail = _until_suffix(phi, psi)
    else:
        tail = _until_blocks(phi, psi, hi - lo + 1)
    out = shift(tail, lo, -np.inf)
    if lo > 0:  # phi must hold on [t, t+lo-1] before the window opens
        out = np.minimum(out, future_min(phi, 0, lo - 1))
    return out


def since(phi: np.ndarray, psi: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    """Robustness of `phi S[lo, hi] psi`: until on the time-reversed trace."""
    phi, psi = np.broadcast_arrays(phi, psi)
    return until(phi[..., ::-1], psi[..., ::-1], lo, hi)[..., ::-1]


def window_count(valid: np.ndarray, lo: int, hi: int | None) -> np.ndarray:
    """Number of True samples of `valid` in the future window [t+lo, t+hi], clipped; O(T)."""
    T = valid.shape[-1]
    c = np.concatenate([np.zeros(valid.shape[:-1] + (1,), dtype=np.int64),
                        np.cumsum(valid, axis=-1, dtype=np.int64)], axis=-1)
    t = np.arange(T)
    start = np.minimum(t + lo, T)
    stop = np.minimum(T, T if hi is None else t + hi + 1)
    return np.take(c, np.maximum(stop, start), axis=-1) - np.take(c, start, axis=-1)
