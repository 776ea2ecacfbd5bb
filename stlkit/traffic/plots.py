"""Figures of verdicts: each rule's robustness over time, with the violating spans shaded.

matplotlib is imported here, not by `import stlkit`.
"""

from __future__ import annotations

from pathlib import Path

from stlkit.traffic.files import replacing


def plot_robustness(reports: list[dict], path: str | Path, egos: list[int] | None = None, limit: int = 4) -> None:
    """One panel per ego (the given ones, else the `limit` worst offenders), one line per rule."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    results = [r for report in reports for r in report["results"]]
    dt = next((report["dt"] for report in reports if report["dt"]), 1.0)
    if egos:
        chosen = list(dict.fromkeys(egos))
    else:
        worst = sorted(results, key=lambda r: r["robustness"] if r["robustness"] is not None else 0.0)
        chosen = list(dict.fromkeys(r["ego"] for r in worst))[:limit]
    fig, axes = plt.subplots(len(chosen), 1, figsize=(9, 2.4 * len(chosen) + 0.6), squeeze=False, sharex=False)
    for ax, ego in zip(axes[:, 0], chosen):
        for r in (r for r in results if r["ego"] == ego):
            t = np.asarray(r["frames"], dtype=float) * dt
            rho = np.asarray([np.nan if v is None else v for v in r["trace"]], dtype=float)
            (line,) = ax.plot(t, rho, label=r["rule"], lw=1.4)
            ax.fill_between(t, -1, 1, where=rho < 0, color=line.get_color(), alpha=0.15, lw=0)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylim(-1.05, 1.05)
        ax.set_ylabel("robustness")
        ax.set_title(f"ego {ego}", fontsize=10, loc="left")
        ax.legend(loc="upper right", fontsize=8, ncol=4)
    axes[-1, 0].set_xlabel("time [s] (shaded: violated)")
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
