"""The traffic predicates of the interstate rules, as vectorised functions over vehicle views.

Definitions follow the CommonRoad traffic-rule monitor, specialised to a straight road in the
road frame (x forward, y left). Each returns scaled robustness in [-1, 1]: the raw value divided
by the scale of its kind and clipped. A vehicle occupies its bounding box, whose half extents
along x and y are the signals `hx`, `hy` (the recorded box for highD, the box of the rotated
rectangle for a vehicle with a heading, see `stlkit.traffic.traces.extents`).

Every view attribute has the shape of the current quantifier axes, e.g. (*batch, N, 1, T), so
these functions are plain broadcasting numpy and know nothing of batches or vehicles.
"""

from __future__ import annotations

import numpy as np

from stlkit.lang.registry import VEHICLE, Registry, SignalSpec
from stlkit.lang.units import DIMENSIONLESS
from stlkit.traffic.rulefiles import builtin_params
from stlkit.traffic.traces import SIGNALS
from stlkit.traffic.world import Road

__all__ = ["LONGITUDINAL", "LATERAL", "SPEED", "ACCELERATION", "ANGLE", "REGISTRY", "defaults", "predicate",
           "scaled", "front", "rear", "left", "right", "lane", "occupied_span", "dist_to_lanes",
           "in_same_lane", "single_lane", "in_rightmost_lane", "in_front_of", "keeps_safe_distance_prec",
           "cut_in", "left_of", "no_overtaking_sign", "no_overtaking_zones", "drives_faster",
           "drives_with_slightly_higher_speed", "has_congestion_velocity", "has_slow_moving_velocity",
           "has_queue_velocity", "brakes_abruptly", "brakes_abruptly_relative", "keeps_speed_limit",
           "preserves_flow", "in_standstill", "reverses", "makes_u_turn", "in_leftmost_lane",
           "interstate_broad_enough", "close_to_left_bound", "close_to_right_bound", "close_to_vehicle_left",
           "close_to_vehicle_right"]

# Scales [unit] of the four kinds of robustness; raw / scale is clipped to [-1, 1].
LONGITUDINAL = 200.0  # [m]
LATERAL = 20.0  # [m]
SPEED = 69.44  # [m/s] (250 km/h)
ACCELERATION = 10.5  # [m/s²]
ANGLE = np.pi  # [rad]

REGISTRY = Registry(closed=True)


def defaults(*names: str) -> dict[str, float]:
    """The params a predicate reads, with their values in the built-in rule files as defaults."""
    values = builtin_params()
    return {name: values[name] for name in names}


def predicate(*kinds, **options):
    """Register a traffic predicate: scaled into [-1, 1]."""
    return REGISTRY.predicate(*kinds, scaled=True, **options)


def scaled(raw: np.ndarray, scale: float) -> np.ndarray:
    """raw / scale clipped to [-1, 1]; NaN stays NaN. One clip pass is faster than a max and a min."""
    out = np.multiply(raw, 1.0 / scale)
    return np.clip(out, -1.0, 1.0, out=out)


# --------------------------------------------------------------------------- geometry


def _kept(v, key, make):
    """make(), computed once per view of a trace (`View.memo`), or every time for other objects."""
    memo = getattr(v, "memo", None)
    if memo is None:
        return make()
    hit = memo.get(key)
    if hit is None:
        hit = memo[key] = make()
    return hit


def front(v):
    """x + hx: the largest x of v's box [m]."""
    return _kept(v, front, lambda: v.x + v.hx)


def rear(v):
    """x - hx: the smallest x of v's box [m]."""
    return _kept(v, rear, lambda: v.x - v.hx)


def left(v):
    """y + hy: the largest y of v's box [m]."""
    return _kept(v, left, lambda: v.y + v.hy)


def right(v):
    """y - hy: the smallest y of v's box [m]."""
    return _kept(v, right, lambda: v.y - v.hy)


def _road(ctx) -> Road:
    return ctx.world


def lane(ctx, v):
    """Index of the lane that holds the centre of v, 0 = rightmost; -1 right of the road, L left of it."""
    y = v.y
    return np.where(np.isnan(y), np.nan, _road(ctx).lane_of(y))


