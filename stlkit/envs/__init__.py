"""Rule rewards for the RL ecosystem: standard Gymnasium environments and STL rules inside highway-env.

`import stlkit.envs` registers the closed loop as Gymnasium environments:

- `stlkit/Replay-v0`: replayed traffic, a Discrete manoeuvre action (lane keep/left/right × speed
  level) that the lattice planner turns into a feasible trajectory;
- `stlkit/ReplayContinuous-v0`: the same with a Box action (target lateral offset, target speed);
- `stlkit/ReplayReactive-v0`: the Discrete action among reactive traffic, which starts from the
  recording and then follows IDM + MOBIL, reacting to the ego (`EnvConfig(traffic="reactive")`).

`RuleMonitor(env, rules=..., reward=...)` judges a highway-env environment (highway-v0,
highway-fast-v0) by the rules at every step; `export_episode` writes a monitored episode as a
plain trajectory CSV for `stlkit check`. Needs gymnasium (the `planner` extra); RuleMonitor needs
highway-env (the `highway` extra), the graph state in the Replay envs' info torch (`learning`).
docs/envs.md says which to use for what.
"""

from __future__ import annotations

import gymnasium

__all__ = ["RuleMonitor", "export_episode", "ReplayGym", "RulebookReward", "WindowRules", "to_graph", "register",
           "ENV_IDS"]

ENV_IDS = {"stlkit/Replay-v0": {"action_type": "discrete"},
           "stlkit/ReplayContinuous-v0": {"action_type": "continuous"},
           "stlkit/ReplayReactive-v0": {"action_type": "discrete", "traffic": "reactive"}}


def register() -> None:
    """Register the environments with Gymnasium (done on import; calling it again changes nothing)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="stlkit.envs.replay:ReplayGym", kwargs=kwargs,
                               disable_env_checker=False)


register()


#: The public classes and functions, each loaded from its module on first use: highway-env and the
#: planner are imported only when needed.
_LAZY = {"RuleMonitor": "rule_monitor", "export_episode": "export", "ReplayGym": "replay",
         "RulebookReward": "rulebook_reward", "WindowRules": "window_rules", "to_graph": "graph_info"}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'stlkit.envs' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f"stlkit.envs.{_LAZY[name]}"), name)
