"""A synthetic highD-format traffic generator: IDM car following, MOBIL lane changes, 25 Hz output.

`generate_recording(GeneratorConfig(...))` gives one `Scenario` per driving direction;
`stlkit.highd.write_recording` writes them as the three highD files. See docs/generator.md.
"""

from stlkit.generator.config import (CONGESTION_SPEED, QUEUE_SPEED, SLOW_MOVING_SPEED,
                                     GeneratorConfig)
from stlkit.generator.recording import generate_recording, make_road

__all__ = ["CONGESTION_SPEED", "QUEUE_SPEED", "SLOW_MOVING_SPEED", "GeneratorConfig", "generate_recording",
           "make_road"]
