"""The rewards a critic learns from: a rule's robustness, and the progression towards the goal.

Every reward is per executed 0.1 s step, from the `info` of `stlkit.planner.sim.ReplayEnv.step`, which
holds the n samples the step executed (n = 5, fewer when the episode ends inside the step). One
training phase learns one rule, so a phase's reward is that rule's robustness plus progression:

    r_k = 10 · clip(ρ_rule(k), -1, 1) + 8 · p_k

The robustness reward alone would make the value fall towards the goal for no reason of the
rule's: an episode ends there, so fewer steps remain in which to collect reward. The progression
reward p_k (`progress_reward`; the paper's TrajectoryProgressionRewardComputer) pays for the
extent and the rate of the ego's advance towards the goal. The extent grows towards the goal and
so makes up for part of the steps that are lost (at 15 m/s V peaks about 220 m before the goal);
in the last 100–150 m nothing paid per step can make up for them, and V falls there alike for
every state that near its goal. docs/learning.md has the profile, and says why the episode's end
is not paid instead.
"""

from __future__ import annotations

import numpy as np

ROBUSTNESS_WEIGHT = 10.0
PROGRESS_WEIGHT = 8.0
REFERENCE_DISTANCE = 350.0  # [m] the farthest an episode starts from its goal
REFERENCE_SPEED = 30.0  # [m/s] the planner's desired speed
RATE_SHARE = 0.5  # share of the rate in the progression reward; the extent gets the rest


def robustness_reward(info: dict, rule: str) -> np.ndarray:
    """10 · ρ at each executed step, (n,): the rule's body robustness on the ego's history so far,
    clipped to [-1, 1] (the environment clips it already; hand-made infos are clipped here)."""
    try:
        rho = info["robustness"][rule]
    except KeyError:
        raise KeyError(f"the info holds no robustness of {rule!r}, only of {sorted(info['robustness'])}") from None
    return ROBUSTNESS_WEIGHT * np.clip(np.asarray(rho, dtype=float), -1.0, 1.0)


def progress_reward(info: dict, goal_x: float, *, reference_distance: float = REFERENCE_DISTANCE,
                    reference_speed: float = REFERENCE_SPEED, rate_share: float = RATE_SHARE) -> np.ndarray:
    """8 · p at each executed step, (n,), for the goal line x = goal_x [m]:

        e_k = clip(1 - (goal_x - x_k) / 350 m, 0, 1)     the extent: 0 at 350 m or more, 1 at the goal
        q_k = clip(vx_k / 30 m/s, 0, 1)                    the rate of advance
        p_k = (1 - λ) e_k + λ q_k,   λ = 0.5

    The rate pays for driving towards the goal at all; the extent pays more the nearer the goal,
    so that the reward per step rises as the steps left to earn it become fewer. The extent is
    measured back from the goal over a fixed 350 m (the farthest start) rather than as the share
    of this episode's route, because the critic sees where the goal is but not where the episode
    began: the reward is a function of the state.
    """
    x = np.asarray(info["ego"]["x"], dtype=float)
    vx = np.asarray(info["ego"]["vx"], dtype=float)
    extent = np.clip(1.0 - (goal_x - x) / reference_distance, 0.0, 1.0)
    rate = np.clip(vx / reference_speed, 0.0, 1.0)
    return PROGRESS_WEIGHT * ((1.0 - rate_share) * extent + rate_share * rate)


def violation_reward(info: dict, rule: str) -> np.ndarray:
    """-10 · max(0, -ρ) at each executed step, (n,): only a violation is paid, by how much the rule
    is broken. Its value is the expected discounted future violation (≤ 0): it does not pay for
    slowness or for distance from a sign (where the rule holds, ρ > 0 pays nothing, however large),
    and the episode's end pays nothing either, so ending it is no reason to stop."""
    return -np.maximum(0.0, -robustness_reward(info, rule))


def broken_reward(info: dict, rule: str) -> np.ndarray:
    """-1 at each executed step at which the rule's body is broken (ρ < 0), else 0, (n,).

    Its value is minus the expected discounted time [steps] the rule will be broken: the Boolean
    verdict that the monitor, the rule book and an episode's count of violations all judge by,
    whatever the robustness's scale. A rule whose violations are a few hundredths of its scale
    (R_G1's safe distance over 200 m) weighs as much as one broken by a whole lane (R_I6).
    """
    return -(robustness_reward(info, rule) < 0).astype(float)


#: The critic targets a training phase may learn, with the scale of their returns (the critic's
#: `value_scale`): "robustness", the rule's robustness plus the progression (the paper's), returns
#: in the hundreds; "violation", -10·max(0, -ρ); "boolean", -1 per step broken, minus the expected
#: discounted time broken, at most 100 steps at γ = 0.99 (docs/learning.md compares them).
TARGETS = {"robustness": 100.0, "violation": 10.0, "boolean": 10.0}
#: The targets that pay only a violation: their value is never above 0, and the best continuation
#: (`stlkit.learning.backup`) can back them up.
VIOLATION_TARGETS = ("boolean", "violation")


def step_rewards(info: dict, rule: str, goal_x: float, target: str = "robustness") -> np.ndarray:
    """The reward of each executed step of a training phase for `rule`, (n,)."""
    if target == "violation":
        return violation_reward(info, rule)
    if target == "boolean":
        return broken_reward(info, rule)
    if target != "robustness":
        raise ValueError(f"target must be one of {', '.join(TARGETS)}, got {target!r}")
    return robustness_reward(info, rule) + progress_reward(info, goal_x)
