"""The options of the traffic generator, checked once so that the simulation can trust them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from stlkit.errors import UsageError
from stlkit.traffic.rulefiles import builtin_params

#: Speeds [m/s] below which a left lane counts as a queue, slow-moving traffic and congestion:
#: the thresholds of the interstate rules, read from the rule files; useful values for `congested_left`.
_RULES = builtin_params()
QUEUE_SPEED, SLOW_MOVING_SPEED, CONGESTION_SPEED = _RULES["v_queue"], _RULES["v_slow_moving"], _RULES["v_congestion"]


@dataclass(frozen=True)
class GeneratorConfig:
    """What one synthetic highD recording looks like.

    Every field has a default that gives free-flowing highD-like traffic; the scenario features
    (`slow_trucks`, `cut_ins`, `congested_left`, `hard_braking`) are off by default.
    """

    duration: float = 1020.0
    """[s] recorded time (highD recordings are about 17 min)."""
    lanes: int = 3
    """Lanes per driving direction, 2 or 3."""
    density: float = 12.0
    """[veh/km/lane] density the inflow would give at the vehicles' desired speeds. The inflow is
    density × mean desired speed per lane; above a lane's capacity the road saturates and the
    density is what car following allows (vehicles wait before the section)."""
    truck_share: float = 0.2
    """Share of trucks among the entering vehicles (highD: about 0.2)."""
    seed: int = 0
    """Seed of all random draws; the same seed gives the same recording."""
    slow_trucks: float = 0.0
    """Share of trucks with a desired speed of 17–21 m/s instead of 23–26 m/s, so that cars
    overtake them often (the no-overtaking situation)."""
    cut_ins: float = 0.0
    """Share of cars that change lanes aggressively: no politeness, and gaps down to 1 m + 0.1–0.3 s
    accepted in front of the new follower (close cut-ins)."""
    congested_left: float | None = None
    """[m/s] when set, the leftmost lane is a queue moving at about this speed (below 16.67 for a
    queue, 8.33 for slow-moving traffic, 2.78 for congestion); the other lanes keep flowing and
    pass it on the right. None: off."""
    hard_braking: float = 0.0
    """[1/min] rate of sudden hard braking (5.5–7.5 m/s² for 1.5–2.5 s) by a vehicle in the
    section that has a follower close behind it, per driving direction."""
    length: float = 420.0
    """[m] length of the recorded section."""
    lane_width: float | None = None
    """[m] lane width; None: drawn per recording from [3.6, 4.0]."""
    warm_up: float = 60.0
    """[s] simulated before the recording starts. The road starts full of vehicles placed as a
    column at the speed of the slowest ahead; a minute of driving sorts them into the lanes and
    gaps of steady traffic. A shorter warm-up is quicker where any traffic will do."""

    def __post_init__(self) -> None:
        _check(isinstance(self.lanes, int) and self.lanes in (2, 3), f"lanes must be 2 or 3, got {self.lanes!r}")
        _check(_finite(self.duration) and 0 < self.duration <= 4 * 3600,
               f"duration must be in (0, 14400] s, got {self.duration!r}")
        _check(_finite(self.density) and 0 < self.density <= 100,
               f"density must be in (0, 100] vehicles/km/lane, got {self.density!r}")
        for name in ("truck_share", "slow_trucks", "cut_ins"):
            value = getattr(self, name)
            _check(_finite(value) and 0 <= value <= 1, f"{name} must be in [0, 1], got {value!r}")
        _check(isinstance(self.seed, int) and self.seed >= 0, f"seed must be a non-negative integer, got {self.seed!r}")
        _check(self.congested_left is None or (_finite(self.congested_left) and 0.5 <= self.congested_left <= 30),
               f"congested_left must be a speed in [0.5, 30] m/s, got {self.congested_left!r}")
        _check(_finite(self.hard_braking) and 0 <= self.hard_braking <= 60,
               f"hard_braking must be in [0, 60] events per minute, got {self.hard_braking!r}")
        _check(_finite(self.length) and 100 <= self.length <= 2000,
               f"length must be in [100, 2000] m, got {self.length!r}")
        _check(self.lane_width is None or (_finite(self.lane_width) and 3.0 <= self.lane_width <= 4.5),
               f"lane_width must be in [3.0, 4.5] m, got {self.lane_width!r}")
        _check(_finite(self.warm_up) and 0 <= self.warm_up <= 3600,
               f"warm_up must be in [0, 3600] s, got {self.warm_up!r}")

    def as_dict(self) -> dict:
        return asdict(self)


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise UsageError(message)
