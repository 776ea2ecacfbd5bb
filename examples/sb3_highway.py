"""Train a Stable-Baselines3 agent on highway-fast-v0 with and without the STL rule reward.

    pip install stable-baselines3          # not a dependency of stlkit; needs torch (stlkit[learning])
    pip install "stlkit[highway]"          # highway-env
    python examples/sb3_highway.py [--algo dqn|ppo] [--steps 2000] [--episodes 5] [--weight 0.1]

Two agents are trained for the same short budget on the same road (a no-overtaking zone from
x = 250 m to 600 m, so R_I6 has meaning): one on highway-env's own reward, one on highway-env's
reward plus `weight` times the rule-book reward of R_G1 > R_I6 > R_I2 (`RuleMonitor(reward="add")`).
Both are then driven deterministically for `--episodes` episodes under a monitor that leaves the
reward alone, and the table gives, per episode, the steps on which each rule was broken, the
collisions, and highway-env's return.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

RULES = ("R_G1", "R_I2", "R_I6")
ZONE = (300.0, 600.0)  # [m] sign and end sign: the zone starts 50 m before the sign


def make_env(reward: str | None, weight: float):
    import gymnasium
    import highway_env  # noqa: F401  registers highway-fast-v0

    from stlkit.envs import RuleMonitor

    return RuleMonitor(gymnasium.make("highway-fast-v0"), rules=list(RULES), reward=reward, weight=weight,
                       no_overtaking=ZONE)


def train(algo: str, reward: str | None, weight: float, steps: int, seed: int):
    from stable_baselines3 import DQN, PPO

    env = make_env(reward, weight)
    if algo == "dqn":  # the settings highway-env's documentation gives for DQN on this task
        model = DQN("MlpPolicy", env, policy_kwargs=dict(net_arch=[256, 256]), learning_rate=5e-4,
                    buffer_size=15000, learning_starts=200, batch_size=32, gamma=0.8, train_freq=1,
                    gradient_steps=1, target_update_interval=50, exploration_fraction=0.7, seed=seed, verbose=0)
    else:
        model = PPO("MlpPolicy", env, n_steps=256, batch_size=64, gamma=0.8, seed=seed, verbose=0)
    model.learn(total_timesteps=steps)
    return model


def evaluate(model, episodes: int, seed: int) -> dict[str, float]:
    """Per episode: steps breaking each rule, collisions, highway-env's return and length."""
    env = make_env(None, 0.0)
    broken = {r: 0 for r in RULES}
    collisions, ret, length = 0, 0.0, 0
    for k in range(episodes):
        obs, info = env.reset(seed=seed + 1000 + k)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, terminated, truncated, info = env.step(action)
            for rule, bad in info["violated"].items():
                broken[rule] += bad
            collisions += info["collision"]
            ret += r
            length += 1
            done = terminated or truncated
    return {**{r: v / episodes for r, v in broken.items()}, "collisions": collisions / episodes,
            "return": ret / episodes, "steps": length / episodes}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=("dqn", "ppo"), default="dqn")
    p.add_argument("--steps", type=int, default=2000, help="training steps per agent")
    p.add_argument("--episodes", type=int, default=5, help="evaluation episodes per agent")
    p.add_argument("--weight", type=float, default=0.1, help="weight of the rule-book reward")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("this example needs Stable-Baselines3: pip install stable-baselines3", file=sys.stderr)
        return 2
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    warnings.filterwarnings("ignore")
    rows = []
    for label, reward in (("highway-env reward", None), (f"+ {args.weight:g} x rule-book reward", "add")):
        t = time.perf_counter()
        model = train(args.algo, reward, args.weight, args.steps, args.seed)
        rows.append((label, evaluate(model, args.episodes, args.seed), time.perf_counter() - t))
    print(f"{args.algo.upper()}, {args.steps} training steps per agent, {args.episodes} evaluation episodes, "
          f"no-overtaking zone {ZONE[0] - 50:g}-{ZONE[1]:g} m")
    print("| agent | R_G1 steps broken / episode | R_I2 | R_I6 | collisions / episode | highway-env return | "
          "steps / episode | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for label, m, wall in rows:
        print(f"| {label} | {m['R_G1']:.1f} | {m['R_I2']:.1f} | {m['R_I6']:.1f} | {m['collisions']:.2f} | "
              f"{m['return']:.2f} | {m['steps']:.1f} | {wall:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
