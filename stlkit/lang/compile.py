"""Compile a formula once into a closure that maps a trace to robustness at every sample.

Arrays have time last and any leading batch axes. Each quantified variable is an axis of its
own, just before time, which its quantifier reduces; everything under k quantifiers has shape
(*batch, N1 | 1, ..., Nk | 1, T). Defs are expanded here, by compiling their bodies with their
parameters bound to the caller's vehicles. Interval bounds become sample counts here, so a bound
that is not a whole multiple of dt is reported here.

Absent vehicles are NaN. Quantifiers skip them; temporal operators skip NaN samples as if they
were outside the window, and give NaN only where a window holds samples but none of them was
observed (so an absent vehicle never satisfies a formula vacuously).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from stlkit.errors import StlError, StlTypeError, TraceError
from stlkit.lang import syntax as s
from stlkit.lang import windows as w
from stlkit.lang.allocator import keep_large_arrays_on_heap
from stlkit.lang.functions import FUNCTIONS
from stlkit.lang.registry import NUMBER, Context, Registry, Trace, place, shapes
from stlkit.lang.semantics import EGO, Names, bound_value, check_formula

__all__ = ["OBSERVED", "SATISFIED", "VIOLATED", "END", "Env", "samples", "Evaluator", "compile_formula",
           "compile_open", "robustness", "outer_variable", "nth_largest"]

Fn = Callable[[Context], np.ndarray]

#: How a future operator whose window runs past the end of the trace is judged. OBSERVED (the
#: default) judges it on the samples observed. SATISFIED counts every obligation cut off by the end
#: as met, VIOLATED as broken: the most and the least favourable continuations of the trace,
#: judged through negations (an operator under `!` or left of `->` takes the other side). A
#: verdict that differs between them depends on what happened after the end: it is inconclusive.
OBSERVED, SATISFIED, VIOLATED = "observed", "satisfied", "violated"
END = (OBSERVED, SATISFIED, VIOLATED)


@dataclass(frozen=True)
class Env:
    names: Names
    dt: float
    vars: Mapping[str, int | None]  # variable -> vehicle axis (1-based), None for the ego
    depth: int = 0
    memo: dict = field(default_factory=dict, compare=False)  # shared by every node of one compilation
    end: str = OBSERVED  # how future windows cut off by the end of the trace are judged (see END)
    polarity: int = 1  # +1 under an even number of negations, -1 under an odd one, 0 under <->
    #: The variables bound outside a temporal operator that this node lies under: their vehicles'
    #: values at samples where they are absent can reach the result through the operator.
    windowed: frozenset = frozenset()

    def inner(self, vars: Mapping[str, int | None], depth: int, windowed: frozenset | None = None) -> Env:
        return Env(self.names, self.dt, vars, depth, self.memo, self.end, self.polarity,
                   self.windowed if windowed is None else windowed)

    def flipped(self, polarity: int | None = None) -> Env:
        p = -self.polarity if polarity is None else polarity
        return Env(self.names, self.dt, self.vars, self.depth, self.memo, self.end, p, self.windowed)

    def timed(self) -> Env:
        """The environment of a temporal operator's operands."""
        return Env(self.names, self.dt, self.vars, self.depth, self.memo, self.end, self.polarity,
                   frozenset(self.vars))

    def cut_off(self) -> float | None:
        """The value a future obligation cut off by the end of the trace takes here; None: judge
        it on the samples observed."""
        if self.end == OBSERVED or self.polarity == 0:
            return None
        holds = (self.end == SATISFIED) == (self.polarity > 0)
        return np.inf if holds else -np.inf


