"""The experiment's pictures: training curves, heatmap pairs over the road, and one trajectory picture.

The colours follow the paper's: viridis, yellow for high values and purple for low ones, value on
top and robustness below, so that the value's foresight shows as yellow turning to purple earlier
than in the robustness beneath it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from stlkit.learning.heatmap import Grid
from stlkit.traffic.files import replacing
from stlkit.traffic.world import Dense, Road

COLOURS = {"R_I2": "tab:green", "R_I6": "tab:blue", "R_G1": "tab:red", "baseline": "tab:red", "learned": "tab:blue"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def curves(metrics: Mapping[str, "object"], column: str, label: str, path: Path, smooth: int = 10) -> Path:
    """One curve per rule of a metrics.csv column over the training steps (pandas frames by rule):
    every update thin, and its running mean over `smooth` updates thick, since one update's
    256 steps hold only two or three episodes."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for rule, frame in metrics.items():
        if len(frame) and column in frame:
            colour = COLOURS.get(rule)
            ax.plot(frame["step"], frame[column], color=colour, lw=0.7, alpha=0.35)
            mean = frame[column].rolling(smooth, min_periods=1).mean()
            ax.plot(frame["step"], mean, label=f"{rule} (mean of {smooth} updates)", color=colour, lw=1.8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path


def _road(ax, road: Road, others: Dense | None = None) -> None:
    """Lane lines, signs and the zone's start, and the frozen vehicles as outlines."""
    from matplotlib.patches import Rectangle

    for k, b in enumerate(road.bounds):
        edge = k in (0, len(road.bounds) - 1)
        ax.axhline(b, color="white", lw=1.4 if edge else 0.8, ls="-" if edge else "--", alpha=0.9)
    for s in road.signs:
        ax.axvline(s.x, color="white", lw=1.5)
        ax.annotate(s.kind.replace("_", " "), (s.x, road.bounds[-1]), xytext=(3, 3), textcoords="offset points",
                    fontsize=7, annotation_clip=False)
    if others is not None:
        here = others.present[:, 0]
        for x, y, length, width in zip(others.x[here, 0], others.y[here, 0], others.length[here],
                                       others.width[here]):  # a picture: one patch per vehicle
            ax.add_patch(Rectangle((x - length / 2, y - width / 2), length, width, fill=False, ec="black", lw=0.8))


def heatmap_pair(value: np.ndarray, robustness: np.ndarray, road: Road, grid: Grid, title: str, path: Path,
                 others: Dense | None = None, zone_start: float | None = None,
                 falls: Mapping[int, float | None] | None = None) -> Path:
    """The critic's value (top) and the rule's robustness (bottom) over the same grid."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.2), sharex=True)
    extent = (grid.x[0] - (grid.x[1] - grid.x[0]) / 2, grid.x[-1] + (grid.x[1] - grid.x[0]) / 2,
              road.bounds[0], road.bounds[-1])
    for ax, data, label in ((axes[0], value, "critic value V"), (axes[1], robustness, "rule robustness ρ")):
        im = ax.imshow(data, origin="lower", aspect="auto", extent=extent, cmap="viridis", interpolation="nearest")
        _road(ax, road, others)
        if zone_start is not None:
            ax.axvline(zone_start, color="white", lw=1, ls=":")
        ax.set_ylabel("y [m]")
        ax.set_title(label, fontsize=9, loc="left")
        fig.colorbar(im, ax=ax, pad=0.01)
    if falls:
        for lane, x in falls.items():
            if x is not None:
                axes[0].plot([x], [road.centres[lane]], marker="v", color="red", ms=6)
    axes[1].set_xlabel("x [m]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path


def trajectories(road: Road, paths: Mapping[str, Sequence[np.ndarray]], others: Dense, dt: float, title: str,
                 path: Path, zone: tuple[float, float] | None = None, every: float = 2.0) -> Path:
    """The planners' paths (x, y) on the road, the other vehicles' boxes and each path's marks every `every` s."""
    from matplotlib.patches import Rectangle

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 3.2))
    if zone is not None:
        ax.axvspan(*zone, color="orange", alpha=0.15, lw=0, label="no-overtaking zone")
    for b in road.bounds:
        ax.axhline(b, color="grey", lw=0.8)
    step = max(round(every / dt), 1)
    xs = []
    for name, (x, y) in paths.items():
        xs.append(x)
        ax.plot(x, y, color=COLOURS.get(name), lw=1.8, label=name)
        ax.plot(x[::step], y[::step], "o", color=COLOURS.get(name), ms=3)
    n = max(len(x) for x in xs)
    lo, hi = min(x.min() for x in xs) - 30, max(x.max() for x in xs) + 30
    for k in range(0, min(n, others.x.shape[1]), step):  # the others' boxes at the marked instants
        here = others.present[:, k]
        for x, y, length, width in zip(others.x[here, k], others.y[here, k], others.length[here], others.width[here]):
            if lo <= x <= hi:
                ax.add_patch(Rectangle((x - length / 2, y - width / 2), length, width, fill=False, ec="black",
                                       lw=0.6, alpha=0.5))
                ax.annotate(f"{k * dt:.0f} s", (x, y + width / 2), fontsize=6, ha="center", va="bottom", alpha=0.6)
    ax.set_xlim(lo, hi)
    ax.set_ylim(road.bounds[0] - 0.5, road.bounds[-1] + 0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path
