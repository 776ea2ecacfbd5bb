"""The textbook robustness semantics, one sample at a time, written from the language reference.

Slow on purpose: the compiled evaluator is checked against this. It works on one unbatched trace:
ego signals (T,), other vehicles (N, T) with NaN where absent, and a predicate registry whose
functions are evaluated on scalars wrapped as 1-element arrays.

Arithmetic is evaluated on Python floats: `x.name` reads vehicle x's signal (NaN where x is
absent), `ego.name` and a bare `name` the ego's (a bare name may be a param instead), numbers are
converted from their unit to SI here, and the functions abs, min, max, sqrt, clip are written out
below, independently of the compiler's tables.
"""

from __future__ import annotations

import math

import numpy as np

from stlkit.lang import syntax as s
from stlkit.lang.registry import NUMBER, Context, Trace

INF = math.inf

#: A written unit's factor to SI (km/h divides by 3.6, as the language reference says).
_TO_SI = {"m": 1.0, "km": 1000.0, "s": 1.0, "ms": 1e-3, "m/s": 1.0, "m/s^2": 1.0, "m/s²": 1.0,
          "deg": math.pi / 180.0, "rad": 1.0}


def si(value: float, unit: str | None) -> float:
    """A number as written, in SI units."""
    if unit is None:
        return float(value)
    if unit == "km/h":
        return float(value) / 3.6
    return float(value) * _TO_SI[unit]


def _nan_in(args) -> bool:
    return any(math.isnan(a) for a in args)


def _min(*args):
    return math.nan if _nan_in(args) else min(args)


def _max(*args):
    return math.nan if _nan_in(args) else max(args)


def _sqrt(a):
    return math.nan if math.isnan(a) or a < 0 else math.sqrt(a)


def _clip(a, lo, hi):
    return _min(_max(a, lo), hi)


#: The functions of the arithmetic on floats; NaN in any argument gives NaN, as does sqrt below 0.
FUNCTIONS = {"abs": abs, "min": _min, "max": _max, "sqrt": _sqrt, "clip": _clip}


class _ScalarView:
    """One vehicle at one sample, attributes as 1-element arrays (so predicates run unchanged)."""

    def __init__(self, values):
        self._values = values

    def __getitem__(self, name):
        return np.array([self._values[name]])

    __getattr__ = __getitem__

    is_ego = False


def _nanless(values, pick, empty):
    vals = [v for v in values if not math.isnan(v)]
    return pick(vals) if vals else empty


