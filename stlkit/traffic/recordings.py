"""Find and read recordings in any supported format, by their file names.

`NN_tracks.csv` is a highD recording (with its two meta files beside it); any other `.csv` is a
plain trajectory file with its road sidecar; a `.xml` file is a CommonRoad scenario (read with
commonroad-io, the extra stlkit[commonroad]). A folder stands for every recording in it.
"""

from __future__ import annotations

from pathlib import Path

from stlkit.errors import DataError, UsageError
from stlkit.traffic.commonroad import is_commonroad
from stlkit.traffic.tables import first_line
from stlkit.traffic.world import Scenario

__all__ = ["is_highd", "is_commonroad", "recording_files", "read_scenarios", "input_signals", "frame0"]


def is_highd(path: Path) -> bool:
    return path.name.endswith("_tracks.csv")


def recording_files(path: str | Path) -> list[Path]:
    """The recordings a path names: itself, or every recording of a folder (sorted)."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("*_tracks.csv"))
        found += sorted(p for p in path.glob("*.csv") if not p.name.endswith(("_tracks.csv", "_tracksMeta.csv",
                                                                                "_recordingMeta.csv")))
        found += sorted(p for p in path.glob("*.xml"))
        if not found:
            raise UsageError(f"{path}: the folder holds no recordings (NN_tracks.csv, plain trajectory .csv or "
                             "CommonRoad .xml)")
        return found
    if not path.exists():
        raise DataError("file not found", file=str(path))
    if path.name.endswith(("_tracksMeta.csv", "_recordingMeta.csv")):
        raise UsageError(f"{path}: give the tracks file NN_tracks.csv of a highD recording, not a meta file")
    return [path]


def read_scenarios(path: str | Path) -> list[Scenario]:
    """Every driving direction of one recording file, each as a Scenario."""
    path = Path(path)
    if is_highd(path):
        from stlkit.traffic.highd import read_recording

        return read_recording(path)
    if is_commonroad(path):
        from stlkit.traffic.commonroad import read_commonroad

        return read_commonroad(path)
    from stlkit.traffic.plaincsv import read_plain

    return [read_plain(path)]


def input_signals(paths) -> list[str]:
    """The input's own columns that rules may read as signals, from the files' headers alone:
    highD's derived tracks columns, a plain CSV's columns beyond the required ones."""
    from stlkit.traffic.highd import DERIVED_TRACKS, META_SIGNALS
    from stlkit.traffic.plaincsv import COLUMNS

    found: list[str] = []
    for path in paths:
        path = Path(path)
        if is_highd(path):
            names = list(DERIVED_TRACKS) + list(META_SIGNALS)
        elif is_commonroad(path):  # a CommonRoad scenario has no columns of its own
            names = []
        else:
            names = first_line(path).split(",")
            names = [n for n in names if n not in COLUMNS]
        found += [n for n in names if n not in found]
    return found


def frame0(scenario: Scenario) -> int:
    """The file's frame number of sample 0: highD counts frames from 1."""
    if "frame0" in scenario.source:
        return int(scenario.source["frame0"])
    return 1 if scenario.source.get("format") == "highd" else 0
