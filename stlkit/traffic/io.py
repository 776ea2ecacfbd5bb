"""Reading and writing recordings: highD files and the plain trajectory CSV, in one place."""

from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.plaincsv import read_plain, write_plain
from stlkit.traffic.recordings import read_scenarios, recording_files

__all__ = ["read_recording", "write_recording", "read_plain", "write_plain", "read_scenarios", "recording_files"]
