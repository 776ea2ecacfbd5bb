"""A plugin for stlkit: the time-to-collision predicate `ttc_at_least(a, b, t_min)`.

Load it with `stlkit check RECORDING --rules examples/ttc.stl --plugin examples/ttc_plugin.py`,
or in Python with `stlkit.traffic.plugins.load_plugins(["examples/ttc_plugin.py"], REGISTRY)`.
"""

import numpy as np

import stlkit

REGISTRY = stlkit.Registry()


@REGISTRY.signal("m")
def half_length(ctx, v):
    """hx: half of v's extent along the road [m] (an example of a derived signal, `v.half_length`)."""
    return v.hx


@REGISTRY.predicate("vehicle", "vehicle", "number", params={"ttc_max": 100.0})
def ttc_at_least(ctx, a, b, t_min):
    """b, ahead of a, is at least t_min seconds from a collision: min(TTC, ttc_max) - t_min [s].

    TTC = gap / closing speed, with gap = rear(b) - front(a) = (x_b - hx_b) - (x_a + hx_a) and
    closing speed = vx_a - vx_b: the time until a's front reaches b's rear if both keep their speed.
    The predicate measures along the road only; it means something when b is ahead of a in a's lane,
    so guard it in the rule: `in_same_lane(a, b) & in_front_of(a, b) -> ttc_at_least(a, b, 3 s)`.

    The robustness is in seconds, not scaled like the built-in predicates: -0.5 means half a
    second short of t_min. (It is registered without `scaled=True`, so `stlkit check` reports a
    rule that uses it unclipped, as a raw margin.)

    Not closing (vx_a <= vx_b): TTC is infinite by the usual convention, and the gap is safe at any
    distance. Rather than +inf, the predicate caps TTC at `ttc_max` (default 100 s; set it with
    `param ttc_max = 30 s` in the rule file): the margin is large and positive, as a user expects,
    but finite, so that a rule's robustness stays a number one can compare, average and write to
    JSON, and it is continuous: as the closing speed falls to 0, gap / closing grows to ttc_max and
    stays there. A TTC beyond ttc_max counts as ttc_max.

    Touching or overlapping boxes (gap <= 0): TTC = 0, the collision has happened; the margin
    is -t_min. An absent vehicle gives NaN, as every predicate must.
    """
    gap = (b.x - b.hx) - (a.x + a.hx)
    closing = a.vx - b.vx
    t_max = ctx.params["ttc_max"]
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing > 0, np.maximum(gap, 0.0) / closing, np.inf)
    ttc = np.where(gap <= 0, 0.0, np.minimum(ttc, t_max))
    return np.where(np.isnan(gap) | np.isnan(closing), np.nan, ttc - t_min)
