"""STL traffic rules inside highway-env: a Gymnasium wrapper that judges the ego at every step.

Each step `RuleMonitor` reads highway-env's road and vehicles once into arrays in stlkit's road
frame (`stlkit.envs.highway_frame`), pushes them into a bounded history (as long as the rules'
past operators reach back, `WindowRules.capacity`), evaluates every rule at the newest sample
(`stlkit.envs.window_rules`, stlkit's own evaluator as `stlkit check` uses it) and reports, in
`info`, each rule's robustness, the rule-book scores and reward (`stlkit.envs.rulebook_reward`), a
constrained-RL cost and the collision. The reward can take the rule-book reward in
(`reward="add"` or `"replace"`, times `weight`).

The monitor samples once per environment step, so its dt is 1 / policy_frequency (1 s in
highway-v0): the rules' intervals must be whole multiples of it (R_G1's t_c = 3 s is). The whole
episode is kept too (`record=True`), so that `episode()` / `stlkit.envs.export_episode` can write it
as a plain trajectory CSV for `stlkit check`, which then reports the same robustness frame by frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import gymnasium
import numpy as np

from stlkit.envs.collisions import attribute
from stlkit.envs.highway_frame import HighwayRoad, road_frame, signs_of, vehicle_rows
from stlkit.envs.rule_choice import RulesArg, choose_rules
from stlkit.envs.rulebook_reward import RulebookReward
from stlkit.envs.snapshots import History, Snapshot, to_traffic
from stlkit.envs.window_rules import WindowRules
from stlkit.lang.program import RuleSet
from stlkit.traffic.world import Scenario

__all__ = ["RuleMonitor", "EGO_ID", "REWARD_MODES"]

#: The ego's vehicle id in `info`, the history and the exported file; the others get 2, 3, ... in
#: the order they are first seen.
EGO_ID = 1
REWARD_MODES = (None, "add", "replace")


class _VehicleIds:
    """Stable integer ids for highway-env's vehicle objects, which have none of their own."""

    def __init__(self) -> None:
        self._ids: dict[int, int] = {}
        self._keep: list[Any] = []  # holds the objects, so that no id() is reused within an episode

    def of(self, vehicles: list[Any]) -> np.ndarray:
        out = np.empty(len(vehicles), np.int64)
        for k, v in enumerate(vehicles):  # the one pass over the vehicle list per step
            key = id(v)
            if key not in self._ids:
                self._ids[key] = EGO_ID + len(self._ids)
                self._keep.append(v)
            out[k] = self._ids[key]
        return out


