"""A monitored highway-env episode as a plain trajectory CSV, for `stlkit check`.

`stlkit check episode.csv --ego 1 --trace` then judges the same samples on the same arrays the
monitor judged (the CSV keeps every number exactly) and reports, frame by frame, the robustness
that `info["robustness"]` gave at each step: frame k is the state after step k (0: after reset).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium

from stlkit.envs.rule_monitor import RuleMonitor
from stlkit.traffic.plaincsv import write_plain

__all__ = ["find_monitor", "export_episode"]


def find_monitor(env: gymnasium.Env) -> RuleMonitor:
    """The RuleMonitor in a stack of wrappers (the env itself, or one it wraps)."""
    e = env
    while True:
        if isinstance(e, RuleMonitor):
            return e
        if not hasattr(e, "env"):
            raise TypeError(f"{env} is not wrapped in a RuleMonitor")
        e = e.env


def export_episode(env: gymnasium.Env, csv_path: str | Path) -> Path:
    """Write the episode so far as NAME.csv and NAME.road.json (`stlkit.traffic.plaincsv`); the CSV path.

    The ego has id 1 (`stlkit.envs.rule_monitor.EGO_ID`); the road's no-overtaking signs and speed
    limit go into the sidecar, the limit also as the recording's speedLimit, from which `stlkit check`
    sets R_G3's param as the monitor did.
    """
    path = Path(csv_path)
    write_plain(find_monitor(env).episode(), path)
    return path
