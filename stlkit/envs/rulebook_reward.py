"""The rule-book reward: one number per step from every rule's robustness, higher ranks weighing more.

A rule book orders rules by priority (R_G1 > R_I6 > R_I2), and comparing two behaviours by it is
lexicographic (`stlkit.traffic.rulebook`). An RL agent needs a scalar, so the ranks are weighted
geometrically:

    s_k = Σ_{r in rank k} max(0, -ρ_r)                      violation of rank k (rank_scores)
    cost = Σ_k base^(K-1-k) · s_k                            k = 0 is the highest rank
    reward = -cost

With base = 10 and the interstate book this is -(100·v_G1 + 10·v_I6 + v_I2). A rule that holds
adds nothing: robustness above zero is not paid for, so an agent is not taught to keep ever
larger margins, only to stop breaking rules; and a higher rank's violation of 0.01 (2 m of safe
distance) costs as much as a lower rank's of 0.1. Rules that the book does not rank form one
extra rank below the others; with no book at all every rule is in one rank (a plain sum).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from stlkit.lang.program import RuleBook, RuleSet
from stlkit.traffic.rulebook import rank_scores

__all__ = ["RulebookReward"]


@dataclass(frozen=True)
class RulebookReward:
    """The reward of the rules in `book` (ranks highest first), with rank weights base^(K-1-k)."""

    book: RuleBook
    base: float = 10.0

    @staticmethod
    def of(rules: RuleSet, names: Sequence[str], rulebook: str | None = None, base: float = 10.0) -> RulebookReward:
        """The ranks of `rulebook` (default: the rule set's first one) among `names`, the rest last."""
        book = rules.rulebook(rulebook) if rulebook is not None else (rules.rulebook() if rules.rulebooks else None)
        ranks = [tuple(r for r in rank if r in names) for rank in (book.ranks if book else ())]
        ranks = [rank for rank in ranks if rank]
        rest = tuple(n for n in names if not any(n in rank for rank in ranks))
        if rest:
            ranks.append(rest)
        return RulebookReward(RuleBook(book.name if book else "rules", tuple(ranks)), float(base))

    def __post_init__(self) -> None:
        K = len(self.book.ranks)
        object.__setattr__(self, "weights", float(self.base) ** np.arange(K - 1, -1, -1, dtype=float))  # (K,)

    def scores(self, robustness: Mapping[str, float | np.ndarray]) -> np.ndarray:
        """(..., K) violation per rank; NaN robustness (no verdict) counts as no violation."""
        clean = {r: np.where(np.isnan(v), 1.0, v) for r in self.book.rules
                 for v in (np.asarray(robustness[r], dtype=float),)}
        return rank_scores(self.book, clean)

    def cost(self, robustness: Mapping[str, float | np.ndarray], scores: np.ndarray | None = None) -> np.ndarray | float:
        """Σ_k base^(K-1-k)·s_k ≥ 0 (from `scores` when they are at hand); a float for scalar robustness."""
        c = (self.scores(robustness) if scores is None else scores) @ self.weights
        return float(c) if np.ndim(c) == 0 else c

    def reward(self, robustness: Mapping[str, float | np.ndarray]) -> np.ndarray | float:
        """-cost: 0 when every rule holds, negative by how much and how high-ranked the violations are."""
        return -self.cost(robustness)
