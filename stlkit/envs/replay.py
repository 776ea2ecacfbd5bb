"""The closed loop as a standard Gymnasium environment: `gymnasium.make("stlkit/Replay-v0", ...)`.

`stlkit.planner.sim.ReplayEnv` drives the ego through replayed traffic, but its action is a whole
trajectory and its observation a structured object, so no RL library can drive it. `ReplayGym`
wraps it (it does not change it) with real spaces:

- observation: `stlkit.envs.replay_obs` (Dict of the ego and its K nearest neighbours);
- action: a manoeuvre (`stlkit.envs.maneuvers`: Discrete lane × speed level, or a Box of target
  lateral offset and speed) that the lattice planner turns into a feasible, collision-free
  trajectory, one replanning interval (0.5 s) per step; the planner stays the safety layer;
- info: the ReplayEnv's executed samples, each rule's robustness for the step (the minimum over
  its samples: the step's verdict), the rule-book scores, reward and cost, the collision and whom
  it was with, and the critic's graph state (`info["graph"]`, with `graph=True`).

The other vehicles replay their recording and do not react to the ego: there is no reactive
traffic in the closed loop yet, so no reactive variant is registered.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any, Callable, Sequence

import gymnasium
import numpy as np

from stlkit.envs.collisions import attribute
from stlkit.envs.graph_info import present_now
from stlkit.envs.maneuvers import COMMAND_WEIGHT, ContinuousManeuvers, DiscreteManeuvers, commanded
from stlkit.envs.render import draw
from stlkit.envs.replay_obs import encode, observation_space
from stlkit.envs.rule_choice import choose_rules
from stlkit.envs.rulebook_reward import RulebookReward
from stlkit.planner.lattice import PlannerConfig
from stlkit.planner.plan import Planner
from stlkit.planner.sim import EnvConfig, ReplayEnv
from stlkit.traffic.rulefiles import builtin_params
from stlkit.traffic.training import TrainingScenario
from stlkit.traffic.world import Scenario

__all__ = ["ReplayGym", "default_recording", "load_recordings", "progress_reward", "ACTION_TYPES"]

ACTION_TYPES = ("discrete", "continuous")
REFERENCE_SPEED = 30.0  # [m/s] the speed at which progress pays 1 per step


@cache
def default_recording(seed: int = 0) -> tuple[Scenario, ...]:
    """One generated minute of three-lane traffic with slow trucks (both directions), made once per process."""
    from stlkit.traffic.generator import GeneratorConfig, generate_recording

    return tuple(generate_recording(GeneratorConfig(duration=60.0, seed=seed, density=16.0, slow_trucks=0.5), 1))


def load_recordings(recording) -> list:
    """Scenarios from None (`default_recording`), a highD or plain file, a Scenario, a TrainingScenario,
    or a list of these."""
    if recording is None:
        return list(default_recording())
    if isinstance(recording, (Scenario, TrainingScenario)):
        return [recording]
    if isinstance(recording, (str, Path)):
        from stlkit.traffic.recordings import read_scenarios

        return [s for s in read_scenarios(recording) if s.traffic.num_vehicles]
    return [s for item in recording for s in load_recordings(item)]


def progress_reward(info: dict) -> float:
    """The mean forward speed of the step over 30 m/s, clipped to [0, 1]."""
    return float(np.clip(np.mean(info["ego"]["vx"]) / REFERENCE_SPEED, 0.0, 1.0))


class ReplayGym(gymnasium.Env):
    """Replayed traffic with a manoeuvre action; see the module docstring and docs/envs.md.

    recording: see `load_recordings`. action_type: "discrete" or "continuous". speed_levels [m/s]:
    the discrete speeds. neighbours: K rows of the observation. planner: the safety layer (default:
    the lattice planner at `level`, without rule costs, so that the agent's choices decide the
    rules). rules: the rule names judged (default: the rule book's). reward: a function of the
    step's info (default: `progress + rule_weight·rule_reward - collision_penalty·(collision or
    off road)`). graph: put the critic's graph state in info (needs torch).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, recording=None, action_type: str = "discrete", *,
                 speed_levels: Sequence[float] = DiscreteManeuvers().speed_levels, neighbours: int = 8,
                 planner: Planner | None = None, level: int = 1, config: EnvConfig | None = None,
                 rules: Sequence[str] | None = None, reward: Callable[[dict], float] | None = None,
                 rule_weight: float = 1.0, collision_penalty: float = 10.0, base: float = 10.0,
                 graph: bool = True, command_weight: float = COMMAND_WEIGHT, render_mode: str | None = None,
                 traffic: str | None = None) -> None:
        if action_type not in ACTION_TYPES:
            raise ValueError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        config = config or EnvConfig()
        rule_set, names = choose_rules(rules if rules is not None else config.rules)
        config = EnvConfig(**{**config.__dict__, "rules": names, **({"traffic": traffic} if traffic else {})})
        self.replay = ReplayEnv(load_recordings(recording), planner or Planner(PlannerConfig(level=level)), config,
                                rules=rule_set)
        self.maneuvers = DiscreteManeuvers(tuple(float(v) for v in speed_levels)) if action_type == "discrete" \
            else ContinuousManeuvers()
        self.action_type = action_type
        self.action_space = self.maneuvers.space
        self.neighbours = int(neighbours)
        self.observation_space = observation_space(self.neighbours)
        self.rulebook = RulebookReward.of(rule_set, self.replay.monitor.names, base=base)
        self.reward_fn = reward
        self.rule_weight, self.collision_penalty = float(rule_weight), float(collision_penalty)
        self.command_weight = float(command_weight)
        self.graph = bool(graph)
        if self.graph:
            import stlkit.learning.graph  # noqa: F401  fail here, not at the first step, without torch
        self.render_mode = render_mode
        self.detection_range = float(rule_set.param_values().get("detection_range",
                                                                 builtin_params()["detection_range"]))
        self._obs = None
        self._lane: int | None = None

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._obs, info = self.replay.reset(seed=seed, options=options)
        self._lane = None  # the lane a discrete action heads for: at first the ego's own
        return self._encode(), self._info(info, plan=None)

    def step(self, action):
        """One replanning interval (0.5 s) towards the manoeuvre `action`; None lets the planner choose freely."""
        r = self.replay
        situation = r.situation()
        if action is None:
            plan = r.planner.plan(situation)
        else:
            y, v, self._lane = self.maneuvers.target(action, r.scenario.road, self._obs.ego.y, self._lane)
            plan = commanded(r.planner, y, v, self.command_weight).plan(situation)
        self._obs, _, terminated, truncated, info = r.step(plan.trajectory)
        info = self._info(info, plan)
        reward = self.reward_fn(info) if self.reward_fn is not None else self.default_reward(info)
        return self._encode(), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self._obs is None:
            return None
        pc = self.replay.planner.config
        return draw(self._obs, pc.length, pc.width, self.detection_range)

    # ------------------------------------------------------------------ rewards and info

    def default_reward(self, info: dict) -> float:
        """progress + rule_weight·rule_reward - collision_penalty·(collision or off road)."""
        crash = info["collision"] or info["off_road"]
        return progress_reward(info) + self.rule_weight * info["rule_reward"] - self.collision_penalty * float(crash)

    def _encode(self) -> dict[str, np.ndarray]:
        return encode(self._obs, self.neighbours, self.detection_range, self.replay.config.sensor_range)

    def _info(self, info: dict, plan) -> dict:
        samples = {rule: np.asarray(v, float).copy() for rule, v in info["robustness"].items()}  # (n,) each
        rho = {rule: float(v.min()) for rule, v in samples.items()}
        frames = np.asarray(info["frame"]).copy()
        out = {"t": np.asarray(info["t"]).copy(), "frame": frames,
               "ego": {c: np.asarray(v).copy() for c, v in info["ego"].items()},
               "robustness": rho, "robustness_samples": samples,
               "violated": {rule: bool(v < 0) for rule, v in rho.items()},
               "rulebook_scores": self.rulebook.scores(rho),
               "rule_reward": float(self.rulebook.reward(rho)), "cost": float(self.rulebook.cost(rho)),
               "collision": bool(info["collision"]), "off_road": bool(info["off_road"]),
               "goal_reached": bool(info["goal_reached"]), "termination": info["termination"],
               "fallback": bool(plan is not None and plan.selection.fallback),
               "target": None if plan is None else {"y": float(plan.trajectory.target_d[0]),
                                                    "speed": float(plan.trajectory.target_speed[0])},
               "collision_with": self._attribution(int(frames[-1])) if info["collision"] else [],
               "collisions": list(info["collisions"]), "ego_at_fault": bool(info["ego_at_fault"])}
        if self.graph:
            from stlkit.envs.graph_info import graph_arrays

            out["graph"] = graph_arrays(self.replay, int(frames[-1]))
        return out

    def _attribution(self, k: int) -> list[dict]:
        e, pc = self.replay.ego(k), self.replay.planner.config
        d = present_now(self.replay, k)
        return attribute(e.x, e.y, e.heading, pc.length, pc.width, d.ids, d.x[:, 0], d.y[:, 0], d.heading[:, 0],
                         d.length, d.width)
