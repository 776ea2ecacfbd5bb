"""A synthetic highD-format traffic generator: IDM car following, MOBIL lane changes, 25 Hz output.

`generate_recording(GeneratorConfig(...))` gives one `Scenario` per driving direction;
`stlkit.traffic.highd.write_recording` writes them as the three highD files. See docs/generator.md.
"""

from stlkit.traffic.generator.config import CONGESTION_SPEED, QUEUE_SPEED, SLOW_MOVING_SPEED, GeneratorConfig
from stlkit.traffic.generator.recording import generate_recording, make_road

__all__ = ["CONGESTION_SPEED", "QUEUE_SPEED", "SLOW_MOVING_SPEED", "GeneratorConfig", "generate_recording",
           "make_road"]