class RuleMonitor(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """Judge the ego of a highway-env environment by STL rules at every step.

    rules: rule names (default: the rules of the rule book, R_G1, R_I6, R_I2), a RuleSet, or rule
    files; `rule_set` the rule set the names are in (default: the built-in rules, R_G2 and R_G3 too).
    reward: None (unchanged), "add" (reward + weight·rule_reward) or "replace" (weight·rule_reward).
    rulebook, base: the ranks and weights of the rule-book reward (see `RulebookReward`).
    params: rule params [SI]. no_overtaking: X0, (X0, X1) or a list of them [m, highway-env x]: a
    no-overtaking sign at X0 (its zone starts detection_range = 50 m before it) ended at X1.
    speed_limit [m/s]: the road's limit, and R_G3's `speed_limit` param. record: keep the whole
    episode for `episode()`. max_history [s]: the cap on unbounded past operators.
    """

    def __init__(self, env: gymnasium.Env, rules: RulesArg = None, reward: str | None = None, weight: float = 1.0, *,
                 rule_set: RuleSet | str | None = None, rulebook: str | None = None,
                 params: Mapping[str, float] | None = None, no_overtaking=None, speed_limit: float | None = None,
                 base: float = 10.0, record: bool = True, max_history: float = 10.0, margin: float = 0.5) -> None:
        gymnasium.utils.RecordConstructorArgs.__init__(  # so that env.spec can recreate the wrapped stack
            self, rules=rules, reward=reward, weight=weight, rule_set=rule_set, rulebook=rulebook, params=params,
            no_overtaking=no_overtaking, speed_limit=speed_limit, base=base, record=record, max_history=max_history,
            margin=margin)
        gymnasium.Wrapper.__init__(self, env)
        if reward not in REWARD_MODES:
            raise ValueError(f"reward must be one of {REWARD_MODES}, got {reward!r}")
        self.rule_set, self.names = choose_rules(rules, rule_set)
        self.reward_mode, self.weight, self.margin, self.record_episode = reward, float(weight), float(margin), record
        self.signs = signs_of(no_overtaking)
        self.speed_limit = None if speed_limit is None else float(speed_limit)
        self.params = dict(params or {})
        if self.speed_limit is not None and "speed_limit" in self.rule_set.params:
            self.params.setdefault("speed_limit", self.speed_limit)
        self.rulebook = RulebookReward.of(self.rule_set, self.names, rulebook, base)
        self.max_history = float(max_history)
        self.rules: WindowRules | None = None  # compiled at the first reset, for the env's dt
        self.frame: HighwayRoad | None = None
        self.history: History | None = None
        self.log: list[Snapshot] = []

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.restart()
        return obs, self._info(info, self.record())

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        rho = self.record()
        info = self._info(info, rho)
        if self.reward_mode == "add":
            reward = float(reward) + self.weight * info["rule_reward"]
        elif self.reward_mode == "replace":
            reward = self.weight * info["rule_reward"]
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ the monitor

    @property
    def dt(self) -> float:
        """[s] one environment step: 1 / policy_frequency."""
        return 1.0 / float(self.env.unwrapped.config["policy_frequency"])

    @property
    def road(self):
        """The episode's road in stlkit's frame, with the signs and the speed limit."""
        return self.frame.road

    def restart(self) -> None:
        """Start a new episode's record on the current road (reset calls it; a test may, to build a
        situation by hand)."""
        if self.rules is None or abs(self.rules.dt - self.dt) > 1e-12:
            self.rules = WindowRules(self.rule_set, self.names, self.dt, self.params, self.max_history)
        self.frame = road_frame(self.env.unwrapped.road, self.signs, self.speed_limit)
        self.history = History(self.rules.capacity)
        self.log = []
        self._ids = _VehicleIds()

    def record(self) -> dict[str, float]:
        """Read the road now as the next sample and judge it: {rule: robustness at this sample}."""
        u = self.env.unwrapped
        ego = u.vehicle
        vehicles = [ego] + [v for v in u.road.vehicles if v is not ego]
        snap = self.frame.snapshot(self._ids.of(vehicles), vehicle_rows(vehicles))
        self.history.push(snap)
        if self.record_episode:
            self.log.append(snap)
        self._window = self.history.window()  # ids sorted: the ego (id 1) is row 0
        return self.rules(self._window, 0, self.frame.road)

    def episode(self) -> Scenario:
        """The recorded episode as a Scenario (sample k = the state after step k, 0 = after reset)."""
        if not self.log:
            raise RuntimeError("nothing recorded: call reset() first (and keep record=True)")
        source: dict[str, Any] = {"highway_env": getattr(self.env.unwrapped.spec, "id", None) or
                                  type(self.env.unwrapped).__name__, "ego_id": EGO_ID, "dt": self.dt}
        if self.speed_limit is not None:  # what `stlkit check` reads R_G3's speed limit from
            source["recording_meta"] = {"speedLimit": self.speed_limit}
        return Scenario(self.frame.road, to_traffic(self.log, self.dt), source)

    def export(self, csv_path: str | Path) -> Path:
        """`stlkit.envs.export_episode(self, csv_path)`: the episode as a plain CSV for `stlkit check`."""
        from stlkit.envs.export import export_episode

        return export_episode(self, csv_path)

    def _info(self, info: dict, rho: dict[str, float]) -> dict:
        ego = self.env.unwrapped.vehicle
        crashed = bool(getattr(ego, "crashed", False))
        scores = self.rulebook.scores(rho)  # (K,)
        cost = float(self.rulebook.cost(rho, scores))
        out = dict(info)
        out.update({
            "frame": self.history.count - 1, "ego_id": EGO_ID,
            "robustness": dict(rho),
            "violated": {r: bool(v < 0) for r, v in rho.items()},
            "rulebook_scores": scores,
            "rule_reward": -cost,
            "cost": self.weight * cost,
            "collision": crashed,
            "collision_with": self._attribution() if crashed else [],
        })
        return out

    def _attribution(self) -> list[dict]:
        w = self._window
        rows = np.flatnonzero(w.present[:, -1])[1:]  # the others present now (row 0 is the ego)
        return attribute(w.x[0, -1], w.y[0, -1], w.heading[0, -1], w.length[0], w.width[0], w.ids[rows],
                         w.x[rows, -1], w.y[rows, -1], w.heading[rows, -1], w.length[rows], w.width[rows], self.margin)
