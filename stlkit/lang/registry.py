"""Predicates, signals and the traces they read: the extension point where a world plugs into the language.

A trace is the ego's signals, shape (*batch, T), plus optionally the other vehicles' signals,
shape (*batch, N, T), NaN where a vehicle is absent. Inside k nested quantifiers, every array
has k vehicle axes before time: (*batch, N1, ..., Nk, T), with size 1 on the axes of variables it
does not mention, so predicates are plain broadcasting numpy expressions over `View`s.

A predicate declares its name, its argument kinds ("vehicle" or "number"), the `param`s it reads
with their defaults, and a vectorised function `fn(ctx, *args)`; vehicle arguments arrive as
`View`s, number arguments as floats, and `ctx` gives the trace and the params.

A signal is a quantity every vehicle has, written `v.name` (or `name` for the ego). Its spec gives
its unit, so that the checks can refuse `x.x > 2 s`; a derived signal also has a function
`fn(ctx, v)` that computes it from the vehicle's view (the traffic world derives `speed` from
`vx` and `vy`); the others are read from the trace.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from stlkit.errors import StlError, TraceError

__all__ = ["VEHICLE", "NUMBER", "RegistryError", "PredicateSpec", "SignalSpec", "Registry", "LazySignals",
           "shapes", "Trace", "View", "lift", "place", "Context"]

VEHICLE, NUMBER = "vehicle", "number"


class RegistryError(StlError):
    """A predicate or signal is registered twice, or with a unit the language does not know."""


@dataclass(frozen=True)
class PredicateSpec:
    name: str
    kinds: tuple[str, ...]  # one per argument: VEHICLE or NUMBER
    fn: Callable[..., np.ndarray]
    doc: str = ""
    params: Mapping[str, float] = field(default_factory=dict)  # params it reads, with defaults
    scaled: bool = False  # its robustness is scaled into [-1, 1] (the traffic predicates are)


@dataclass(frozen=True)
class SignalSpec:
    name: str
    unit: str | None  # a unit of stlkit.lang.units.UNITS; None when it has none (an input column)
    fn: Callable[..., np.ndarray] | None = None  # derived: fn(ctx, view); None: read from the trace
    doc: str = ""


@dataclass
class Registry:
    """The names a formula may use: predicates and signals.

    A `closed` registry knows every signal a trace will offer (plus the input's own columns, which
    the checks are told about); an open one lets any bare name through to the trace.
    """

    predicates: dict[str, PredicateSpec] = field(default_factory=dict)
    signals: dict[str, SignalSpec] = field(default_factory=dict)
    closed: bool = False

    def add(self, spec: PredicateSpec | SignalSpec) -> PredicateSpec | SignalSpec:
        """Register a predicate or a signal; a name may be registered once, as one or the other."""
        if spec.name in self.predicates or spec.name in self.signals:
            kind = "predicate" if spec.name in self.predicates else "signal"
            raise RegistryError(f"{spec.name!r} is registered twice (already a {kind})")
        table = self.predicates if isinstance(spec, PredicateSpec) else self.signals
        table[spec.name] = spec
        return spec

    def signal(self, unit: str | None = None, *, name: str | None = None):
        """Decorator: register `fn(ctx, v)` as a derived signal `v.NAME` in `unit` (see stlkit.lang.units)."""
        from stlkit.lang.units import DIMENSIONLESS, UNITS

        if unit is not None and unit not in UNITS and unit != DIMENSIONLESS:
            raise RegistryError(f"unknown unit {unit!r}; the units are {', '.join(UNITS)} and "
                                f"{DIMENSIONLESS!r} for a pure number")

        def register(fn: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
            self.add(SignalSpec(name or fn.__name__, unit, fn, (fn.__doc__ or "").strip()))
            return fn

        return register

    def merged(self, other: Registry) -> Registry:
        """A new registry with the names of both; a name in both is an error."""
        out = Registry(dict(self.predicates), dict(self.signals), self.closed or other.closed)
        for spec in list(other.predicates.values()) + list(other.signals.values()):
            out.add(spec)
        return out

    def predicate(self, *kinds: str, name: str | None = None, params: Mapping[str, float] | None = None,
                  scaled: bool = False):
        """Decorator: register `fn(ctx, *args)` as a predicate with the given argument kinds.

        `scaled` says that its robustness is scaled into [-1, 1] like the traffic predicates'; a
        rule made only of scaled predicates is reported clipped to that range.
        """

        def register(fn: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
            self.add(PredicateSpec(name or fn.__name__, tuple(kinds), fn, (fn.__doc__ or "").strip(),
                                   dict(params or {}), scaled))
            return fn

        return register

    def default_params(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for spec in self.predicates.values():
            out.update(spec.params)
        return out


class LazySignals(Mapping):
    """Signals of one shape, each computed on first use and kept.

    A recording offers every column of its input as a signal, but a rule reads only a few: cutting
    all of them out for every ego would cost more than the rule.
    """

    def __init__(self, makers: Mapping[str, Callable[[], np.ndarray]], shape: tuple[int, ...]) -> None:
        self.makers, self.shape, self._done = dict(makers), tuple(shape), {}

    def __getitem__(self, name: str) -> np.ndarray:
        hit = self._done.get(name)
        if hit is None:
            hit = self._done[name] = np.asarray(self.makers[name](), dtype=float)
        return hit

    def __contains__(self, name: object) -> bool:  # without computing the signal
        return name in self.makers

    def __iter__(self) -> Iterator[str]:
        return iter(self.makers)

    def __len__(self) -> int:
        return len(self.makers)


def _arrays(signals: Mapping[str, np.ndarray] | None) -> Mapping[str, np.ndarray]:
    if isinstance(signals, LazySignals):
        return signals
    return {k: np.asarray(v, dtype=float) for k, v in (signals or {}).items()}


def shapes(signals: Mapping[str, np.ndarray]) -> set[tuple[int, ...]]:
    """The shapes of a mapping of signals, without computing lazy ones."""
    if isinstance(signals, LazySignals):
        return {signals.shape} if len(signals) else set()
    return {v.shape for v in signals.values()}


class Trace:
    """Signals of the ego (*batch, T) and, optionally, of the other vehicles (*batch, N, T).

    `context` carries whatever else the predicates of a world need (a road, for example). `shared`
    holds the values (N, T), for these vehicles and samples, of quantifiers that a world computed
    once for many traces (`stlkit.lang.compile.outer_variable`), keyed by the quantifier's node.
    """

    def __init__(self, signals: Mapping[str, np.ndarray], others: Mapping[str, np.ndarray] | None = None,
                 present: np.ndarray | None = None, context: Any = None,
                 shared: Mapping[Any, np.ndarray] | None = None) -> None:
        self.signals = _arrays(signals)
        self.others = _arrays(others)
        self.context = context
        self.shared = shared or {}
        if present is None and self.others:
            first = next(iter(self.others.values()))
            present = ~np.isnan(first)
        self.present = None if present is None else np.asarray(present, dtype=bool)
        lengths = {s[-1] for s in shapes(self.signals) | shapes(self.others)}
        if len(lengths) > 1:
            raise TraceError(f"signals disagree in length: {sorted(lengths)} samples")

    @property
    def length(self) -> int:
        for group in (self.signals, self.others):
            for s in shapes(group):
                return s[-1]
        raise TraceError("the trace holds no signals")

    def signal(self, name: str, depth: int) -> np.ndarray:
        """Ego signal `name`, lifted to `depth` vehicle axes: (*batch, 1 * depth, T)."""
        return _ego_signal(self.signals, name, depth)

    def presence(self, axis: int, depth: int) -> np.ndarray:
        """Which other vehicles are present, on vehicle axis `axis` (1 = outermost) of `depth`."""
        if self.present is None:
            raise TraceError("the formula quantifies over vehicles, but the trace holds no other vehicles")
        return place(self.present, axis, depth)

    def view(self, var: int | None, depth: int) -> View:
        """The vehicle a variable stands for: None for the ego, else its vehicle axis (1-based).

        One view per (var, depth) and trace: what is read or derived through it is kept, so that
        the predicates of every rule evaluated on the trace share it."""
        views = self.__dict__.setdefault("_views", {})
        hit = views.get((var, depth))
        if hit is None:
            hit = views[(var, depth)] = View(self.signals, self.others, var, depth)
        return hit


def _ego_signal(signals: Mapping[str, np.ndarray], name: str, depth: int) -> np.ndarray:
    if name not in signals:
        import difflib

        close = difflib.get_close_matches(name, list(signals), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else f"; the trace has {sorted(signals)}"
        raise TraceError(f"unknown signal {name!r}{hint}")
    return lift(signals[name], depth)


class View:
    """Attributes of one vehicle argument, as arrays aligned with the current vehicle axes.

    `memo` keeps what is derived from them (a box's edges, the lanes it occupies) under a key of
    the deriving function's choice: a trace's signals do not change, so neither do these. A view
    holds the trace's signals, not the trace, which holds the view: no reference cycle keeps a
    trace's arrays alive after its last use."""

    __slots__ = ("signals", "others", "var", "depth", "memo")

    def __init__(self, signals: Mapping[str, np.ndarray], others: Mapping[str, np.ndarray], var: int | None,
                 depth: int) -> None:
        self.signals, self.others, self.var, self.depth, self.memo = signals, others, var, depth, {}

    def __getitem__(self, name: str) -> np.ndarray:
        hit = self.memo.get(name)
        if hit is None:
            hit = self.memo[name] = self._read(name)
        return hit

    def _read(self, name: str) -> np.ndarray:
        if self.var is None:
            return _ego_signal(self.signals, name, self.depth)
        if name not in self.others:
            raise TraceError(f"the other vehicles have no signal {name!r}")
        return place(self.others[name], self.var, self.depth)

    __getattr__ = __getitem__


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
    #: The samples just before the trace, shared by every trace of a batch (the executed history
    #: of a planner's candidates): past operators read it; see `stlkit.lang.compile.Evaluator`.
    history: Context | None = field(default=None, repr=False)
    #: The running values of unbounded past windows when a trace is evaluated one newest frame
    #: at a time (`stlkit.lang.running.Running`, an online monitor's); None: the trace is whole.
    running: Any = field(default=None, repr=False)

    @property
    def world(self) -> Any:
        return self.trace.context

