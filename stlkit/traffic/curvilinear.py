"""The curvilinear frame of a carriageway: arc length s along its reference line, offset d to its left.

A curved road becomes the straight road of `stlkit.traffic.world` in this frame, so the
predicates and the planner, which think in a road frame (x forward, y left), work on it
unchanged: x is s and y is d.

The reference line is a polyline. Projecting onto its nearest segment would make s jump (or stand
still) wherever a point on the outside of a bend faces a vertex, so each vertex carries a mitred
normal instead (the bisector of its two segments' normals, scaled so that the lines at a constant
offset stay parallel to the segments) and the normal is interpolated linearly along each segment.
A point p lies on the segment a → b at the parameter u where p - (a + u (b - a)) is parallel to
n(u) = n_a + u (n_b - n_a), a quadratic in u; s and d are then continuous across vertices, and on
a polyline sampled from an arc they are the arc's own polar coordinates up to the sampling error.

s starts at the reference line's first vertex with the value p0 · t0 (its position along its own
tangent), so a straight road along +x has s = x exactly where today's readers have x; d = 0 on the
reference line. The line is extended straight by EXTEND [m] at both ends, because vehicles enter
and leave a recorded section with their centre a little outside it (the CommonRoad tools extend
their reference paths too); points beyond that are outside the frame's valid range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EXTEND", "Frame"]

EXTEND = 50.0  # [m] straight extension of the reference line at either end
_CHUNK = 1_000_000  # points × segments solved at once: bounds the temporaries to some 100 MB
_EPS = 1e-9  # tolerance on the segment parameter u at the segment ends


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class Frame:
    """A curvilinear frame along a reference polyline (extended by EXTEND at both ends)."""

    points: np.ndarray  # (K + 1, 2) [m] vertices, the extensions included
    normals: np.ndarray  # (K + 1, 2) mitred vertex normals, pointing left
    s_at: np.ndarray  # (K + 1,) [m] s of every vertex
    section: tuple[float, float]  # [m] s of the unextended line's first and last vertex

    @staticmethod
    def along(polyline: np.ndarray) -> Frame:
        """The frame along a polyline (M, 2) [m] of at least two distinct vertices, in driving order."""
        p = np.asarray(polyline, dtype=float)
        keep = np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 1e-9]  # repeated vertices (joints of lanelets)
        p = p[keep]
        if len(p) < 2:
            raise ValueError("a reference line needs at least two distinct vertices")
        t_first = (p[1] - p[0]) / np.hypot(*(p[1] - p[0]))
        t_last = (p[-1] - p[-2]) / np.hypot(*(p[-1] - p[-2]))
        pts = np.vstack([p[0] - EXTEND * t_first, p, p[-1] + EXTEND * t_last])  # (K + 1, 2)
        seg = np.diff(pts, axis=0)  # (K, 2)
        length = np.hypot(seg[:, 0], seg[:, 1])
        unit = seg / length[:, None]
        m = np.c_[-unit[:, 1], unit[:, 0]]  # (K, 2) unit left normals of the segments
        mitre = (m[:-1] + m[1:]) / (1.0 + np.sum(m[:-1] * m[1:], axis=1))[:, None]
        normals = np.vstack([m[:1], mitre, m[-1:]])
        s_first = float(p[0] @ t_first)
        s_at = s_first - EXTEND + np.r_[0.0, np.cumsum(length)]
        return Frame(pts, normals, s_at, (s_first, float(s_at[-2])))

    @property
    def valid(self) -> tuple[float, float]:
        """The s range [m] the frame covers: the section and its extensions."""
        return float(self.s_at[0]), float(self.s_at[-1])

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, d, tangent angle [rad], valid) of points xy (M, 2); s, d and the angle are NaN and
        valid is False where a point lies outside the frame's valid range."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        M, K = len(xy), len(self.points) - 1
        s, d, angle = np.full(M, np.nan), np.full(M, np.nan), np.full(M, np.nan)
        step = max(1, _CHUNK // K)
        for lo in range(0, M, step):  # chunks of points, each against every segment at once
            s[lo:lo + step], d[lo:lo + step], angle[lo:lo + step] = self._project(xy[lo:lo + step])
        return s, d, angle, np.isfinite(s)

    def _project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, e = self.points[:-1], np.diff(self.points, axis=0)  # (K, 2)
        na, dn = self.normals[:-1], np.diff(self.normals, axis=0)  # (K, 2)
        w = p[:, None, :] - a[None]  # (m, K, 2)
        A = -_cross(e, dn)[None]  # (1, K): zero on straight stretches
        B = _cross(w, dn[None]) - _cross(e, na)[None]  # (m, K)
        C = _cross(w, na[None])
        disc = B * B - 4.0 * A * C
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        # The root that tends to -C / B as A -> 0, in the form that does not cancel.
        with np.errstate(divide="ignore", invalid="ignore"):
            u = -2.0 * C / (B + np.where(B >= 0, root, -root))
        inside = (u >= -_EPS) & (u <= 1.0 + _EPS)
        u = np.clip(np.where(inside, u, 0.0), 0.0, 1.0)
        n = na[None] + u[..., None] * dn[None]  # (m, K, 2) normal at the foot point
        r = w - u[..., None] * e[None]
        dist = np.sum(r * n, axis=-1) / np.sum(n * n, axis=-1)
        best = np.argmin(np.where(inside, np.abs(dist), np.inf), axis=1)  # (m,) the nearest foot point
        rows = np.arange(len(p))
        found = inside[rows, best]
        ub, nb = u[rows, best], n[rows, best]
        length = np.diff(self.s_at)[best]
        s = np.where(found, self.s_at[best] + ub * length, np.nan)
        angle = np.where(found, np.arctan2(-nb[:, 0], nb[:, 1]), np.nan)  # the tangent is the normal turned right
        return s, np.where(found, dist[rows, best], np.nan), angle

    def place(self, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The inverse of `project`: points (M, 2) [m] and tangent angles (M,) [rad] at (s, d)."""
        s, d = np.asarray(s, dtype=float), np.asarray(d, dtype=float)
        j = np.clip(np.searchsorted(self.s_at, s, side="right") - 1, 0, len(self.points) - 2)
        u = (s - self.s_at[j]) / (self.s_at[j + 1] - self.s_at[j])
        n = self.normals[j] + u[:, None] * (self.normals[j + 1] - self.normals[j])
        xy = self.points[j] + u[:, None] * (self.points[j + 1] - self.points[j]) + d[:, None] * n
        return xy, np.arctan2(-n[:, 0], n[:, 1])