# --------------------------------------------------------------------------- signals of every vehicle

for _name, _unit in SIGNALS.items():
    REGISTRY.add(SignalSpec(_name, _unit))
for _name, _unit, _fn in (("front", "m", front), ("rear", "m", rear), ("left", "m", left), ("right", "m", right)):
    REGISTRY.add(SignalSpec(_name, _unit, lambda ctx, v, fn=_fn: fn(v), (_fn.__doc__ or "").strip()))
REGISTRY.add(SignalSpec("speed", "m/s", lambda ctx, v: np.hypot(v.vx, v.vy), "hypot(vx, vy)"))
REGISTRY.add(SignalSpec("lane", DIMENSIONLESS, lane, (lane.__doc__ or "").strip()))


def occupied_span(v, road: Road) -> tuple[np.ndarray, np.ndarray]:
    """[lo, hi] [m]: the union of the lanes whose open interval the box of v overlaps."""
    def span():
        first, last = road.occupied_lanes(right(v), left(v))
        top = road.num_lanes - 1  # off the road, the nearest lane: its distance says how far off
        b = road.bounds
        return b[np.minimum(first, top)], b[np.maximum(last, 0) + 1]

    return _kept(v, (occupied_span, id(road)), span)


def dist_to_lanes(v, lo, hi) -> np.ndarray:
    """How far v must move to leave the lanes [lo, hi] (> 0 inside), or minus its gap to them."""
    return np.minimum(hi - right(v), left(v) - lo)


# An absent vehicle's x, y, hx, hy are NaN. searchsorted maps NaN to a lane, but every formula
# below also subtracts the vehicle's own bounds, so its result is NaN as it must be.


def _in_same_lane_raw(ctx, a, b):
    road = _road(ctx)
    lo_b, hi_b = occupied_span(b, road)
    lo_a, hi_a = occupied_span(a, road)
    return np.minimum(dist_to_lanes(a, lo_b, hi_b), dist_to_lanes(b, lo_a, hi_a))


def _single_lane_raw(ctx, a):
    road = _road(ctx)
    b = road.bounds
    lane = np.clip(np.searchsorted(b, a.y, side="right") - 1, 0, road.num_lanes - 1)
    return np.minimum(b[lane + 1] - left(a), right(a) - b[lane])


# --------------------------------------------------------------------------- lateral


@predicate(VEHICLE, VEHICLE)
def in_same_lane(ctx, a, b):
    """a and b share a lane: min(dist(a, lanes(b)), dist(b, lanes(a))). [lateral]

    Symmetric, so computed once per evaluation for both orders (R_G1 asks for in_same_lane(ego, x)
    and, inside cut_in(x, ego), for in_same_lane(x, ego))."""
    cache = getattr(ctx, "cache", None)
    if cache is None or not (hasattr(a, "memo") and hasattr(b, "memo")):
        return scaled(_in_same_lane_raw(ctx, a, b), LATERAL)
    key = (in_same_lane, frozenset((id(a), id(b))))  # the views live as long as the evaluation's trace
    hit = cache.get(key)
    if hit is None:
        hit = cache[key] = scaled(_in_same_lane_raw(ctx, a, b), LATERAL)
    return hit


@predicate(VEHICLE)
def single_lane(ctx, a):
    """a lies within the bounds of the lane of its centre. [lateral]"""
    return scaled(_single_lane_raw(ctx, a), LATERAL)


@predicate(VEHICLE)
def in_rightmost_lane(ctx, a):
    """a occupies lane 0: dist(a, {lane 0}). [lateral]"""
    b = _road(ctx).bounds
    return scaled(dist_to_lanes(a, b[0], b[1]), LATERAL)


# --------------------------------------------------------------------------- longitudinal


@predicate(VEHICLE, VEHICLE)
def in_front_of(ctx, a, b):
    """b is in front of a: rear(b) - front(a). [longitudinal]"""
    return scaled(rear(b) - front(a), LONGITUDINAL)


