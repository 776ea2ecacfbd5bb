"""Comparing behaviours by a rule book: lexicographic over the priority order of its ranks.

A behaviour's violation score for a rule is max(0, -ρ), ρ its robustness. Rules of equal rank
are aggregated by summing their scores. One behaviour is better than another when, at the first
rank where their scores differ (by more than `tol`), its score is smaller (Censi et al., 2019).
"""

from __future__ import annotations

import numpy as np

from stlkit.lang.program import RuleBook

__all__ = ["violation", "rank_scores", "compare", "best"]


def violation(rho: np.ndarray) -> np.ndarray:
    return np.maximum(0.0, -np.asarray(rho, dtype=float))


def rank_scores(book: RuleBook, robustness: dict[str, np.ndarray]) -> np.ndarray:
    """(..., K) violation scores per rank, from each rule's robustness (...,)."""
    missing = [r for r in book.rules if r not in robustness]
    if missing:
        raise KeyError(f"rule book {book.name} needs the robustness of {missing}")
    return np.stack([sum(violation(robustness[r]) for r in rank) for rank in book.ranks], axis=-1)


def compare(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """-1 where a is better than b, 1 where worse, 0 where equal; a, b (..., K) rank scores."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    diff = np.where(np.abs(a - b) > tol, np.sign(a - b), 0.0)  # (..., K)
    decided = diff != 0
    first = np.argmax(decided, axis=-1)
    out = np.take_along_axis(diff, first[..., None], axis=-1)[..., 0]
    return np.where(decided.any(axis=-1), out, 0.0).astype(int)


def best(scores: np.ndarray | None, cost: np.ndarray | None = None, tol: float = 1e-9,
         allowed: np.ndarray | None = None) -> int:
    """Index of the best of B candidates by rank scores (B, K), ties broken by `cost` (B,): the one
    selection by a rule book, for the planner and for comparing behaviours. With no scores, the
    candidate of least cost.

    Vectorised: rank by rank, keep the candidates within `tol` of the smallest score.
    """
    if scores is None:
        scores = np.zeros((len(cost), 0))
    scores = np.asarray(scores, dtype=float)
    keep = np.ones(len(scores), dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool).copy()
    if not keep.any():
        raise ValueError("no candidate is allowed")
    for k in range(scores.shape[1]):  # a loop over ranks (a handful), not over candidates
        column = np.where(keep, scores[:, k], np.inf)
        keep &= column <= column.min() + tol
    tie = np.where(keep, 0.0 if cost is None else np.asarray(cost, dtype=float), np.inf)
    return int(np.argmin(tie))
