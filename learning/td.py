"""Value targets from on-policy rollouts, and the regression step that fits the critic to them.

The critic learns V(s) from rollouts that the planner drives with the current critic as its cost,
by TD(λ): targets are λ-returns computed with generalised advantage estimation (GAE, Schulman et
al. 2016), which mix one-step TD targets (λ = 0) and Monte-Carlo returns (λ = 1).

Episode ends come in two kinds, and mixing them up biases every value near an end:
- terminated (goal reached, collision, left the road): the episode is over, nothing follows, so
  the target does not bootstrap;
- truncated (time limit, end of the recording): the episode was cut off, the state still had a
  future, so the target bootstraps from the value of the state it was cut off in.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch

from stlkit.learning.args import Args
from stlkit.learning.critic import Critic
from stlkit.learning.graph import Graph

# The defaults are the trainer's (`stlkit.learning.args`), written once there.
GAMMA, LAMBDA, EPOCHS, BATCH_SIZE = Args.gamma, Args.lam, Args.epochs, Args.batch_size
LEARNING_RATE, WEIGHT_DECAY, MAX_GRAD_NORM = Args.lr, Args.weight_decay, Args.max_grad_norm


def next_values(values: np.ndarray, last_value: np.ndarray | float, truncated: np.ndarray | None = None,
                final_values: np.ndarray | None = None) -> np.ndarray:
    """V(s_{t+1}) for every step t of a rollout, shape (T, ...) like `values`.

    It is the next step's value, `last_value` (the value of the state after the rollout) at the
    end, and at a truncated step `final_values[t]`, the value of the state the episode was cut
    off in: the next entry of `values` belongs to the reset state of a new episode. Terminated
    steps may hold anything, since `gae` does not bootstrap from them.
    """
    values = np.asarray(values, dtype=float)
    nxt = np.concatenate([values[1:], np.asarray(last_value, dtype=float)[None] * np.ones_like(values[:1])])
    if truncated is not None:
        nxt = np.where(np.asarray(truncated, dtype=bool), np.asarray(final_values, dtype=float), nxt)
    return nxt


def gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray, terminated: np.ndarray,
        truncated: np.ndarray, gamma: float = GAMMA, lam: float = LAMBDA) -> tuple[np.ndarray, np.ndarray]:
    """Advantages and λ-return targets of a rollout, each shaped like `rewards`.

    All inputs have shape (T, ...): time first, then any number of parallel environments.
    Step t took s_t to s_{t+1} with reward r_t; `terminated[t]` / `truncated[t]` say the episode
    ended with that step; `next_values[t]` is V(s_{t+1}) (see `next_values`).

        δ_t = r_t + γ (1 - terminated_t) V(s_{t+1}) - V(s_t)
        A_t = δ_t + γ λ (1 - done_t) A_{t+1},   done_t = terminated_t or truncated_t
        G_t = A_t + V(s_t)

    The recursion is one backward loop over the T steps, each step vectorised over environments.
    """
    r, v, v_next = (np.asarray(a, dtype=float) for a in (rewards, values, next_values))
    term = np.asarray(terminated, dtype=bool)
    done = term | np.asarray(truncated, dtype=bool)
    delta = r + gamma * np.where(term, 0.0, v_next) - v  # (T, ...)
    carry = gamma * lam * ~done  # (T, ...) how much of A_{t+1} flows into A_t
    adv = np.empty_like(delta)
    acc = np.zeros_like(delta[0])
    for t in range(len(delta) - 1, -1, -1):
        acc = delta[t] + carry[t] * acc
        adv[t] = acc
    return adv, adv + v


def explained_variance(values: np.ndarray, returns: np.ndarray) -> float:
    """1 - Var(G - V) / Var(G): 1 for a perfect critic, 0 for one no better than a constant.

    Pairs with a NaN are left out. When the returns do not vary, there is nothing to explain:
    the result is 1 if the predictions are off by at most a constant and 0 otherwise, rather
    than a division by zero. NaN only when no pair is left.
    """
    v, g = np.asarray(values, dtype=float).ravel(), np.asarray(returns, dtype=float).ravel()
    ok = np.isfinite(v) & np.isfinite(g)
    if not ok.any():
        return float("nan")
    v, g = v[ok], g[ok]
    var_g, var_res = np.var(g), np.var(g - v)
    tiny = (1e-12 * max(np.max(np.abs(g)), np.max(np.abs(v)), 1e-30)) ** 2  # round-off of a constant
    if var_g <= tiny:
        return 1.0 if var_res <= tiny else 0.0
    return float(1.0 - var_res / var_g)


def minibatches(n: int, batch_size: int = BATCH_SIZE, epochs: int = EPOCHS,
                rng: np.random.Generator | None = None) -> Iterator[np.ndarray]:
    """Index arrays of minibatches over n samples: `epochs` shuffled passes, the last batch of a
    pass smaller when batch_size does not divide n."""
    rng = rng if rng is not None else np.random.default_rng()
    for _ in range(epochs):
        order = rng.permutation(n)
        for start in range(0, n, batch_size):
            yield order[start:start + batch_size]


def make_optimizer(critic: Critic, lr: float = LEARNING_RATE, weight_decay: float = WEIGHT_DECAY) -> torch.optim.Adam:
    """Adam with L2 weight decay, as the critic is trained."""
    return torch.optim.Adam(critic.parameters(), lr=lr, weight_decay=weight_decay)


def fit_value(critic: Critic, graph: Graph, targets: np.ndarray | torch.Tensor, optimizer: torch.optim.Optimizer,
              clip: float | None = MAX_GRAD_NORM, *, epochs: int = EPOCHS, batch_size: int = BATCH_SIZE,
              rng: np.random.Generator | None = None) -> dict[str, float]:
    """One critic update: regress V on the targets over minibatches of the rollout's states.

    `graph` holds the rollout's B states (e.g. `Graph.cat` of the graph of each step) and
    `targets` (B,) their λ-returns. Each minibatch takes one optimizer step on the mean squared
    error, with the gradient norm clipped to `clip` (None: no clipping). Returns the mean loss,
    the mean gradient norm before clipping, and the number of steps.
    """
    device = next(critic.parameters()).device
    graph = graph.to(device)
    targets = torch.as_tensor(np.asarray(targets, dtype=np.float32), device=device)
    critic.train()
    losses, norms = [], []
    for idx in minibatches(graph.num_graphs, batch_size, epochs, rng):
        v = critic(graph.subset(idx))  # (b,)
        loss = torch.nn.functional.mse_loss(v, targets[torch.as_tensor(idx, device=device)])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        norm = torch.nn.utils.clip_grad_norm_(critic.parameters(), clip if clip is not None else float("inf"))
        optimizer.step()
        losses.append(loss.item())
        norms.append(float(norm))
    return {"value_loss": float(np.mean(losses)) if losses else float("nan"),
            "grad_norm": float(np.mean(norms)) if norms else float("nan"),
            "updates": float(len(losses))}
