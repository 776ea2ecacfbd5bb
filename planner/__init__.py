"""The actor: a Frenet lattice planner that samples a fan of candidates, discards the infeasible and
colliding ones, and picks the one of least cost (by the rule book first, when one is given).

The closed-loop simulation lives in `stlkit.planner.sim`, which `import stlkit.planner` does not load (it needs
gymnasium).
"""

from stlkit.planner.collision import Collisions, Obstacles
from stlkit.planner.cost import (
                          DEFAULT_WEIGHTS,
                          Acceleration,
                          CallableTerm,
                          CostTerm,
                          GoalProgress,
                          Heading,
                          Jerk,
                          LaneCentreOffset,
                          Selection,
                          SpeedDeviation,
                          select,
                          standard_terms,
                          value_term,
)
from stlkit.planner.feasibility import CONSTRAINTS, Feasibility
from stlkit.planner.lattice import Candidates, FrenetState, PlannerConfig, brake_in_lane, sample
from stlkit.planner.plan import Plan, Planner, Situation, baseline
from stlkit.planner.rules_cost import RuleCost

__all__ = [
    "Acceleration", "CONSTRAINTS", "CallableTerm", "Candidates", "Collisions", "CostTerm", "DEFAULT_WEIGHTS",
    "Feasibility", "FrenetState", "GoalProgress", "Heading", "Jerk", "LaneCentreOffset", "Obstacles", "Plan",
    "Planner", "PlannerConfig", "RuleCost", "Selection", "Situation", "baseline", "SpeedDeviation", "brake_in_lane", "sample", "select", "standard_terms",
    "value_term",
]
