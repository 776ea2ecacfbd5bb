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
buffers). Slot `VACANT` never holds a vehicle: its state is what the node has kept for a vehicle
that has not been seen yet, whose signals are unobserved while the others' are not (in `φ S ψ`
of the ego's ψ and a vehicle's φ, ψ's past still counts for a vehicle that has just appeared, as
it does offline). A slot given to a new vehicle takes that state along every axis it indexes;
an axis of length 1 is one the node does not depend on, so the monitor keeps at least two slots.

The values equal the offline evaluator's (`stlkit.lang.compile`): NaN samples are skipped, a
window with samples but none observed is NaN, an empty window (the first `a` frames) the
operator's identity.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Running", "VACANT"]

VACANT = 0  # the vehicle slot that never holds a vehicle


class Running:
    """The state of one rule's unbounded past windows over the frames of one ego.

    `begin(frame, slots, fresh)` before each evaluation: the frame's number (0 for the first),
    the number of vehicle slots, and the slots given to a new vehicle at this frame.
    """

    def __init__(self, window: int) -> None:
        self.window = int(window)  # K: frames of the node's values kept for the operators above it
        self.frame, self.slots, self.fresh = -1, 0, np.zeros(0, dtype=np.int64)
        self._nodes: dict[object, _State] = {}

    def begin(self, frame: int, slots: int, fresh: np.ndarray) -> None:
        """fresh: slots given to a new vehicle at this frame (never `VACANT`)."""
        self.frame, self.slots, self.fresh = int(frame), int(slots), np.asarray(fresh, dtype=np.int64)

    def window_values(self, key: object, now: np.ndarray, lo: int, is_min: bool) -> np.ndarray:
        """The node's values (..., T) at the T frames of the window ending at this frame, from its
        operand's values `now` (..., T) over the same window; called once per frame and node."""
        newest = now[..., -1]  # (...) the operand at this frame
        node = self._nodes.get(key)
        if node is None:
            node = self._nodes[key] = _Window(newest.shape, lo, self.window, is_min)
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


class _State:
    """What every unbounded past operator keeps: its state arrays (`STATE`: name -> the value of a
    slot with no samples yet, and whether a ring of the last lo + 1 frames comes first) and its own
    values at the last K frames, for the operators above it."""

    STATE: dict[str, tuple[object, bool]] = {}

    def __init__(self, shape: tuple[int, ...], lo: int, K: int, identity: float) -> None:
        self.lo, self.K, self.identity = lo, K, identity  # identity: the value of an empty window
        for name, (fill, ring) in self.STATE.items():
            setattr(self, name, np.full(((lo + 1,) if ring else ()) + shape, fill))
        self.shape = tuple(shape)
        self.out = np.full((K,) + shape, np.nan)  # the node at frames f - K + 1 .. f

    def fit(self, shape: tuple[int, ...], slots: int, fresh: np.ndarray) -> None:
        """Grow the state along the axes that gained slots; fresh slots take the vacant slot's state."""
        if shape != self.shape:
            grown = tuple(max(a, b) for a, b in zip(self.shape, shape))
            for name, (fill, ring) in self.STATE.items():
                a = getattr(self, name)
                setattr(self, name, _padded(a, a.shape[:ring] + grown, fill))
            self.out = _padded(self.out, (self.K,) + grown)
            self.shape = grown
        if not len(fresh):
            return
        for axis, n in enumerate(self.shape):  # a loop over the node's vehicle axes
            if n > 1 and n == slots:
                at = (slice(None),) * axis + (fresh,)
                vacant = (slice(None),) * axis + (slice(VACANT, VACANT + 1),)
                for name, (_, ring) in self.STATE.items():
                    a = getattr(self, name)
                    a[(slice(None),) * ring + at] = a[(slice(None),) * ring + vacant]
                self.out[(slice(None),) + at] = self.out[(slice(None),) + vacant]

    def _remember(self, value: np.ndarray, T: int) -> np.ndarray:
        """Keep this frame's value; the values at the window's T frames (..., T), oldest first."""
        self.out = np.concatenate([self.out[1:], np.asarray(value)[None]])
        return np.moveaxis(self.out[self.K - T:], 0, -1)

    def _then(self, ring: np.ndarray, newest: np.ndarray) -> np.ndarray:
        """The ring of the last lo + 1 frames with this frame's value added, oldest first."""
        return np.concatenate([ring[1:], np.broadcast_to(newest, self.shape)[None]])


class _Window(_State):
    """One unbounded `O` or `H`: the operand's last lo + 1 values, and the running max or min of
    those that left the lag (NaN: no observed sample yet)."""

    STATE = {"acc": (np.nan, False), "lag": (np.nan, True)}

    def __init__(self, shape: tuple[int, ...], lo: int, K: int, is_min: bool) -> None:
        super().__init__(shape, lo, K, np.inf if is_min else -np.inf)
        self.combine = np.fmin if is_min else np.fmax  # skip NaN (not observed)

    def step(self, newest: np.ndarray, frame: int, T: int) -> np.ndarray:
        self.lag = self._then(self.lag, newest)
        if frame >= self.lo:  # the operand lo frames ago enters the window
            self.acc = np.asarray(self.combine(self.acc, self.lag[0]))
            value = self.acc
        else:
            value = np.full(self.shape, self.identity)  # the window [.., f - lo] is empty
        return self._remember(value, T)


def _padded(a: np.ndarray, shape: tuple[int, ...], fill=np.nan) -> np.ndarray:
    """a inside an array of the given (larger or equal) shape, `fill` elsewhere."""
    out = np.full(shape, fill, dtype=a.dtype)
    out[tuple(slice(0, n) for n in a.shape)] = a
    return out


class _Since(_State):
    """One unbounded since, `phi S[lo, inf] psi`: at frame t the best over t' <= t - lo of
    min(psi[t'], phi over (t', t]), by the recurrence u[s] = max(psi[s], min(phi[s], u[s - 1]))
    run lo frames late, then min'ed with phi over the last lo frames. An unobserved phi counts
    as met and an unobserved psi as not, and the value is NaN while psi has never been observed
    in the window, as offline (`stlkit.lang.compile._until`)."""

    #: u at frame f - lo; psi observed at some frame <= f - lo; psi and phi (NaN as met) at f - lo .. f
    STATE = {"acc": (-np.inf, False), "seen": (False, False), "lag": (np.nan, True), "lag_phi": (np.inf, True)}

    def __init__(self, shape: tuple[int, ...], lo: int, K: int) -> None:
        super().__init__(shape, lo, K, -np.inf)  # an empty window: no psi to have held

    def step(self, phi: np.ndarray, psi: np.ndarray, frame: int, T: int) -> np.ndarray:
        self.lag = self._then(self.lag, psi)
        self.lag_phi = self._then(self.lag_phi, np.where(np.isnan(phi), np.inf, phi))
        if frame >= self.lo:  # psi and phi lo frames ago take their part in the recurrence
            psi_then = self.lag[0]
            self.seen = self.seen | ~np.isnan(psi_then)
            u = np.maximum(np.where(np.isnan(psi_then), -np.inf, psi_then), np.minimum(self.lag_phi[0], self.acc))
            self.acc = np.asarray(u)
            value = np.minimum(u, self.lag_phi[1:].min(axis=0)) if self.lo else u
            value = np.where(self.seen, value, np.nan)
        else:
            value = np.full(self.shape, self.identity)
        return self._remember(value, T)