class _Shared:
    """A compiled node that may occur more than once in a formula (after def expansion).

    The three traffic conditions of R_I2, for example, share `in_same_lane(x, y) & in_front_of(x,
    y)` over every pair of vehicles. A node met a second time with its free variables on the same
    axes is computed once per evaluation and kept in the evaluation's cache.
    """

    __slots__ = ("fn", "shared")

    def __init__(self, fn: Fn) -> None:
        self.fn, self.shared = fn, False

    def __call__(self, ctx: Context) -> np.ndarray:
        if not self.shared:
            return self.fn(ctx)
        hit = ctx.cache.get(id(self))
        if hit is None:
            hit = ctx.cache[id(self)] = self.fn(ctx)
        return hit


def samples(node, bound: s.Bound, env: Env) -> int | None:
    """A bound [s] as a whole number of samples; None for inf."""
    seconds = bound_value(bound, env.names, node)
    if math.isinf(seconds):
        return None
    k = seconds / env.dt
    if abs(k - round(k)) > 1e-9 * max(1.0, abs(k)):
        span = node.span
        raise StlTypeError(f"interval bound {s.number(seconds)} s is not a whole multiple of dt = "
                           f"{s.number(env.dt)} s ({k:.6g} samples)", line=span and span.line,
                           column=span and span.column)
    return int(round(k))


@dataclass(frozen=True)
class Evaluator:
    """A compiled formula: call it with a `Trace` (or a dict of signal arrays) to get robustness."""

    formula: s.Formula
    dt: float
    params: Mapping[str, float]
    _fn: Fn = field(repr=False)

    def __call__(self, trace: Trace | Mapping[str, np.ndarray], history: Context | None = None,
                 running=None) -> np.ndarray:
        """Robustness at every sample of the trace.

        `history` (from `self.history(trace)`) holds samples just before `trace` that every trace
        of its batch shares: the past operators read them as if they were joined in front, and
        what depends on them alone is computed once per history, however often it is passed. This
        is exact where no past operator's operand looks into the future (`horizon.shares_history`).

        `running` (a `stlkit.lang.running.Running`): the trace is the window of an online monitor
        ending at its newest frame, and unbounded past windows read their running values there.
        """
        if not isinstance(trace, Trace):
            trace = Trace(trace)
        out = np.asarray(self._fn(Context(trace, self.params, history=history, running=running)), dtype=float)
        return np.broadcast_to(out, _batch_shape(trace) + (trace.length,)).copy()

    def history(self, trace: Trace | Mapping[str, np.ndarray]) -> Context:
        """The state of a shared history for `__call__`: its values are kept as they are computed."""
        return Context(trace if isinstance(trace, Trace) else Trace(trace), self.params)


def _batch_shape(trace: Trace) -> tuple[int, ...]:
    batch = [a[:-1] for a in shapes(trace.signals)] + [a[:-2] for a in shapes(trace.others)]
    try:
        return np.broadcast_shapes(*batch) if batch else ()
    except ValueError:
        raise TraceError(f"signals have batch shapes that do not broadcast: {sorted(set(batch))}") from None


def compile_formula(formula: s.Formula | str, dt: float, *, registry: Registry | None = None,
                    params: Mapping[str, float] | None = None, defs: Mapping[str, s.Def] | None = None,
                    signals=None, check: bool = True, end: str = OBSERVED) -> Evaluator:
    """Check `formula` and compile it for traces sampled every `dt` seconds; `end` says how future
    windows cut off by the end of the trace are judged (see END)."""
    if isinstance(formula, str):
        from stlkit.lang.parser import parse_formula

        text = formula
        try:
            return compile_formula(parse_formula(text), dt, registry=registry, params=params, defs=defs,
                                   signals=signals, check=check, end=end)
        except StlError as err:
            raise err.located(text=text) from None
    if not (isinstance(dt, (int, float)) and dt > 0 and math.isfinite(dt)):
        raise StlTypeError(f"dt must be a positive number of seconds, got {dt!r}")
    keep_large_arrays_on_heap()  # the evaluator's temporaries would otherwise be mapped afresh each time
    registry = registry or Registry()
    all_params = {**registry.default_params(), **(params or {})}
    names = Names(registry, all_params, dict(defs or {}), signals)
    if check:
        check_formula(formula, names)
    if end not in END:
        raise StlTypeError(f"end must be one of {', '.join(END)}, got {end!r}")
    fn = _compile(formula, Env(names, float(dt), {EGO: None}, end=end))
    return Evaluator(formula, float(dt), all_params, fn)