@predicate(VEHICLE, VEHICLE, params=defaults("a_min", "t_react"))
def keeps_safe_distance_prec(ctx, a, b):
    """a keeps a safe distance behind b: rear(b) - front(a) - d_safe, with
    d_safe = v_a²/(2|a_min|) - v_b²/(2|a_min|) + v_a t_react. [longitudinal]"""
    brake = 2.0 * abs(ctx.params["a_min"])
    d_safe = a.vx ** 2 / brake - b.vx ** 2 / brake + a.vx * ctx.params["t_react"]
    return scaled(rear(b) - front(a) - d_safe, LONGITUDINAL)


@predicate(VEHICLE, VEHICLE)
def cut_in(ctx, a, b):
    """a cuts in front of b: it leaves its single lane, shares b's lane, and moves towards b's side."""
    lateral = scaled(b.y - a.y, LATERAL)
    heading = np.clip(a.heading / ANGLE, -1.0, 1.0)
    towards = np.maximum(np.minimum(lateral, heading), np.minimum(-lateral, -heading))
    return np.minimum(np.minimum(-single_lane(ctx, a), in_same_lane(ctx, a, b)), towards)


@predicate(VEHICLE, VEHICLE)
def left_of(ctx, a, b):
    """a is beside b on its left: min(right(a) - left(b) [lat], front(b) - rear(a), front(a) - rear(b) [lon])."""
    side = scaled(right(a) - left(b), LATERAL)
    overlap = np.minimum(scaled(front(b) - rear(a), LONGITUDINAL), scaled(front(a) - rear(b), LONGITUDINAL))
    return np.minimum(side, overlap)


@predicate(VEHICLE, params=defaults("detection_range"))
def no_overtaking_sign(ctx, a):
    """a is in a no-overtaking zone: from detection_range before a `no_overtaking` sign to the next
    `no_overtaking_end` sign or the end of the road; min(x - start, end - x). [longitudinal]"""
    road = _road(ctx)
    best = np.full(np.shape(a.x), -np.inf)
    for start, end in no_overtaking_zones(road, ctx.params["detection_range"]):
        best = np.maximum(best, np.minimum(a.x - start, end - a.x))
    return scaled(best + 0.0 * a.x, LONGITUDINAL)  # + 0 * x: NaN where a is absent


def no_overtaking_zones(road: Road, detection_range: float) -> list[tuple[float, float]]:
    """(start, end) [m] of each no-overtaking zone of the road."""
    ends = sorted(s.x for s in road.signs if s.kind == "no_overtaking_end")
    zones = []
    for sign in sorted((s for s in road.signs if s.kind == "no_overtaking"), key=lambda s: s.x):
        end = next((e for e in ends if e > sign.x), road.x_max)
        zones.append((sign.x - detection_range, end))
    return zones


# --------------------------------------------------------------------------- speed


@predicate(VEHICLE, VEHICLE)
def drives_faster(ctx, a, b):
    """a is faster than b: v_a - v_b. [speed]"""
    return scaled(a.vx - b.vx, SPEED)


@predicate(VEHICLE, VEHICLE, params=defaults("dv_slightly"))
def drives_with_slightly_higher_speed(ctx, a, b):
    """a is faster than b by at most dv_slightly (5.55 m/s, 20 km/h). [speed]"""
    dv = a.vx - b.vx
    return scaled(np.minimum(dv, ctx.params["dv_slightly"] - dv), SPEED)


@predicate(VEHICLE, params=defaults("v_congestion"))
def has_congestion_velocity(ctx, a):
    """v_a below v_congestion (2.78 m/s, 10 km/h). [speed]"""
    return scaled(ctx.params["v_congestion"] - a.vx, SPEED)


@predicate(VEHICLE, params=defaults("v_slow_moving"))
def has_slow_moving_velocity(ctx, a):
    """v_a below v_slow_moving (8.33 m/s, 30 km/h). [speed]"""
    return scaled(ctx.params["v_slow_moving"] - a.vx, SPEED)


@predicate(VEHICLE, params=defaults("v_queue"))
def has_queue_velocity(ctx, a):
    """v_a below v_queue (16.67 m/s, 60 km/h). [speed]"""
    return scaled(ctx.params["v_queue"] - a.vx, SPEED)


