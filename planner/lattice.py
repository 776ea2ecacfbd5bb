"""The candidate fan: every combination of end time, target speed and target lateral offset.

Sampling follows the CommonRoad reactive planner's levels: at level ℓ the end times run from
`t_min` to the horizon in steps of 1/(ℓ+1) s (rounded down to whole time steps), and there are
n = 3, 5, 9, 17 samples of target speed and of lateral offset for ℓ = 0, 1, 2, 3. Three things
differ from it. The horizon itself is always an end time, because the longest manoeuvre is the
gentlest lane change. The lateral targets cover the whole carriageway rather than a band around
one reference line: n offsets in every lane, centred on the lane centre and spread as far as the
ego's box stays inside the lane, so lane changes to any lane are part of the fan. And the target
speeds span only what the acceleration limit can reach, with the desired speed among them when it
is within reach.

The road is straight, so the Frenet frame is the road frame: s = x and d = y, and the trajectory
point is the centre of the ego's box. Candidates are generated as one longitudinal set (end time ×
speed) and one lateral set (end time × offset), each evaluated once, and broadcast to their product."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from stlkit.planner.frenet import evaluate, quartic_velocity_keeping, quintic
from stlkit.traffic.world import EGO_LENGTH, EGO_WIDTH, Road

#: Lateral and speed samples per sampling level.
SAMPLES_PER_LEVEL = (3, 5, 9, 17)


@dataclass(frozen=True)
class PlannerConfig:
    """Timing, sampling and vehicle parameters of the planner."""

    dt: float = 0.1  # [s] time step of the candidates
    horizon: float = 2.0  # [s] length of every candidate
    replan_interval: float = 0.5  # [s] how long a chosen candidate is followed before replanning
    level: int = 1  # sampling level 0..3
    t_min: float = 0.4  # [s] shortest end time of a manoeuvre
    speed_range: float = 8.0  # [m/s] target speeds span at most current speed ± this
    lane_margin: float = 0.2  # [m] clearance between the ego's side and the lane bound at the outermost lateral target
    # Ego vehicle (defaults: the BMW 320i of the CommonRoad vehicle models).
    length: float = EGO_LENGTH  # [m]
    width: float = EGO_WIDTH  # [m]
    wheelbase: float = 2.579  # [m]
    # Kinematic limits checked by stlkit.planner.feasibility.
    a_max: float = 11.5  # [m/s²] acceleration and braking limit below the switching speed
    v_switch: float = 7.32  # [m/s] above it the limit falls as a_max·v_switch/v (engine power)
    kappa_max: float = 0.70  # [1/m] curvature limit (steering lock)
    steering_rate_max: float = 0.4  # [rad/s]
    # Fallback when nothing is feasible and collision-free.
    fallback_deceleration: float = 8.0  # [m/s²]

    def __post_init__(self) -> None:
        if self.level not in range(len(SAMPLES_PER_LEVEL)):
            raise ValueError(f"sampling level must be 0..{len(SAMPLES_PER_LEVEL) - 1}, got {self.level}")
        for name in ("horizon", "t_min", "replan_interval"):
            if not _is_multiple(getattr(self, name), self.dt):
                raise ValueError(f"{name} = {getattr(self, name)} s must be a whole multiple of dt = {self.dt} s")
        if not 0 < self.t_min <= self.horizon:
            raise ValueError(f"t_min must lie in (0, horizon], got {self.t_min}")

    @property
    def steps(self) -> int:
        """H, the number of time steps of a candidate (it has H + 1 samples)."""
        return round(self.horizon / self.dt)

    @property
    def times(self) -> np.ndarray:
        """The time grid (H + 1,) [s], relative to the planning instant."""
        return np.arange(self.steps + 1) * self.dt

    def acceleration_limit(self, v):
        """Largest admissible |a| [m/s²] at speed v [m/s]: a_max, falling as a_max·v_switch/|v| above v_switch."""
        v = np.abs(np.asarray(v, dtype=float))
        return np.where(v > self.v_switch, self.a_max * self.v_switch / np.maximum(v, self.v_switch), self.a_max)


def _is_multiple(value: float, dt: float) -> bool:
    return abs(value / dt - round(value / dt)) < 1e-9


@dataclass(frozen=True)
class FrenetState:
    """A vehicle's state in the road frame: position, speed and acceleration along s = x and d = y."""

    s: float  # [m]
    s_d: float  # [m/s]
    s_dd: float  # [m/s²]
    d: float  # [m]
    d_d: float = 0.0  # [m/s]
    d_dd: float = 0.0  # [m/s²]


