"""Kinematic feasibility of a whole candidate batch, one vectorised test per constraint.

The limits are those of the kinematic single-track model used by the CommonRoad reactive planner:

- no reversing: v ≥ 0;
- acceleration: |a| ≤ a_max up to the switching speed v_switch and a_max·v_switch/v above it, the
  engine's constant-power limit (the CommonRoad model applies it to braking as well);
- curvature: |κ| ≤ κ_max, the steering lock;
- yaw rate: |ψ̇| ≤ κ_max·|v|, which follows from the curvature limit as ψ̇ = κ·v;
- curvature rate: from the steering-rate limit |δ̇| ≤ δ̇_max. With κ = tan(δ)/l (wheelbase l),
  κ̇ = δ̇ / (l·cos²δ) = δ̇·(1 + tan²δ)/l = δ̇·(1 + (l·κ)²)/l, so at the current curvature
  |κ̇| ≤ κ̇_max(κ) = δ̇_max·(1 + (l·κ)²)/l. The limit is smallest (δ̇_max/l ≈ 0.155 1/(m·s)) when
  driving straight and grows with the steering angle;
- road: the ego's box (its heading included) lies between the outer lane bounds at every sample.

κ̇ is computed exactly from the polynomials rather than by differencing the samples:
κ = (ẋÿ − ẏẍ)/v³ gives κ̇ = (ẋ·y⃛ − ẏ·x⃛)/v³ − 3·κ·a/v.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlkit.planner.lattice import Candidates, PlannerConfig
from stlkit.traffic.world import Road, extents

#: Constraint names, in the order they are checked and reported.
CONSTRAINTS = ("speed", "acceleration", "curvature", "yaw_rate", "curvature_rate", "road")

_TOL = 1e-9  # absorbs rounding on candidates that sit exactly on a limit (e.g. the lane bound)


@dataclass(frozen=True, eq=False)
class Feasibility:
    """Which candidates respect every limit, and which limits the others break."""

    feasible: np.ndarray  # (B,) bool
    failed: dict[str, np.ndarray]  # constraint name → (B,) bool, True where it is broken at some sample

    def counts(self) -> dict[str, int]:
        """How many candidates break each constraint (a candidate may break several)."""
        return {name: int(mask.sum()) for name, mask in self.failed.items()}


def curvature_rate(c: Candidates, eps: float = 1e-9) -> np.ndarray:
    """dκ/dt (B, H+1) [1/(m·s)] from the candidates' derivatives; 0 at standstill."""
    v = c.v
    moving = np.abs(v) > eps
    safe_v = np.where(moving, v, 1.0)
    rate = (c.s_d * c.d_ddd - c.d_d * c.s_ddd) / safe_v**3 - 3.0 * c.curvature * c.a / safe_v
    return np.where(moving, rate, 0.0)


def curvature_rate_limit(kappa: np.ndarray, config: PlannerConfig) -> np.ndarray:
    """Largest admissible |dκ/dt| [1/(m·s)] at curvature κ [1/m], from the steering-rate limit."""
    l = config.wheelbase
    return config.steering_rate_max * (1.0 + (l * kappa) ** 2) / l


def check(c: Candidates, road: Road, config: PlannerConfig = PlannerConfig()) -> Feasibility:
    """Test every constraint at every sample of every candidate."""
    v, a, kappa = c.v, c.a, c.curvature
    # Lateral half-extent of the ego's rotated box.
    _, half_y = extents(config.length, config.width, c.heading)
    lo, hi = road.bounds[0], road.bounds[-1]
    broken = {
        "speed": v < -_TOL,
        "acceleration": np.abs(a) > config.acceleration_limit(v) + _TOL,
        "curvature": np.abs(kappa) > config.kappa_max + _TOL,
        "yaw_rate": np.abs(c.yaw_rate) > config.kappa_max * np.abs(v) + _TOL,
        "curvature_rate": np.abs(curvature_rate(c)) > curvature_rate_limit(kappa, config) + _TOL,
        "road": (c.y - half_y < lo - _TOL) | (c.y + half_y > hi + _TOL),
    }
    failed = {name: broken[name].any(axis=1) for name in CONSTRAINTS}
    feasible = ~np.logical_or.reduce(list(failed.values()))
    return Feasibility(feasible=feasible, failed=failed)
