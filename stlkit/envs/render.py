"""A picture of the closed loop now, as an RGB array: the road, the no-overtaking zone, the vehicles.

The ego is blue, the others grey, the zone shaded red; the view follows the ego, `behind` [m] to
`ahead` [m] of it. Drawn with matplotlib's Agg canvas, so it needs no display. `stlkit simulate`
draws the whole episode (episode.png, episode.gif) from the episode file.
"""

from __future__ import annotations

import numpy as np

from stlkit.planner.sim import Observation
from stlkit.traffic.predicates import no_overtaking_zones

__all__ = ["draw"]


def _boxes(ax, x, y, heading, length, width, **style) -> None:
    from matplotlib.patches import Rectangle

    for xi, yi, h, ln, w in zip(x, y, heading, length, width):  # a picture: one patch per vehicle
        c, s = np.cos(h), np.sin(h)
        corner = (xi - 0.5 * (ln * c - w * s), yi - 0.5 * (ln * s + w * c))
        ax.add_patch(Rectangle(corner, ln, w, angle=float(np.degrees(h)), **style))


def draw(obs: Observation, ego_length: float, ego_width: float, detection_range: float, behind: float = 40.0,
         ahead: float = 80.0, size: tuple[int, int] = (720, 180)) -> np.ndarray:
    """(H, W, 3) uint8 of the scene around the ego."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    road, e, o = obs.road, obs.ego, obs.others
    fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    lo, hi = e.x - behind, e.x + ahead
    b = road.bounds
    ax.axhspan(b[0], b[-1], color="0.85")
    for start, end in no_overtaking_zones(road, detection_range):
        ax.axvspan(max(start, lo), min(end, hi), ymin=0, ymax=1, color="tab:red", alpha=0.15)
    for k, y in enumerate(b):
        ax.axhline(y, color="k" if k in (0, len(b) - 1) else "w", lw=1.5, ls="-" if k in (0, len(b) - 1) else "--")
    ax.axvline(obs.goal_x, color="tab:green", lw=2)
    _boxes(ax, o.x, o.y, o.heading, o.length, o.width, color="0.4")
    _boxes(ax, [e.x], [e.y], [e.heading], [ego_length], [ego_width], color="tab:blue")
    ax.set_xlim(lo, hi)
    ax.set_ylim(b[0] - 1.0, b[-1] + 1.0)
    ax.axis("off")
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