def _free(f, seen: dict) -> frozenset[str]:
    """Variables a formula mentions without binding them (calls to defs count their arguments)."""
    key = id(f)
    if key in seen:
        return seen[key][1]
    match f:
        case s.Call(_, args):
            out = frozenset(a.name for a in args if isinstance(a, s.Var))
        case s.Forall(var, body) | s.Exists(var, body):
            out = _free(body, seen) - {var}
        case s.Compare(left, _, right):
            out = _vehicles(left) | _vehicles(right)
        case s.Const():
            out = frozenset()
        case _:
            out = frozenset().union(*(_free(getattr(f, k), seen) for k in ("child", "left", "right", "body")
                                      if hasattr(f, k)))
    seen[key] = (f, out)  # keep f alive so its id stays unique
    return out


def _vehicles(e: s.Expr) -> frozenset[str]:
    """The vehicle variables an expression reads signals of (`x` in `x.vx`; `ego` too)."""
    match e:
        case s.Signal(_, vehicle):
            return frozenset((vehicle,)) if vehicle else frozenset()
        case s.Neg(child):
            return _vehicles(child)
        case s.BinOp(_, left, right):
            return _vehicles(left) | _vehicles(right)
        case s.Func(_, args):
            return frozenset().union(*(_vehicles(a) for a in args))
    return frozenset()


# --------------------------------------------------------------------------- nodes


def _compile(f: s.Formula, env: Env) -> Fn:
    if isinstance(f, (s.Const, s.Compare)):
        return _compile_node(f, env)
    free = _free(f, env.memo.setdefault("free", {}))
    # Polarity decides only how cut-off future windows are judged: judged on what was observed,
    # a subformula under `!` is the same node as outside it.
    polarity = env.polarity if env.end != OBSERVED else 0
    key = (f, tuple(sorted((v, env.vars.get(v, "param")) for v in free)), env.depth, polarity,
           free & env.windowed)
    entry = env.memo.get(key)
    if entry is None:
        entry = env.memo[key] = _Shared(_compile_node(f, env))
    else:
        entry.shared = True
    return entry


def _compile_node(f: s.Formula, env: Env) -> Fn:
    match f:
        case s.Const(value):
            fill = np.inf if value else -np.inf
            return lambda ctx: np.full((1,) * env.depth + (ctx.trace.length,), fill)
        case s.Compare(left, op, right):
            lhs, rhs = _expr(left, env), _expr(right, env)
            sub = (lambda a, b: a - b) if op in (">", ">=") else (lambda a, b: b - a)

            def compare(ctx):
                # inf - inf, 0 * inf, 0 / 0 are NaN (not observed) and overflow is inf, as documented:
                # numpy need not warn about them.
                with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                    return _with_time(sub(lhs(ctx), rhs(ctx)), ctx, env)

            return compare
        case s.Call():
            return _call(f, env)
        case s.Not(child):
            c = _compile(child, env.flipped())
            return lambda ctx: -c(ctx)
        case s.Implies(l, r):
            return _binary(f, _compile(l, env.flipped()), _compile(r, env))
        case s.Iff(l, r):
            return _binary(f, _compile(l, env.flipped(0)), _compile(r, env.flipped(0)))
        case s.And(l, r) | s.Or(l, r):
            return _binary(f, _compile(l, env), _compile(r, env))
        case s.Always() | s.Eventually() | s.Historically() | s.Once():
            return _windowed(f, _compile(f.child, env.timed()), samples(f, f.lo, env), samples(f, f.hi, env),
                             env.cut_off())
        case s.Previous(child):
            c = _compile(child, env.timed())

            def previous(ctx):
                now = c(ctx)
                if ctx.history is None:
                    return _previous(now)
                before = _history_values(c, ctx)[..., -1:]  # (..., 1) the history's last sample
                return _previous(now, before)

            return previous
        case s.Next(child):
            c = _compile(child, env.timed())
            last = env.cut_off()
            last = np.inf if last is None else last
            return lambda ctx: w.shift(c(ctx), 1, last)
        case s.Until() | s.Since():
            return _until(f, _compile(f.left, env.timed()), _compile(f.right, env.timed()), samples(f, f.lo, env),
                          samples(f, f.hi, env), env.cut_off())
        case s.Forall() | s.Exists():
            return _quantifier(f, env)
    raise TypeError(f"not a formula: {f!r}")