@dataclass(frozen=True, eq=False)
class Candidates:
    """A batch of B candidate trajectories on the time grid t (H + 1 samples).

    Road-frame positions coincide with Frenet coordinates (x is s, y is d). heading, v, a,
    curvature and yaw_rate are those of the path in the plane: v is the speed along the heading,
    negative when the vehicle would drive backwards; a = dv/dt; yaw_rate = v·curvature.
    """

    t: np.ndarray  # (B, H+1) [s] time since the planning instant
    s: np.ndarray  # (B, H+1) [m]
    s_d: np.ndarray  # (B, H+1) [m/s]
    s_dd: np.ndarray  # (B, H+1) [m/s²]
    s_ddd: np.ndarray  # (B, H+1) [m/s³]
    d: np.ndarray  # (B, H+1) [m]
    d_d: np.ndarray  # (B, H+1) [m/s]
    d_dd: np.ndarray  # (B, H+1) [m/s²]
    d_ddd: np.ndarray  # (B, H+1) [m/s³]
    x: np.ndarray  # (B, H+1) [m] centre of the ego
    y: np.ndarray  # (B, H+1) [m]
    heading: np.ndarray  # (B, H+1) [rad], 0 along the road
    v: np.ndarray  # (B, H+1) [m/s]
    a: np.ndarray  # (B, H+1) [m/s²]
    curvature: np.ndarray  # (B, H+1) [1/m]
    yaw_rate: np.ndarray  # (B, H+1) [rad/s]
    end_time: np.ndarray  # (B,) [s] when the manoeuvre is complete
    target_speed: np.ndarray  # (B,) [m/s]
    target_d: np.ndarray  # (B,) [m]

    def __len__(self) -> int:
        return self.s.shape[0]

    def take(self, index) -> Candidates:
        """The candidates at `index` (an int, a slice, an index array or a (B,) mask), as a batch."""
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        return Candidates(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def state_at(self, b: int, k: int) -> FrenetState:
        """The Frenet state of candidate b at step k: where replanning starts from after following it."""
        return FrenetState(*(float(getattr(self, n)[b, k]) for n in ("s", "s_d", "s_dd", "d", "d_d", "d_dd")))


def end_times(config: PlannerConfig, level: int | None = None) -> np.ndarray:
    """End times (n_T,) [s]: t_min to the horizon in steps of 1/(level+1) s, plus the horizon."""
    level = config.level if level is None else level
    k_min, k_h = round(config.t_min / config.dt), config.steps
    stride = max(1, int(1.0 / ((level + 1) * config.dt) + 1e-9))  # whole time steps, rounded down
    k = np.union1d(np.arange(k_min, k_h + 1, stride), [k_h])
    return k * config.dt


def target_speeds(state: FrenetState, config: PlannerConfig, level: int | None = None,
                  desired: float | None = None) -> np.ndarray:
    """Target speeds (n_v,) [m/s]: evenly spaced around the current speed, which is one of them.

    The span is ±min(speed_range, a_lim·horizon/1.5): a velocity-keeping quartic that starts
    without acceleration peaks at 1.5·Δv/T, so larger changes break the acceleration limit a_lim at
    the current speed whatever the end time. When a desired speed [m/s] lies inside the span, the
    sample nearest to it is moved onto it, so that the ego can settle at that speed instead of
    hunting around it. Targets below zero are raised to zero (standstill); the count stays n so that
    batches of one level always have the same size.
    """
    n = SAMPLES_PER_LEVEL[config.level if level is None else level]
    span = min(config.speed_range, float(config.acceleration_limit(state.s_d)) * config.horizon / 1.5)
    v = state.s_d + np.linspace(-span, span, n)
    if desired is not None and abs(desired - state.s_d) <= span:
        v[np.argmin(np.abs(v - desired))] = desired
    return np.maximum(v, 0.0)


def lateral_targets(road: Road, config: PlannerConfig, level: int | None = None) -> np.ndarray:
    """Target offsets (L·n_d,) [m]: n_d in every lane, centred on the centre line, lane by lane.

    In a lane of width w the offsets span ±((w - ego width)/2 - lane_margin) around the centre, so
    the ego ends every manoeuvre inside one lane (a lane narrower than the ego gets its centre only).
    """
    n = SAMPLES_PER_LEVEL[config.level if level is None else level]
    widths = np.diff(road.bounds)  # (L,)
    spread = np.maximum(0.5 * (widths - config.width) - config.lane_margin, 0.0)  # (L,)
    offsets = np.linspace(-1.0, 1.0, n)  # (n,)
    return (road.centres[:, None] + spread[:, None] * offsets).ravel()


def sample(state: FrenetState, road: Road, config: PlannerConfig = PlannerConfig(), level: int | None = None,
           desired_speed: float | None = None) -> Candidates:
    """The fan of candidates from `state`: n_T end times × n_v speeds × L·n_d lateral targets.

    `level` overrides config.level; `desired_speed` [m/s] becomes one of the target speeds when it
    is within reach (see target_speeds).

    Candidate b = (i_T·n_v + i_v)·n_D + i_D, for end time i_T, target speed i_v and lateral target i_D.
    """
    T = end_times(config, level)  # (nT,)
    v_t = target_speeds(state, config, level, desired_speed)  # (nV,)
    d_t = lateral_targets(road, config, level)  # (nD,)
    t = config.times  # (K,) with K = H + 1
    nT, nV, nD, K = len(T), len(v_t), len(d_t), len(t)

    lon = evaluate(quartic_velocity_keeping(state.s, state.s_d, state.s_dd, v_t[None, :], T[:, None]).reshape(-1, 5),
                   np.repeat(T, nV), t).reshape(4, nT, nV, 1, K)
    lat = evaluate(quintic(state.d, state.d_d, state.d_dd, d_t[None, :], T[:, None]).reshape(-1, 6),
                   np.repeat(T, nD), t).reshape(4, nT, 1, nD, K)
    shape = (nT, nV, nD, K)
    B = nT * nV * nD
    return from_frenet(
        t, *(np.broadcast_to(lon[i], shape).reshape(B, K) for i in range(4)),
        *(np.broadcast_to(lat[i], shape).reshape(B, K) for i in range(4)),
        end_time=np.broadcast_to(T[:, None, None], shape[:3]).reshape(B),
        target_speed=np.broadcast_to(v_t[None, :, None], shape[:3]).reshape(B),
        target_d=np.broadcast_to(d_t[None, None, :], shape[:3]).reshape(B))


def from_frenet(t, s, s_d, s_dd, s_ddd, d, d_d, d_dd, d_ddd, end_time, target_speed, target_d) -> Candidates:
    """Candidates from their Frenet samples (B, K) on the time grid t (K,), adding the planar quantities."""
    heading, v, a, curvature, yaw_rate = planar_kinematics(s_d, s_dd, d_d, d_dd)
    return Candidates(t=np.broadcast_to(t, s.shape), s=s, s_d=s_d, s_dd=s_dd, s_ddd=s_ddd, d=d, d_d=d_d, d_dd=d_dd,
                      d_ddd=d_ddd, x=s, y=d, heading=heading, v=v, a=a, curvature=curvature, yaw_rate=yaw_rate,
                      end_time=end_time, target_speed=target_speed, target_d=target_d)


#: The most the fallback moves sideways per metre it rolls (a heading of about 6° on average).
FALLBACK_SLOPE = 0.1


def brake_in_lane(state: FrenetState, road: Road, config: PlannerConfig = PlannerConfig()) -> Candidates:
    """The emergency manoeuvre, a batch of one: brake to a stop, steering back to the current lane centre.

    Longitudinally a constant deceleration `fallback_deceleration` until standstill, then standing
    still. Laterally a quintic to the centre of the lane that holds the ego's centre now, finished by
    the time the ego stops (rounded up to a sample), so it never slides sideways while standing: the
    heading of a sideways motion at standstill is ±90°, which turns the ego's box across the road.
    The ego moves towards the centre at most FALLBACK_SLOPE of the distance it rolls, so that a slow
    ego, which stops within a metre, does not swerve.
    """
    t = config.times  # (K,)
    v0 = max(state.s_d, 0.0)
    decel = config.fallback_deceleration
    t_stop = v0 / decel  # [s]
    tc = np.minimum(t, t_stop)
    s = state.s + v0 * tc - 0.5 * decel * tc**2
    s_d = np.maximum(v0 - decel * tc, 0.0)
    s_dd = np.where(t < t_stop, -decel, 0.0)
    lane = int(np.clip(road.lane_of(state.d), 0, road.num_lanes - 1))
    steps = np.clip(np.ceil(t_stop / config.dt - 1e-9), 1, config.steps)
    T = steps * config.dt
    reach = FALLBACK_SLOPE * (s[-1] - state.s)  # [m] sideways, at most
    target = state.d + np.clip(road.centres[lane] - state.d, -reach, reach)
    lat = evaluate(quintic(state.d, state.d_d, state.d_dd, target, T)[None, :], np.array([T]), t)  # (4, 1, K)
    return from_frenet(t, s[None], s_d[None], s_dd[None], np.zeros((1, len(t))), *lat,
                       end_time=np.array([T]), target_speed=np.array([0.0]), target_d=np.array([target]))


def planar_kinematics(x_d, x_dd, y_d, y_dd, eps: float = 1e-9):
    """Heading [rad], signed speed v [m/s], a [m/s²], curvature [1/m] and yaw rate [rad/s] of a path.

    From the Cartesian velocity (ẋ, ẏ) and acceleration (ẍ, ÿ), any shape. The vehicle is taken to
    face forwards (ẋ ≥ 0); where ẋ < 0 it drives backwards, v is negative and the heading is that
    of the body, opposite to the motion. At standstill heading, curvature and yaw rate are 0.
    """
    sign = np.where(x_d < 0.0, -1.0, 1.0)
    speed2 = x_d * x_d + y_d * y_d
    v = sign * np.sqrt(speed2)
    moving = speed2 > eps * eps
    # at standstill a rounding residue of the velocity would point the heading anywhere, ±90° included
    heading = np.where(moving, np.arctan2(sign * y_d, sign * x_d), 0.0)
    safe_v = np.where(moving, v, 1.0)
    a = np.where(moving, (x_d * x_dd + y_d * y_dd) / safe_v, x_dd)  # at standstill: starting forwards or backwards
    yaw_rate = np.where(moving, (x_d * y_dd - y_d * x_dd) / np.where(moving, speed2, 1.0), 0.0)
    curvature = np.where(moving, yaw_rate / safe_v, 0.0)
    return heading, v, a, curvature, yaw_rate