# --------------------------------------------------------------------------- acceleration


@predicate(VEHICLE, params=defaults("a_abrupt"))
def brakes_abruptly(ctx, a):
    """a decelerates harder than |a_abrupt|: a_abrupt - a_a. [acceleration]"""
    return scaled(ctx.params["a_abrupt"] - a.ax, ACCELERATION)


@predicate(VEHICLE, VEHICLE, params=defaults("a_abrupt"))
def brakes_abruptly_relative(ctx, a, b):
    """a decelerates harder than b by more than |a_abrupt|: a_abrupt - (a_a - a_b). [acceleration]"""
    return scaled(ctx.params["a_abrupt"] - (a.ax - b.ax), ACCELERATION)


@predicate(VEHICLE, params=defaults("speed_limit"))
def keeps_speed_limit(ctx, a):
    """v_a at most the speed limit (param speed_limit, default 130 km/h). [speed]"""
    return scaled(ctx.params["speed_limit"] - a.vx, SPEED)


# --------------------------------------------------------------------------- the rest of the interstate rules
# R_G4, R_I1, R_I3 and R_I4 of rules/interstate_more.stl (Maierhofer et al. 2020). Their params are
# written in that file; docs/predicates.md gives each definition and what the road model cannot carry.


@predicate(VEHICLE, params=defaults("speed_limit", "dv_flow"))
def preserves_flow(ctx, a):
    """a is not slower than the road allows by dv_flow (15 m/s) or more: v_a - (speed_limit - dv_flow).

    The paper's v_max is the least of the lane's limit (130 km/h where there is none), the vehicle
    type's and the field of view's; the road model knows only the first (param speed_limit). [speed]"""
    return scaled(a.vx - (ctx.params["speed_limit"] - ctx.params["dv_flow"]), SPEED)


def _speed(v):
    return np.hypot(v.vx, v.vy)


@predicate(VEHICLE, params=defaults("v_standstill"))
def in_standstill(ctx, a):
    """a stands: its speed below v_standstill (0.01 m/s), v_standstill - hypot(vx, vy). [speed]"""
    return scaled(ctx.params["v_standstill"] - _speed(a), SPEED)


@predicate(VEHICLE, params=defaults("v_standstill"))
def reverses(ctx, a):
    """a drives backwards along the road faster than v_standstill: -v_standstill - vx. [speed]"""
    return scaled(-ctx.params["v_standstill"] - a.vx, SPEED)


@predicate(VEHICLE, params=defaults("u_turn", "v_standstill"))
def makes_u_turn(ctx, a):
    """a moves with its heading turned from the road's direction by u_turn (pi/2) or more:
    min(|heading| - u_turn [angle], speed - v_standstill [speed]).

    The speed part is why a standing vehicle makes no U-turn: heading is the angle of the velocity
    (highD, the generator), which a vehicle at rest does not have (highD's -0.0 reads as pi)."""
    turned = np.abs(np.arctan2(np.sin(a.heading), np.cos(a.heading)))  # in [0, pi], whatever the wrap
    return np.minimum(scaled(turned - ctx.params["u_turn"], ANGLE), -in_standstill(ctx, a))


@predicate(VEHICLE)
def in_leftmost_lane(ctx, a):
    """a occupies the leftmost lane L-1: dist(a, {lane L-1}). [lateral]"""
    b = _road(ctx).bounds
    return scaled(dist_to_lanes(a, b[-2], b[-1]), LATERAL)


@predicate(VEHICLE, params=defaults("min_interstate_width"))
def interstate_broad_enough(ctx, a):
    """The carriageway is wide enough for an emergency corridor where a is: width - min_interstate_width
    (7 m). The road has one width along its section: the span of all its lanes. [lateral]"""
    b = _road(ctx).bounds
    return scaled((b[-1] - b[0]) - ctx.params["min_interstate_width"] + 0.0 * a.y, LATERAL)  # NaN where absent


