"""The best-continuation target: the value of a state is what the best candidate still makes of it.

An on-policy critic learns the value of the planner that drives while it learns. When that
planner later breaks the rule from every state of a situation (it pulls out to overtake the truck
however it got there), the value is bad everywhere in the situation and cannot tell the planner
which candidate keeps the rule. The best-continuation target backs the value up over the lattice
instead (fitted value iteration, the lattice's candidates as the actions):

    y(s) = max over the valid candidates c of   Σ_{k=1..K} γ^(k-1) r_c(k)  +  γ^K V(s_c(K))

with r_c(k) the reward of the candidate's k-th sample (the rule's verdict there, on the executed
history joined to the candidate, as the rule cost judges it) and s_c(K) the state at its K-th
sample, valued by the critic as it was when the rollout began (clipped into the range of the target,
so that an untrained value above 0 cannot win the max). A candidate that reaches the goal
earns nothing after it and is not bootstrapped. V is then the least violation to come that the
planner's own candidates can still achieve from s, whatever the driving planner did: the value of a
far-sighted planner of the same lattice. Only a violation target qualifies: a reward that pays for
progress would back up the fastest candidate, not the one that keeps the rule.
"""

from __future__ import annotations

import numpy as np

from stlkit.learning.agent import CriticCost
from stlkit.learning.critic import Critic
from stlkit.learning.rewards import ROBUSTNESS_WEIGHT, VIOLATION_TARGETS
from stlkit.planner.plan import Plan, Situation
from stlkit.planner.rules_cost import RuleCost

#: The candidate sample [steps] whose state is bootstrapped: 2 s at 0.1 s, the last the critic values.
BOOTSTRAP = 20


def sample_rewards(rho: np.ndarray, target: str) -> np.ndarray:
    """The reward of each candidate sample from the rule's body robustness there, same shape as `rho`:
    -1 where it is broken ("boolean"), or -10·max(0, -ρ) ("violation"), as the executed steps are paid."""
    rho = np.clip(np.asarray(rho, dtype=float), -1.0, 1.0)
    if target == "boolean":
        return -(rho < 0).astype(float)
    if target == "violation":
        return -ROBUSTNESS_WEIGHT * np.maximum(0.0, -rho)
    raise ValueError(f"the best continuation backs up {' or '.join(VIOLATION_TARGETS)}, not {target!r}")


def backed_up(rewards: np.ndarray, alive: np.ndarray, values: np.ndarray, goes_on: np.ndarray,
              gamma: float) -> np.ndarray:
    """Σ_k γ^(k-1) r(k) alive(k) + γ^K goes_on V for each candidate, (B,).

    rewards, alive: (B, K) for the samples 1..K (alive: the sample is executed, the episode has not
    ended before it); values: (B,) V of the state at sample K; goes_on: (B,) whether the episode goes
    on after sample K, so that V is bootstrapped.
    """
    K = rewards.shape[1]
    discount = gamma ** np.arange(K)  # (K,)
    return (rewards * alive) @ discount + gamma ** K * goes_on * values


def best_continuation(plan: Plan, situation: Situation, rules: RuleCost, rule: str, value: CriticCost,
                      target: str, gamma: float, samples: int = BOOTSTRAP) -> float:
    """The target y(s) of the planning instant of `situation`, over the valid candidates of `plan`
    (the fallback, braking in lane, when none is valid)."""
    valid = np.flatnonzero(plan.selection.valid)
    pool = plan.candidates.take(valid) if len(valid) else plan.trajectory  # (B, H+1)
    H = pool.x.shape[1] - 1
    if samples > H:
        raise ValueError(f"the candidates reach {H} samples ahead, the bootstrap is at {samples}")
    rho = rules.evaluate(pool, situation.history, situation.others, situation.road).robustness[rule]  # (B, H)
    rewards = sample_rewards(rho[:, :samples], target)  # (B, K)
    reached = pool.x[:, 1:samples + 1] >= situation.goal_x  # (B, K) the episode ends at the first such sample
    alive = np.cumsum(reached, axis=1) - reached == 0  # (B, K) no earlier sample reached the goal
    goes_on = ~reached.any(axis=1)  # (B,) the state at sample K is bootstrapped only if the episode goes on
    # V at sample K, kept within what the target can be: no reward is positive, and none is below the
    # worst a sample can pay, forever. An untrained critic's value above 0 would otherwise win the max.
    worst = float(sample_rewards(np.array(-1.0), target)) / (1.0 - gamma) if gamma < 1 else -np.inf
    values = np.clip(value(pool, situation), worst, 0.0)  # (B,)
    return float(backed_up(rewards, alive, values, goes_on, gamma).max())


def bootstrap_cost(critic: Critic, samples: int = BOOTSTRAP) -> CriticCost:
    """The critic's value of each candidate's state at sample `samples`, for `best_continuation`."""
    return CriticCost(critic, points=(samples,), reduce="last", name="bootstrap")
