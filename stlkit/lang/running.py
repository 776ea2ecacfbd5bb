"""Running values of unbounded past operators, for evaluating a trace one newest frame at a time.

An online monitor evaluates a rule every frame on a window of the last K frames, which holds
every sample a bounded operator reads. `O[a, inf] φ` and `H[a, inf] φ` read every sample since
the first, so no window holds them; instead this keeps, per such node, the max (or min) of φ's
values so far: O(1) in the length of the history. φ's value at the newest frame is exact (the
window holds φ's own reach, and φ looks no further ahead than the newest frame), so each frame
adds it to the running value, `a` frames late for a window that ends `a` samples back. The
node's values at the window's earlier frames, which operators above it may read, are the
running values of those frames, kept in a ring of K. `φ S[a, inf] ψ` keeps the recurrence
u[t] = max(ψ[t], min(φ[t], u[t − 1])) the same way.

Vehicle axes are slots that keep their vehicle while it is in the window (the monitor's ring
buffers). A slot given to a new vehicle starts afresh along every axis it indexes; an axis of
length 1 is one the node does not depend on, so the monitor keeps at least two slots.

The values equal the offline evaluator's (`stlkit.lang.compile`): NaN samples are skipped, a
window with samples but none observed is NaN, an empty window (the first `a` frames) the
operator's identity.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Running"]


class Running:
    """The state of one rule's unbounded past windows over the frames of one ego.

    `begin(frame, slots, fresh)` before each evaluation: the frame's number (0 for the first),
    the number of vehicle slots, and the slots given to a new vehicle at this frame.
    """

    def __init__(self, window: int) -> None:
        self.window = int(window)  # K: frames of the node's values kept for the operators above it
        self.frame, self.slots, self.fresh = -1, 0, np.zeros(0, dtype=np.int64)
        self._nodes: dict[object, _Node] = {}

    def begin(self, frame: int, slots: int, fresh: np.ndarray) -> None:
        self.frame, self.slots, self.fresh = int(frame), int(slots), np.asarray(fresh, dtype=np.int64)

    def window_values(self, key: object, now: np.ndarray, lo: int, is_min: bool) -> np.ndarray:
        """The node's values (..., T) at the T frames of the window ending at this frame, from its
        operand's values `now` (..., T) over the same window; called once per frame and node."""
        newest = now[..., -1]  # (...) the operand at this frame
        node = self._nodes.get(key)
        if node is None:
            node = self._nodes[key] = _Node(newest.shape, lo, self.window, is_min)
        node.fit(newest.shape, self.slots, self.fresh)
        return node.step(newest, self.frame, now.shape[-1])

    def since_values(self, key: object, phi: np.ndarray, psi: np.ndarray, lo: int) -> np.ndarray:
        """`phi S[lo, inf] psi` (..., T) at the window's frames, from its operands over the window."""
        phi, psi = np.broadcast_arrays(phi, psi)
        node = self._nodes.get(key)
        if node is None:
            node = self._nodes[key] = _Since(phi.shape[:-1], lo, self.window)
        node.fit(phi.shape[:-1], self.slots, self.fresh)
        return node.step(phi[..., -1], psi[..., -1], self.frame, phi.shape[-1])


class _Node:
    """One unbounded past window: the operand's last lo + 1 values, the running max or min of
    those that left the lag, and the node's values at the last K frames."""

    def __init__(self, shape: tuple[int, ...], lo: int, K: int, is_min: bool) -> None:
        self.lo, self.K, self.is_min = lo, K, is_min
        self.identity = np.inf if is_min else -np.inf
        self.acc = np.full(shape, np.nan)  # running value; NaN: no observed sample yet
        self.lag = np.full((lo + 1,) + shape, np.nan)  # the operand at frames f - lo .. f
        self.out = np.full((K,) + shape, np.nan)  # the node at frames f - K + 1 .. f
        self.out_frames = np.full(K, -1, dtype=np.int64)

    def fit(self, shape: tuple[int, ...], slots: int, fresh: np.ndarray) -> None:
        """Grow the state along the axes that gained slots; start fresh slots afresh."""
        if shape != self.acc.shape:
            grown = tuple(max(a, b) for a, b in zip(self.acc.shape, shape))
            self.acc = _padded(self.acc, grown)
            self.lag = _padded(self.lag, (self.lag.shape[0],) + grown)
            self.out = _padded(self.out, (self.out.shape[0],) + grown)
        if not len(fresh):
            return
        for axis, n in enumerate(self.acc.shape):  # a loop over the node's vehicle axes
            if n > 1 and n == slots:
                at = (slice(None),) * axis + (fresh,)
                self.acc[at] = np.nan
                self.lag[(slice(None),) + at] = np.nan
                self.out[(slice(None),) + at] = self._empty_or_unseen(axis, fresh)

    def _empty_or_unseen(self, axis: int, fresh: np.ndarray) -> np.ndarray:
        """What the node was at the kept frames for a vehicle that was not there: the identity
        where the window was empty, NaN where it held samples."""
        shape = list(self.out.shape)
        shape[axis + 1] = len(fresh)
        empty = (self.out_frames < self.lo).reshape((-1,) + (1,) * (len(shape) - 1))
        return np.broadcast_to(np.where(empty, self.identity, np.nan), shape)

    def step(self, newest: np.ndarray, frame: int, T: int) -> np.ndarray:
        newest = np.broadcast_to(newest, self.acc.shape)
        self.lag = np.concatenate([self.lag[1:], newest[None]])
        if frame >= self.lo:  # the operand lo frames ago enters the window
            combine = np.fmin if self.is_min else np.fmax  # skip NaN (not observed)
            self.acc = combine(self.acc, self.lag[0])
            value = self.acc
        else:
            value = np.full(self.acc.shape, self.identity)  # the window [.., f - lo] is empty
        self.out = np.concatenate([self.out[1:], value[None]])
        self.out_frames = np.append(self.out_frames[1:], frame)
        return np.moveaxis(self.out[self.K - T:], 0, -1)  # (..., T), oldest first


