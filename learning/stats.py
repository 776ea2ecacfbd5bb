"""Paired statistics for comparing two planners on the same episodes.

Both planners drive every episode from the same start, so their outcomes are pairs, and the
comparison must use the pairing: the episodes on which only one of them breaks a rule decide.

- `mcnemar`: the exact McNemar test, a two-sided binomial test of the discordant pairs (b episodes
  broken by the first planner only, c by the second only) against p = 1/2.
- `wilson`: the Wilson score interval of a share k/n, which stays inside [0, 1] and is not empty at
  k = 0 or k = n (a percentile bootstrap of a 0/1 share of 0 says "[0, 0]").
- `paired_difference`: the bootstrap interval of the difference of two shares over the same
  episodes, resampling whole pairs, within strata (the training seeds) so that each resample keeps
  every seed's weight.
"""

from __future__ import annotations

import math

import numpy as np

CONFIDENCE = 0.95  # the intervals' level, as everywhere in the experiment's statistics
RESAMPLES = 4000


def binomial_tail(k: int, n: int) -> float:
    """P(X <= k) for X ~ Binomial(n, 1/2), exactly (integer arithmetic, then one division)."""
    if k < 0:
        return 0.0
    return math.fsum(math.comb(n, i) for i in range(min(k, n) + 1)) / 2.0**n


def mcnemar(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value of b against c discordant pairs (1 when there are none)."""
    n = b + c
    if n == 0:
        return 1.0
    return min(1.0, 2.0 * binomial_tail(min(b, c), n))


def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval (lo, hi) of the share k/n; (nan, nan) when n = 0."""
    if n == 0:
        return math.nan, math.nan
    z = _z(confidence)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exactly 0 and 1 at the ends, not rounded near them
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _z(confidence: float) -> float:
    """The standard normal quantile of (1 + confidence) / 2, by bisection of erf (no scipy)."""
    target = (1.0 + confidence) / 2.0
    lo, hi = 0.0, 10.0
    for _ in range(100):  # bisection to machine precision
        mid = (lo + hi) / 2.0
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < target:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2.0


def paired_difference(first: np.ndarray, second: np.ndarray, strata: np.ndarray | None = None,
                      rng: np.random.Generator | None = None, resamples: int = RESAMPLES,
                      confidence: float = CONFIDENCE) -> dict:
    """mean(first) − mean(second) over paired outcomes (n,), with its percentile-bootstrap interval.

    Pairs are resampled with replacement within each stratum (n,), e.g. the training seed, all
    resamples at once as a (resamples, n_stratum) index array per stratum.
    """
    a, b = np.asarray(first, float), np.asarray(second, float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired outcomes must be two 1-D arrays of one length, got {a.shape} and {b.shape}")
    d = a - b  # (n,)
    if len(d) == 0:
        return {"difference": math.nan, "ci": (math.nan, math.nan)}
    rng = rng or np.random.default_rng(0)
    groups = np.zeros(len(d), int) if strata is None else np.asarray(strata)
    sums = np.zeros(resamples)
    for g in np.unique(groups):  # a loop over strata (the seeds): a handful
        dg = d[groups == g]
        sums += dg[rng.integers(0, len(dg), (resamples, len(dg)))].sum(axis=1)
    means = sums / len(d)
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return {"difference": float(d.mean()), "ci": (float(lo), float(hi))}
