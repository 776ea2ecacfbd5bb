"""The functions of the rule language's arithmetic: abs, min, max, sqrt, clip.

Each has its number of arguments, its vectorised numpy form, and the rule for its result's unit
(min, max and clip need arguments of one unit; sqrt halves the unit's exponents). sqrt of a
negative value is NaN, which the language reads as "not observed" (docs/language.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from stlkit.lang import units as u

__all__ = ["Function", "FUNCTIONS", "result_unit"]


@dataclass(frozen=True)
class Function:
    name: str
    min_args: int
    max_args: int | None  # None: any number from min_args
    apply: Callable[..., np.ndarray]
    same_unit: bool  # every argument must have one unit, which is the result's
    doc: str

    def arity(self) -> str:
        if self.max_args == self.min_args:
            return f"{self.min_args} argument" + ("s" if self.min_args != 1 else "")
        return f"at least {self.min_args} arguments"


def _min(*a):
    return np.minimum.reduce(np.broadcast_arrays(*a))


def _max(*a):
    return np.maximum.reduce(np.broadcast_arrays(*a))


def _sqrt(a):
    with np.errstate(invalid="ignore"):
        return np.sqrt(a)


def _clip(a, lo, hi):
    return np.minimum(np.maximum(a, lo), hi)


FUNCTIONS: dict[str, Function] = {f.name: f for f in (
    Function("abs", 1, 1, np.abs, True, "abs(e): the absolute value"),
    Function("min", 2, None, _min, True, "min(e1, e2, ...): the smallest argument"),
    Function("max", 2, None, _max, True, "max(e1, e2, ...): the largest argument"),
    Function("sqrt", 1, 1, _sqrt, False, "sqrt(e): the square root; NaN (not observed) below 0"),
    Function("clip", 3, 3, _clip, True, "clip(e, lo, hi): e limited to [lo, hi]"),
)}


def result_unit(f: Function, kinds: list[u.Kind]) -> u.Kind | None:
    """The unit of f's result from its arguments' units; None when they do not fit together."""
    if f.name == "sqrt":
        return u.root(kinds[0])
    out: u.Kind | None = kinds[0]
    for k in kinds[1:]:
        out = u.unify(out, k)
        if out is None:
            return None
    return out