def _padded(a: np.ndarray, shape: tuple[int, ...], fill=np.nan) -> np.ndarray:
    """a inside an array of the given (larger or equal) shape, `fill` elsewhere."""
    out = np.full(shape, fill, dtype=a.dtype)
    out[tuple(slice(0, n) for n in a.shape)] = a
    return out


class _Since(_Node):
    """One unbounded since, `phi S[lo, inf] psi`: at frame t the best over t' <= t - lo of
    min(psi[t'], phi over (t', t]), by the recurrence u[s] = max(psi[s], min(phi[s], u[s - 1]))
    run lo frames late, then min'ed with phi over the last lo frames. An unobserved phi counts
    as met and an unobserved psi as not, and the value is NaN while psi has never been observed
    in the window, as offline (`stlkit.lang.compile._until`)."""

    def __init__(self, shape: tuple[int, ...], lo: int, K: int) -> None:
        super().__init__(shape, lo, K, is_min=False)
        self.identity = -np.inf  # an empty window: no psi to have held
        self.acc = np.full(shape, -np.inf)  # u at frame f - lo
        self.seen = np.zeros(shape, dtype=bool)  # psi observed at some frame <= f - lo
        self.lag_phi = np.full((lo + 1,) + shape, np.inf)  # phi at frames f - lo .. f (NaN as met)

    def fit(self, shape: tuple[int, ...], slots: int, fresh: np.ndarray) -> None:
        if shape != self.acc.shape:
            grown = tuple(max(a, b) for a, b in zip(self.acc.shape, shape))
            self.acc = _padded(self.acc, grown, -np.inf)
            self.seen = _padded(self.seen, grown, False)
            self.lag = _padded(self.lag, (self.lag.shape[0],) + grown)
            self.lag_phi = _padded(self.lag_phi, (self.lag_phi.shape[0],) + grown, np.inf)
            self.out = _padded(self.out, (self.out.shape[0],) + grown)
        if not len(fresh):
            return
        for axis, n in enumerate(self.acc.shape):  # a loop over the node's vehicle axes
            if n > 1 and n == slots:
                at = (slice(None),) * axis + (fresh,)
                self.acc[at], self.seen[at] = -np.inf, False
                self.lag[(slice(None),) + at] = np.nan
                self.lag_phi[(slice(None),) + at] = np.inf
                self.out[(slice(None),) + at] = self._empty_or_unseen(axis, fresh)

    def step(self, phi: np.ndarray, psi: np.ndarray, frame: int, T: int) -> np.ndarray:
        phi = np.where(np.isnan(phi), np.inf, np.broadcast_to(phi, self.acc.shape))
        self.lag = np.concatenate([self.lag[1:], np.broadcast_to(psi, self.acc.shape)[None]])
        self.lag_phi = np.concatenate([self.lag_phi[1:], phi[None]])
        if frame >= self.lo:  # psi and phi lo frames ago take their part in the recurrence
            psi_then = self.lag[0]
            self.seen = self.seen | ~np.isnan(psi_then)
            u = np.maximum(np.where(np.isnan(psi_then), -np.inf, psi_then), np.minimum(self.lag_phi[0], self.acc))
            self.acc = np.asarray(u)
            value = np.minimum(u, self.lag_phi[1:].min(axis=0)) if self.lo else u
            value = np.where(self.seen, value, np.nan)
        else:
            value = np.full(self.acc.shape, self.identity)
        self.out = np.concatenate([self.out[1:], value[None]])
        self.out_frames = np.append(self.out_frames[1:], frame)
        return np.moveaxis(self.out[self.K - T:], 0, -1)
