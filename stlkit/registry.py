"""Predicates and the traces they read: the extension point where a world plugs into the language.

A trace is the ego's signals, shape (*batch, T), plus optionally the other vehicles' signals,
shape (*batch, N, T), NaN where a vehicle is absent. Inside k nested quantifiers, every array
has k vehicle axes before time: (*batch, N1, ..., Nk, T), with size 1 on the axes of variables it
does not mention, so predicates are plain broadcasting numpy expressions over `View`s.

A predicate declares its name, its argument kinds ("vehicle" or "number"), the `param`s it reads
with their defaults, and a vectorised function `fn(ctx, *args)`; vehicle arguments arrive as
`View`s, number arguments as floats, and `ctx` gives the trace and the params.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from stlkit.errors import TraceError

VEHICLE, NUMBER = "vehicle", "number"


@dataclass(frozen=True)
class PredicateSpec:
    name: str
    kinds: tuple[str, ...]  # one per argument: VEHICLE or NUMBER
    fn: Callable[..., np.ndarray]
    doc: str = ""
    params: Mapping[str, float] = field(default_factory=dict)  # params it reads, with defaults

    @property
    def arity(self) -> int:
        return len(self.kinds)


@dataclass
class Registry:
    """The names a formula may use: predicates, and (optionally) a closed set of signal names."""

    predicates: dict[str, PredicateSpec] = field(default_factory=dict)
    signals: frozenset[str] | None = None  # None: any name, checked against the trace at evaluation

    def add(self, spec: PredicateSpec) -> PredicateSpec:
        if spec.name in self.predicates:
            raise ValueError(f"predicate {spec.name!r} is registered twice")
        self.predicates[spec.name] = spec
        return spec

    def predicate(self, *kinds: str, name: str | None = None, params: Mapping[str, float] | None = None):
        """Decorator: register `fn(ctx, *args)` as a predicate with the given argument kinds."""

        def register(fn: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
            self.add(PredicateSpec(name or fn.__name__, tuple(kinds), fn, (fn.__doc__ or "").strip(),
                                   dict(params or {})))
            return fn

        return register

    def default_params(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for spec in self.predicates.values():
            out.update(spec.params)
        return out


class Trace:
    """Signals of the ego (*batch, T) and, optionally, of the other vehicles (*batch, N, T).

    `context` carries whatever else the predicates of a world need (a road, for example).
    """

    def __init__(self, signals: Mapping[str, np.ndarray], others: Mapping[str, np.ndarray] | None = None,
                 present: np.ndarray | None = None, context: Any = None) -> None:
        self.signals = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
        self.others = {k: np.asarray(v, dtype=float) for k, v in (others or {}).items()}
        self.context = context
        if present is None and self.others:
            first = next(iter(self.others.values()))
            present = ~np.isnan(first)
        self.present = None if present is None else np.asarray(present, dtype=bool)
        shapes = {v.shape[-1] for v in self.signals.values()} | {v.shape[-1] for v in self.others.values()}
        if len(shapes) > 1:
            raise TraceError(f"signals disagree in length: {sorted(shapes)} samples")

    @property
    def length(self) -> int:
        for v in list(self.signals.values()) + list(self.others.values()):
            return v.shape[-1]
        raise TraceError("the trace holds no signals")

    def signal(self, name: str, depth: int) -> np.ndarray:
        """Ego signal `name`, lifted to `depth` vehicle axes: (*batch, 1 * depth, T)."""
        if name not in self.signals:
            import difflib

            close = difflib.get_close_matches(name, list(self.signals), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; the trace has {sorted(self.signals)}"
            raise TraceError(f"unknown signal {name!r}{hint}")
        return lift(self.signals[name], depth)

    def presence(self, axis: int, depth: int) -> np.ndarray:
        """Which other vehicles are present, on vehicle axis `axis` (1 = outermost) of `depth`."""
        if self.present is None:
            raise TraceError("the formula quantifies over vehicles, but the trace holds no other vehicles")
        return place(self.present, axis, depth)

    def view(self, var: int | None, depth: int) -> View:
        """The vehicle a variable stands for: None for the ego, else its vehicle axis (1-based)."""
        return View(self, var, depth)


class View:
    """Attributes of one vehicle argument, as arrays aligned with the current vehicle axes."""

    __slots__ = ("trace", "var", "depth")

    def __init__(self, trace: Trace, var: int | None, depth: int) -> None:
        self.trace, self.var, self.depth = trace, var, depth

    def __getitem__(self, name: str) -> np.ndarray:
        if self.var is None:
            return self.trace.signal(name, self.depth)
        if name not in self.trace.others:
            raise TraceError(f"the other vehicles have no signal {name!r}")
        return place(self.trace.others[name], self.var, self.depth)

    __getattr__ = __getitem__

    @property
    def is_ego(self) -> bool:
        return self.var is None


def lift(a: np.ndarray, depth: int) -> np.ndarray:
    """(*batch, T) -> (*batch, 1 * depth, T)."""
    return a.reshape(a.shape[:-1] + (1,) * depth + a.shape[-1:]) if depth else a


def place(a: np.ndarray, axis: int, depth: int) -> np.ndarray:
    """(*batch, N, T) -> (*batch, 1.., N at vehicle axis `axis`, ..1, T) with `depth` vehicle axes."""
    before, after = axis - 1, depth - axis
    return a.reshape(a.shape[:-2] + (1,) * before + a.shape[-2:-1] + (1,) * after + a.shape[-1:])


@dataclass(frozen=True)
class Context:
    """What a predicate function sees besides its arguments, and the cache of one evaluation."""

    trace: Trace
    params: Mapping[str, float]
    cache: dict = field(default_factory=dict, repr=False)

    @property
    def world(self) -> Any:
        return self.trace.context


#: The registry of the core language: plain signal atoms, no predicates.
def core_registry() -> Registry:
    return Registry()
