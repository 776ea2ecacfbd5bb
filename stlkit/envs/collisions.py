"""Who the ego collided with, and from where: the attribution a logging callback wants.

The closed loop and highway-env both say *that* the ego collided; neither says with whom. Here
every vehicle whose rectangle meets the ego's (enlarged by `margin` [m] on every side, since a
simulator may stop the vehicles a little before or after the contact it detected) is named, with
where it was as seen from the ego: "front" (the ego drove into it), "rear" (it drove into the ego)
or "side".
"""

from __future__ import annotations

import numpy as np

from stlkit.planner.collision import overlap

__all__ = ["attribute"]


def attribute(ego_x: float, ego_y: float, ego_heading: float, ego_length: float, ego_width: float,
              ids: np.ndarray, x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: np.ndarray,
              width: np.ndarray, margin: float = 0.0) -> list[dict]:
    """[{"id": int, "where": "front" | "rear" | "side"}, ...] of the vehicles (M,) touching the ego."""
    if len(ids) == 0:
        return []
    hit = overlap(ego_x, ego_y, ego_heading, ego_length + 2 * margin, ego_width + 2 * margin, x, y, heading,
                  length, width)  # (M,)
    c, s = np.cos(ego_heading), np.sin(ego_heading)
    ahead = (x - ego_x) * c + (y - ego_y) * s  # (M,) [m] along the ego's axis
    aside = -(x - ego_x) * s + (y - ego_y) * c  # (M,) [m] across it
    in_line = np.abs(aside) < 0.5 * (ego_width + width)  # the two overlap across the ego's axis
    where = np.where(in_line & (ahead > 0), "front", np.where(in_line, "rear", "side"))
    return [{"id": int(i), "where": str(w)} for i, w in zip(ids[hit], where[hit])]