def _previous(x: np.ndarray, before: np.ndarray | None = None) -> np.ndarray:
    """P: the previous sample's value, and +inf where there is none: at t = 0, and where the
    previous sample is not observed but this one is (a vehicle's first sample), by the same weak
    convention. `before` (..., 1): the value just before the trace (a shared history's last)."""
    if before is None or before.shape[-1] == 0 or x.shape[-1] == 0:
        prev = w.shift(x, -1, np.inf)
    else:
        shape = np.broadcast_shapes(x.shape, before.shape[:-1] + x.shape[-1:])
        prev = np.empty(shape)
        prev[..., 1:] = x[..., :-1]
        prev[..., :1] = before
    return np.where(np.isnan(prev) & ~np.isnan(x), np.inf, prev)


def _with_time(a, ctx: Context, env: Env) -> np.ndarray:
    """Give constant results their vehicle and time axes, so every node returns (..., T)."""
    a = np.asarray(a, dtype=float)
    if a.ndim < env.depth + 1:
        a = np.broadcast_to(a, (1,) * env.depth + (ctx.trace.length,))
    return a


def _expr(e: s.Expr, env: Env) -> Fn:
    match e:
        case s.Num():
            value = e.si
            return lambda ctx: value
        case s.Signal(name, vehicle):
            if vehicle is None and name in env.names.params:
                value = float(env.names.params[name])
                return lambda ctx: value
            return _signal(name, env.vars[vehicle] if vehicle else None, env)
        case s.Neg(child):
            c = _expr(child, env)
            return lambda ctx: -c(ctx)
        case s.BinOp(op, left, right):
            a, b = _expr(left, env), _expr(right, env)
            ops = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}
            fn = ops[op]
            return lambda ctx: fn(a(ctx), b(ctx))
        case s.Func(name, args):
            apply = FUNCTIONS[name].apply
            parts = [_expr(a, env) for a in args]
            return lambda ctx: apply(*(p(ctx) for p in parts))
    raise TypeError(f"not an expression: {e!r}")


def _signal(name: str, var: int | None, env: Env) -> Fn:
    """Signal `name` of the ego (var None) or of the vehicle on axis `var`, with the current axes.

    A derived signal (the registry's `fn`) is computed from the vehicle's view once per evaluation.
    """
    depth = env.depth
    spec = env.names.registry.signals.get(name)
    if spec is None or spec.fn is None:
        if var is None:
            return lambda ctx: ctx.trace.signal(name, depth)
        return lambda ctx: ctx.trace.view(var, depth)[name]
    fn, key = spec.fn, ("signal", name, var, depth)

    def derived(ctx):
        hit = ctx.cache.get(key)
        if hit is None:
            hit = ctx.cache[key] = fn(ctx, ctx.trace.view(var, depth))
        return hit

    return derived