class Reference:
    def __init__(self, signals, others=None, present=None, dt=1.0, registry=None, params=None, defs=None,
                 context=None):
        self.signals = {k: np.asarray(v, float) for k, v in signals.items()}
        self.others = {k: np.asarray(v, float) for k, v in (others or {}).items()}
        self.present = present if present is not None else (
            ~np.isnan(next(iter(self.others.values()))) if self.others else None)
        self.T = len(next(iter(self.signals.values())))
        self.N = self.present.shape[0] if self.present is not None else 0
        self.dt = dt
        self.registry = registry
        self.params = dict(params or {})
        if registry is not None:
            self.params = {**registry.default_params(), **self.params}
        self.defs = dict(defs or {})
        self.context = context

    def k(self, b) -> float:
        if isinstance(b, str):
            b = self.params[b]
        return INF if math.isinf(b) else int(round(b / self.dt))

    def rho(self, f, t: int, env: dict) -> float:
        """Robustness of f at sample t; env maps variables to vehicle indices (None = ego)."""
        T = self.T
        match f:
            case s.Const(value):
                return INF if value else -INF
            case s.Compare(left, op, right):
                a, b = self.expr(left, t, env), self.expr(right, t, env)
                return a - b if op in (">", ">=") else b - a
            case s.Call(name, args):
                if name in self.defs:
                    d = self.defs[name]
                    inner = {"ego": None, **{p: env[a.name] for p, a in zip(d.params, args)}}
                    return self.rho(d.body, t, inner)
                spec = self.registry.predicates[name]
                values = []
                for kind, a in zip(spec.kinds, args):
                    if kind == NUMBER:
                        values.append(si(a.value, a.unit) if isinstance(a, s.Num) else float(self.params[a.name]))
                    else:
                        values.append(self.vehicle(env[a.name], t))
                trace = Trace({k: v[..., t:t + 1] for k, v in self.signals.items()}, context=self.context)
                return float(np.asarray(spec.fn(Context(trace, self.params), *values)).reshape(-1)[0])
            case s.Not(c):
                return -self.rho(c, t, env)
            case s.And(l, r):
                return _nanmin2(self.rho(l, t, env), self.rho(r, t, env))
            case s.Or(l, r):
                return _nanmax2(self.rho(l, t, env), self.rho(r, t, env))
            case s.Implies(l, r):
                return _nanmax2(-self.rho(l, t, env), self.rho(r, t, env))
            case s.Iff(l, r):
                a, b = self.rho(l, t, env), self.rho(r, t, env)
                return _nanmin2(_nanmax2(-a, b), _nanmax2(-b, a))
            case s.Always(lo, hi, c) | s.Eventually(lo, hi, c):
                a, b = self.k(lo), self.k(hi)
                window = range(t + a, min(t + b, T - 1) + 1) if t + a <= T - 1 else range(0)
                return self.window(f, [self.rho(c, u, env) for u in window], isinstance(f, s.Always))
            case s.Historically(lo, hi, c) | s.Once(lo, hi, c):
                a, b = self.k(lo), self.k(hi)
                window = range(max(t - b, 0), t - a + 1) if t - a >= 0 else range(0)
                return self.window(f, [self.rho(c, u, env) for u in window], isinstance(f, s.Historically))
            case s.Previous(c):
                if t == 0:
                    return INF
                before = self.rho(c, t - 1, env)
                # Before the first observed sample of a stretch (a vehicle's first): nothing to read, as at t = 0.
                return INF if math.isnan(before) and not math.isnan(self.rho(c, t, env)) else before
            case s.Next(c):
                return self.rho(c, t + 1, env) if t + 1 <= T - 1 else INF
            case s.Until(lo, hi, l, r):
                a, b = self.k(lo), self.k(hi)
                window = range(t + a, min(t + b, T - 1) + 1) if t + a <= T - 1 else range(0)
                return self.until(l, r, [(u, range(t, u)) for u in window], env)
            case s.Since(lo, hi, l, r):
                a, b = self.k(lo), self.k(hi)
                window = range(max(t - b, 0), t - a + 1) if t - a >= 0 else range(0)
                return self.until(l, r, [(u, range(u + 1, t + 1)) for u in window], env)
            case s.Forall(var, body) | s.Exists(var, body):
                values = [self.rho(body, t, {**env, var: n}) for n in range(self.N) if self.present[n, t]]
                values = [v for v in values if not math.isnan(v)]
                if isinstance(f, s.Forall):
                    return min(values) if values else INF
                n = f.at_least
                return sorted(values, reverse=True)[n - 1] if len(values) >= n else -INF
        raise TypeError(f)

    def window(self, f, values, is_min):
        if not values:
            return INF if is_min else -INF
        vals = [v for v in values if not math.isnan(v)]
        if not vals:
            return math.nan
        return min(vals) if is_min else max(vals)

    def until(self, left, right, candidates, env):
        if not candidates:
            return -INF
        best, observed = -INF, False
        for u, between in candidates:
            psi = self.rho(right, u, env)
            if math.isnan(psi):
                continue
            observed = True
            inner = _nanless([self.rho(left, v, env) for v in between], min, INF)
            best = max(best, min(psi, inner))
        return best if observed else math.nan

    def expr(self, e, t, env=None):
        """The value of expression e at sample t; env maps variables to vehicle indices (None = ego)."""
        env = {"ego": None} if env is None else env
        match e:
            case s.Num(v, unit):
                return si(v, unit)
            case s.Signal(name, None) if name in self.params:
                return float(self.params[name])
            case s.Signal(name, None):
                return self.signal(name, None, t)
            case s.Signal(name, vehicle):
                return self.signal(name, env[vehicle], t)
            case s.Neg(c):
                return -self.expr(c, t, env)
            case s.BinOp(op, l, r):
                a, b = self.expr(l, t, env), self.expr(r, t, env)
                if op == "/":
                    with np.errstate(divide="ignore", invalid="ignore"):
                        return float(np.divide(a, b))
                return {"+": a + b, "-": a - b, "*": a * b}[op]
            case s.Func(name, args):
                return float(FUNCTIONS[name](*(self.expr(a, t, env) for a in args)))
        raise TypeError(e)

    def signal(self, name, index, t):
        """Signal `name` of the ego (index None) or of other vehicle `index` at t; NaN where it is absent."""
        if index is not None and not self.present[index, t]:
            return math.nan
        spec = self.registry.signals.get(name) if self.registry is not None else None
        if spec is not None and spec.fn is not None:  # a derived signal, computed from the vehicle
            trace = Trace({k: v[..., t:t + 1] for k, v in self.signals.items()}, context=self.context)
            value = spec.fn(Context(trace, self.params), self.vehicle(index, t))
            return float(np.asarray(value).reshape(-1)[0])
        if index is None:
            return float(self.signals[name][t])
        return float(self.others[name][index, t])

    def vehicle(self, index, t):
        if index is None:
            return _ScalarView({k: v[t] for k, v in self.signals.items()})
        return _ScalarView({k: v[index, t] for k, v in self.others.items()})

    def trace(self, f) -> np.ndarray:
        return np.array([self.rho(f, t, {"ego": None}) for t in range(self.T)])


def _nanmin2(a, b):
    """min; an unobserved (NaN) operand leaves the result to the other only when that one is
    violated (< 0), which decides the conjunction whatever the unobserved one is."""
    if math.isnan(a) and math.isnan(b):
        return math.nan
    if math.isnan(a) or math.isnan(b):
        known = b if math.isnan(a) else a
        return known if known < 0 else math.nan
    return min(a, b)


def _nanmax2(a, b):
    """max; an unobserved operand leaves the result to the other only when that one holds (>= 0)."""
    if math.isnan(a) and math.isnan(b):
        return math.nan
    if math.isnan(a) or math.isnan(b):
        known = b if math.isnan(a) else a
        return known if known >= 0 else math.nan
    return max(a, b)
