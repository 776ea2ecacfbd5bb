"""Units of the rule language: what a written unit means in SI, and the dimension of an expression.

A number or param may carry a unit (`120 km/h`, `2 s`, `5 deg`); its value is converted to SI
when it is used, so every signal and every margin is in m, s, m/s, m/s², rad. Dimensions are
exponents of (length, time, angle). The angle is kept as its own dimension, although SI counts
it as a pure number, so that `heading > 2 m` is caught.

An expression's dimension is one of three kinds:
- a `Dim`: known, e.g. m/s for `x.vx`;
- `FREE`: a plain number (`30`, a param without unit), which fits any dimension in a sum or a
  comparison and is a pure factor in a product (`2 * gap`);
- `UNKNOWN`: an input column, whose unit nobody told us; it fits anything and makes products
  unknown.
"""

from __future__ import annotations

from fractions import Fraction

__all__ = ["FREE", "UNKNOWN", "LENGTH", "TIME", "ANGLE", "SPEED", "ACCELERATION", "NONE", "UNITS", "to_si",
           "DIMENSIONLESS", "dim_of", "describe", "unify", "multiply", "root"]

Dim = tuple[Fraction, Fraction, Fraction]  # exponents of (length [m], time [s], angle [rad])

FREE = "free"
UNKNOWN = "unknown"
Kind = Dim | str  # a Dim, FREE or UNKNOWN

_F = Fraction
LENGTH: Dim = (_F(1), _F(0), _F(0))
TIME: Dim = (_F(0), _F(1), _F(0))
ANGLE: Dim = (_F(0), _F(0), _F(1))
SPEED: Dim = (_F(1), _F(-1), _F(0))
ACCELERATION: Dim = (_F(1), _F(-2), _F(0))
NONE: Dim = (_F(0), _F(0), _F(0))  # a pure number that is not free: a lane index, a ratio

#: Each written unit: (factor to SI, dimension). km/h is 1000 m per 3600 s, so 120 km/h is 33.333… m/s.
UNITS: dict[str, tuple[float, Dim]] = {
    "m": (1.0, LENGTH), "km": (1000.0, LENGTH),
    "s": (1.0, TIME), "ms": (1e-3, TIME),
    "m/s": (1.0, SPEED), "km/h": (1000.0 / 3600.0, SPEED),
    "m/s^2": (1.0, ACCELERATION), "m/s²": (1.0, ACCELERATION),
    "deg": (3.141592653589793 / 180.0, ANGLE), "rad": (1.0, ANGLE),
}


def to_si(value: float, unit: str | None) -> float:
    """A written value in SI units; km/h divides by 3.6 exactly as written (120 km/h = 120 / 3.6)."""
    if unit is None:
        return float(value)
    if unit == "km/h":
        return float(value) / 3.6
    return float(value) * UNITS[unit][0]


#: The unit of a signal that is a pure number (a lane index), as opposed to one of unknown unit.
DIMENSIONLESS = "1"


def dim_of(unit: str | None) -> Kind:
    """The dimension a unit names; a number without unit is FREE."""
    if unit is None:
        return FREE
    return NONE if unit == DIMENSIONLESS else UNITS[unit][1]


def describe(kind: Kind) -> str:
    """A dimension as a unit a reader knows: m, m/s, s, rad, or an explicit product."""
    if kind in (FREE, UNKNOWN):
        return "a plain number" if kind == FREE else "unknown units"
    for name, (_, d) in UNITS.items():
        if d == kind and name not in ("km", "ms", "km/h", "deg", "m/s²"):
            return name
    if kind == NONE:
        return "no unit"
    parts = [f"{sym}^{e}" if e != 1 else sym for sym, e in zip(("m", "s", "rad"), kind) if e != 0]
    return "·".join(parts)


def unify(a: Kind, b: Kind) -> Kind | None:
    """The dimension of a sum or comparison of a and b; None when they do not fit together."""
    if a == UNKNOWN or b == UNKNOWN:
        return b if a == UNKNOWN else a
    if a == FREE:
        return b
    if b == FREE:
        return a
    return a if a == b else None


def multiply(a: Kind, b: Kind, sign: int = 1) -> Kind:
    """The dimension of a * b (sign 1) or a / b (sign -1); a plain number is a pure factor."""
    if a == UNKNOWN or b == UNKNOWN:
        return UNKNOWN
    if a == FREE and b == FREE:
        return FREE
    da = NONE if a == FREE else a
    db = NONE if b == FREE else b
    return tuple(x + sign * y for x, y in zip(da, db))  # type: ignore[return-value]


def root(a: Kind) -> Kind:
    """The dimension of sqrt(a)."""
    if a in (FREE, UNKNOWN):
        return a
    return tuple(x / 2 for x in a)  # type: ignore[return-value]