def conjunction(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """min(x, y), where an unobserved (NaN) operand gives way to an operand that decides alone: a
    violated one (< 0) makes the conjunction violated whatever the other is."""
    out = np.minimum(x, y)  # NaN where either is
    if _observed(out):
        return out
    decided = np.fmin(x, y)  # the observed one where one is NaN
    with np.errstate(invalid="ignore"):
        np.copyto(out, decided, where=decided < 0)
    return out


def disjunction(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """max(x, y), where an unobserved operand gives way to a satisfied one (>= 0)."""
    out = np.maximum(x, y)
    if _observed(out):
        return out
    decided = np.fmax(x, y)
    with np.errstate(invalid="ignore"):
        np.copyto(out, decided, where=decided >= 0)
    return out


def _observed(a: np.ndarray) -> bool:
    """Whether `a` holds no NaN, by one fast sum (a NaN sum may also come from inf - inf: then the
    careful path runs, with the same result)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return not np.isnan(np.add.reduce(a, axis=None))


def _binary(f: s.Formula, a: Fn, b: Fn) -> Fn:
    match f:
        case s.And():
            return lambda ctx: conjunction(a(ctx), b(ctx))
        case s.Or():
            return lambda ctx: disjunction(a(ctx), b(ctx))
        case s.Implies():
            return lambda ctx: disjunction(-a(ctx), b(ctx))
        case s.Iff():
            def iff(ctx):
                x, y = a(ctx), b(ctx)
                return conjunction(disjunction(-x, y), disjunction(-y, x))
            return iff
    raise TypeError(f)


def _nonempty(T: int, lo: int, past: bool) -> np.ndarray:
    """(T,) which samples have a window that is not empty after clipping to the trace."""
    t = np.arange(T)
    return t - lo >= 0 if past else t + lo <= T - 1


def _unseen(valid: np.ndarray, lo: int, hi: int | None, past: bool) -> np.ndarray:
    """Where a window, clipped to the trace, holds no observed sample (empty windows included)."""
    v = valid[..., ::-1] if past else valid
    count = w.window_count(v, lo, hi)
    return (count[..., ::-1] if past else count) == 0


def _observed_mask(valid: np.ndarray, lo: int, hi: int | None, past: bool) -> np.ndarray:
    """Where a non-empty window holds no observed sample (the result there is NaN)."""
    return _unseen(valid, lo, hi, past) & _nonempty(valid.shape[-1], lo, past)


def _cut(T: int, hi: int | None) -> np.ndarray:
    """(T,) which samples have a future window [t + lo, t + hi] that runs past the end."""
    t = np.arange(T)
    return np.ones(T, dtype=bool) if hi is None else t + hi > T - 1


def _history_values(child: Fn, ctx: Context) -> np.ndarray:
    """The child's values over the shared history (..., h), computed once per history."""
    key = ("history", id(child))
    past = ctx.history.cache.get(key)
    if past is None:
        past = ctx.history.cache[key] = np.asarray(child(ctx.history), dtype=float)
    return past


def _joined(child: Fn, ctx: Context) -> tuple[np.ndarray, int]:
    """The child's values over the shared history joined in front of its values over the trace,
    (..., h + T), and h; the history part is computed once per history (kept in its cache)."""
    now = child(ctx)
    if ctx.history is None:
        return now, 0
    past = _history_values(child, ctx)
    shape = np.broadcast_shapes(past.shape[:-1], now.shape[:-1])
    joined = np.concatenate([np.broadcast_to(past, shape + past.shape[-1:]),
                             np.broadcast_to(now, shape + now.shape[-1:])], axis=-1)
    return joined, past.shape[-1]


def _windowed(f: s.Formula, child: Fn, lo: int, hi: int | None, cut_off: float | None = None) -> Fn:
    is_min = isinstance(f, (s.Always, s.Historically))
    past = isinstance(f, (s.Historically, s.Once))
    reduce = w.future_min if is_min else w.future_max
    identity = np.inf if is_min else -np.inf
    # The unobserved rest of a cut-off window, when it is not judged on what was observed.
    pad = None if past or cut_off is None or cut_off == identity else cut_off

    combine = np.minimum if is_min else np.maximum  # two parts of one window

    def run(x: np.ndarray) -> np.ndarray:
        return w.past(reduce, x, lo, hi) if past else reduce(x, lo, hi)

    def in_history(ctx, T: int) -> tuple[np.ndarray, np.ndarray]:
        """The window's part in the shared history for each of the trace's T samples (..., T), and
        where the joined window is not empty but the history part holds no observed sample: both
        depend on the history alone, so they are computed once per history."""
        key = ("history window", id(child), T)
        hit = ctx.history.cache.get(key)
        if hit is None:
            before = _history_values(child, ctx)  # (..., h)
            h, rest = before.shape[-1], before.shape[:-1] + (T,)
            valid = np.concatenate([~np.isnan(before), np.zeros(rest, dtype=bool)], axis=-1)  # (..., h + T)
            values = np.concatenate([np.where(valid[..., :h], before, identity), np.full(rest, identity)], axis=-1)
            blind = _observed_mask(valid, lo, hi, past)[..., h:]
            hit = ctx.history.cache[key] = (run(values)[..., h:], blind)
        return hit

    def observed_after_history(ctx):
        """A past window over the history joined in front of the trace, without joining them: the
        history's part once per history, the trace's part over the trace alone, their min or max
        (exact: either is the same whatever the order of the samples)."""
        now = child(ctx)  # (..., T)
        T = now.shape[-1]
        part, blind = in_history(ctx, T)
        nan = np.isnan(now)
        if nan.any():
            out = combine(run(np.where(nan, identity, now)), part)
            np.copyto(out, np.nan, where=blind & _unseen(~nan, lo, hi, past))
            return out
        out = combine(run(now), part)
        if lo:  # the trace's part of the window is empty at its first lo samples
            np.copyto(out[..., :lo], np.nan, where=blind[..., :lo])
        return out

    key = object()  # this node, for the running values of an online monitor

    def observed(ctx):
        if past and hi is None and ctx.running is not None:
            return ctx.running.window_values(key, child(ctx), lo, is_min)
        if past and ctx.history is not None:
            return observed_after_history(ctx)
        x, h = child(ctx), 0
        nan = np.isnan(x)
        if not nan.any():
            return run(x)[..., h:]
        out = run(np.where(nan, identity, x))
        out[_observed_mask(~nan, lo, hi, past)] = np.nan
        return out[..., h:]

    if pad is None:
        return observed

    def evaluate(ctx):
        out = observed(ctx)
        out[..., _cut(out.shape[-1], hi)] = pad  # min(., -inf) for G, max(., +inf) for F
        return out

    return evaluate


def _until(f: s.Formula, left: Fn, right: Fn, lo: int, hi: int | None, cut_off: float | None = None) -> Fn:
    op = w.since if isinstance(f, s.Since) else w.until
    past = isinstance(f, s.Since)
    # A cut-off until may still be met after the end, if its left side held to the end.
    hopeful = not past and cut_off == np.inf

    def operands(ctx) -> tuple[np.ndarray, np.ndarray, int]:
        if not past or ctx.history is None:
            return *np.broadcast_arrays(left(ctx), right(ctx)), 0
        (phi, h), (psi, _) = _joined(left, ctx), _joined(right, ctx)
        return *np.broadcast_arrays(phi, psi), h

    key = object()  # this node, for the running values of an online monitor

    def evaluate(ctx):
        if past and hi is None and ctx.running is not None:
            return ctx.running.since_values(key, left(ctx), right(ctx), lo)
        phi, psi, h = operands(ctx)
        if h:
            return _evaluate(phi, psi)[..., h:]
        return _evaluate(phi, psi)

    def _evaluate(phi, psi):
        missing = np.isnan(psi)
        phi = np.where(np.isnan(phi), np.inf, phi)
        out = op(phi, np.where(missing, -np.inf, psi), lo, hi)
        if missing.any():
            out[_observed_mask(~missing, lo, hi, past)] = np.nan
        if hopeful:
            to_end = np.minimum.accumulate(phi[..., ::-1], axis=-1)[..., ::-1]  # min of phi over [t, T-1]
            cut = _cut(out.shape[-1], hi)
            out[..., cut] = np.fmax(out[..., cut], to_end[..., cut])
        return out

    return evaluate


def outer_variable(f: s.Forall | s.Exists, names: Names) -> str | None:
    """The one variable besides its own that a quantifier depends on, where its value can be
    computed once for every vehicle and sample of a recording and shared by all egos: the body has
    no temporal operator, no quantifier of its own, and mentions neither the ego nor a param of a
    def bound to it (a bare signal name is the ego's). None for every other quantifier."""
    used: set[str] = set()

    def walk(node, rename: Mapping[str, str]) -> bool:  # False: not shareable
        match node:
            case s.Const():
                return True
            case s.Compare(left, _, right):
                for v in _vehicles(left) | _vehicles(right) | _bare(left, names) | _bare(right, names):
                    used.add(rename.get(v, v))
                return True
            case s.Call(name, args):
                if name in names.defs:
                    d = names.defs[name]
                    return walk(d.body, {p: rename.get(a.name, a.name) for p, a in zip(d.params, args)})
                used.update(rename.get(a.name, a.name) for a in args if isinstance(a, s.Var))
                return True
            case s.Not(child):
                return walk(child, rename)
            case s.And() | s.Or() | s.Implies() | s.Iff():
                return walk(node.left, rename) and walk(node.right, rename)
        return False  # temporal operators and nested quantifiers

    if not walk(f.body, {}):
        return None
    rest = used - {f.var}
    return next(iter(rest)) if len(rest) == 1 and EGO not in rest else None


def _bare(e: s.Expr, names: Names) -> frozenset[str]:
    """{ego} where an expression reads a bare signal name (the ego's; a param's name is a number)."""
    match e:
        case s.Signal(name, None):
            return frozenset() if name in names.params else frozenset((EGO,))
        case s.Neg(child):
            return _bare(child, names)
        case s.BinOp(_, left, right):
            return _bare(left, names) | _bare(right, names)
        case s.Func(_, args):
            return frozenset().union(*(_bare(a, names) for a in args))
    return frozenset()


def _quantifier(f: s.Forall | s.Exists, env: Env) -> Fn:
    axis = env.depth + 1
    inner = env.inner({**env.vars, f.var: axis}, axis)
    body = _compile(f.body, inner)
    n = f.at_least if isinstance(f, s.Exists) else 1
    identity = np.inf if isinstance(f, s.Forall) else -np.inf
    # A value a world computed for all egos at once: the outer vehicle's axis, or None. Only where
    # that vehicle is not seen through a temporal operator, so its absent samples never matter.
    outer = outer_variable(f, env.names)
    outer_axis = env.vars.get(outer) if outer is not None and outer not in env.windowed else None

    def evaluate(ctx):
        if outer_axis is not None and f in ctx.trace.shared:
            return place(ctx.trace.shared[f], outer_axis, env.depth)  # (*batch, 1.., N, ..1, T)
        present = ctx.trace.presence(axis, axis)  # (*batch, 1.., N, T)
        values = np.where(present, body(ctx), identity)
        # fmin / fmax skip the NaN of absent vehicles (and of vehicles the body finds unobserved).
        if isinstance(f, s.Forall):
            return np.fmin.reduce(values, axis=-2, initial=np.inf)
        if n == 1:
            return np.fmax.reduce(values, axis=-2, initial=-np.inf)
        N = values.shape[-2]
        if N < n:
            return np.full(values.shape[:-2] + values.shape[-1:], -np.inf)
        values[np.isnan(values)] = -np.inf
        return nth_largest(values, n)

    return evaluate


def nth_largest(values: np.ndarray, n: int) -> np.ndarray:
    """The n-th largest of `values` (*batch, N, T) along the vehicle axis, ties counted: (*batch, T).

    For the small n of rules (`exists>=3`) the n − 1 largest are taken out one by one, each by one
    pass over the vehicle axis, which is O(n·N) rather than a sort's O(N log N), and 1.8 times
    faster than sorting at N = 35; a partial selection (np.partition) serves larger n.
    """
    N = values.shape[-2]
    if n > 4:
        return np.partition(values, N - n, axis=-2)[..., N - n, :]
    rest = values.copy() if n > 1 else values
    for _ in range(n - 1):
        top = np.argmax(rest, axis=-2)[..., None, :]  # (*batch, 1, T) one of the largest
        np.put_along_axis(rest, top, -np.inf, axis=-2)
    return rest.max(axis=-2)


def _call(f: s.Call, env: Env) -> Fn:
    names = env.names
    if f.name in names.defs:
        d = names.defs[f.name]
        bindings = {p: env.vars[a.name] for p, a in zip(d.params, f.args)}
        windowed = frozenset(p for p, a in zip(d.params, f.args) if a.name in env.windowed)
        body = _compile(d.body, env.inner({EGO: None, **bindings}, env.depth, windowed))
        return body
    spec = names.registry.predicates[f.name]
    args: list = []
    for kind, a in zip(spec.kinds, f.args):
        if kind == NUMBER:
            args.append(a.si if isinstance(a, s.Num) else float(names.params[a.name]))
        else:
            args.append(env.vars[a.name])
    depth = env.depth

    def evaluate(ctx):
        values = [a if isinstance(a, float) else ctx.trace.view(a, depth) for a in args]
        return _with_time(spec.fn(ctx, *values), ctx, env)

    return evaluate


def compile_open(formula: s.Formula, dt: float, variables: tuple[str, ...], *, registry: Registry,
                 params: Mapping[str, float], defs: Mapping[str, s.Def] | None = None) -> Callable[[Trace], np.ndarray]:
    """Compile a formula whose free `variables` are bound to vehicle axes 1..k, outermost first.

    The result maps a trace to an array (*batch, N | 1, ..., T) with one axis per variable: the
    formula's value for every choice of vehicles, before any quantifier reduces them. The
    explanation of a verdict reads which vehicle decided it from here.
    """
    many = compile_open_together([formula], dt, variables, registry=registry, params=params, defs=defs)
    return lambda trace: many(trace)[0]


def compile_open_together(formulas: Sequence[s.Formula], dt: float, variables: tuple[str, ...], *,
                          registry: Registry, params: Mapping[str, float],
                          defs: Mapping[str, s.Def] | None = None) -> Callable[[Trace], list[np.ndarray]]:
    """`compile_open` of several formulas over the same variables in one compilation: a part they
    share (R_I2's three traffic conditions share `in_same_lane(x, y) & in_front_of(x, y)`) is
    computed once per trace for all of them."""
    keep_large_arrays_on_heap()
    names = Names(registry, {**registry.default_params(), **params}, dict(defs or {}))
    env = Env(names, float(dt), {EGO: None, **{v: i + 1 for i, v in enumerate(variables)}}, len(variables))
    fns = [_compile(f, env) for f in formulas]
    all_params = names.params

    def evaluate(trace: Trace) -> list[np.ndarray]:
        ctx = Context(trace, all_params)  # one evaluation: one cache for the shared parts
        return [np.asarray(fn(ctx), dtype=float) for fn in fns]

    return evaluate


def robustness(formula: s.Formula | str, signals: Trace | Mapping[str, np.ndarray], dt: float,
               **options) -> np.ndarray:
    """Robustness of `formula` at every sample of `signals` (arrays with time last)."""
    return compile_formula(formula, dt, **options)(signals)