def _centre_lane_bounds(ctx, a) -> tuple[np.ndarray, np.ndarray]:
    """Right and left bound [m] of the lane holding a's centre (the nearest lane off the road)."""
    road = _road(ctx)
    b = road.bounds
    lane = np.clip(np.searchsorted(b, a.y, side="right") - 1, 0, road.num_lanes - 1)
    return b[lane], b[lane + 1]


@predicate(VEHICLE, params=defaults("d_lane_border"))
def close_to_left_bound(ctx, a):
    """a's left side lies within d_lane_border (0.2 m) of the left bound of its centre lane:
    d_lane_border - |bound - left(a)|. [lateral]"""
    _, hi = _centre_lane_bounds(ctx, a)
    return scaled(ctx.params["d_lane_border"] - np.abs(hi - left(a)), LATERAL)


@predicate(VEHICLE, params=defaults("d_lane_border"))
def close_to_right_bound(ctx, a):
    """a's right side lies within d_lane_border (0.2 m) of the right bound of its centre lane:
    d_lane_border - |right(a) - bound|. [lateral]"""
    lo, _ = _centre_lane_bounds(ctx, a)
    return scaled(ctx.params["d_lane_border"] - np.abs(right(a) - lo), LATERAL)


def _beside(a, b):
    """How far the boxes of a and b overlap along x [m]: hx_a + hx_b - |x_a - x_b| (> 0 side by side)."""
    return a.hx + b.hx - np.abs(a.x - b.x)


@predicate(VEHICLE, VEHICLE, params=defaults("d_vehicle_side"))
def close_to_vehicle_left(ctx, a, b):
    """b is beside a, its right side within d_vehicle_side (0.5 m) of a's left side:
    min(d_vehicle_side - |right(b) - left(a)| [lat], hx_a + hx_b - |x_a - x_b| [lon])."""
    side = scaled(ctx.params["d_vehicle_side"] - np.abs(right(b) - left(a)), LATERAL)
    return np.minimum(side, scaled(_beside(a, b), LONGITUDINAL))


@predicate(VEHICLE, VEHICLE, params=defaults("d_vehicle_side"))
def close_to_vehicle_right(ctx, a, b):
    """b is beside a, its left side within d_vehicle_side (0.5 m) of a's right side:
    min(d_vehicle_side - |right(a) - left(b)| [lat], hx_a + hx_b - |x_a - x_b| [lon])."""
    side = scaled(ctx.params["d_vehicle_side"] - np.abs(right(a) - left(b)), LATERAL)
    return np.minimum(side, scaled(_beside(a, b), LONGITUDINAL))


# --------------------------------------------------------------------------- lane types (R_I5)


def _occupies_lanes(ctx, a, lanes: np.ndarray) -> np.ndarray:
    """How far a's box reaches into the nearest of these lanes [m] (> 0: it occupies one of them);
    -inf where the road has none of them, NaN where a is absent."""
    b = _road(ctx).bounds
    if not len(lanes):
        return np.where(np.isnan(a.y), np.nan, -np.inf)
    return np.max([dist_to_lanes(a, b[i], b[i + 1]) for i in lanes], axis=0)  # a loop over a road's few lanes


@predicate(VEHICLE)
def on_access_ramp(ctx, a):
    """a occupies a lane of type accessRamp: max over those lanes of dist(a, {lane}); never on a
    road without lane types (highD). [lateral]"""
    return scaled(_occupies_lanes(ctx, a, _road(ctx).lanes_of_type("accessRamp")), LATERAL)


@predicate(VEHICLE)
def on_main_carriageway(ctx, a):
    """a occupies a lane of type mainCarriageWay (every lane of a road without lane types):
    max over those lanes of dist(a, {lane}). [lateral]"""
    return scaled(_occupies_lanes(ctx, a, _road(ctx).lanes_of_type("mainCarriageWay")), LATERAL)


@predicate(VEHICLE)
def main_carriageway_right_lane(ctx, a):
    """a occupies the rightmost lane of the main carriageway: dist(a, {that lane}). [lateral]"""
    return scaled(_occupies_lanes(ctx, a, _road(ctx).lanes_of_type("mainCarriageWay")[:1]), LATERAL)
