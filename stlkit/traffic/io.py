"""Reading and writing recordings: highD files, the plain trajectory CSV and CommonRoad XML, in one place."""

from stlkit.traffic.commonroad import read_commonroad, write_commonroad
from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.plaincsv import read_plain, write_plain
from stlkit.traffic.recordings import read_scenarios, recording_files

__all__ = ["read_recording", "write_recording", "read_plain", "write_plain", "read_commonroad", "write_commonroad",
           "read_scenarios", "recording_files"]
