"""TD(λ) targets against the textbook λ-return, explained variance, minibatches, and the fit step."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.learning.critic import Critic
from stlkit.learning.graph import Graph, StateBatch, build_graph
from stlkit.learning.td import explained_variance, fit_value, gae, minibatches, next_values
from stlkit.traffic.world import Road
from tests.examples import examples


def lambda_return(r, v, v_next, term, trunc, gamma, lam):
    """G^λ_t by its definition, one step at a time: the (1 - λ)-weighted mix of the n-step returns
    G^(n)_t = r_t + ... + γ^(n-1) r_(t+n-1) + γ^n V(s_(t+n)), up to the end of the episode or the
    rollout, whose last n-step return takes the remaining weight λ^(h-1). A terminated episode
    has no value after its end."""
    T = len(r)
    out = np.zeros(T)
    for t in range(T):
        end = t
        while end < T - 1 and not (term[end] or trunc[end]):
            end += 1
        h = end - t + 1  # steps left in this episode (within the rollout)
        returns = []
        for n in range(1, h + 1):
            last = t + n - 1
            boot = 0.0 if term[last] else v_next[last]
            returns.append(sum(gamma**k * r[t + k] for k in range(n)) + gamma**n * boot)
        weights = [(1 - lam) * lam ** (n - 1) for n in range(1, h)] + [lam ** (h - 1)]
        out[t] = sum(w * g for w, g in zip(weights, returns))
    return out


@settings(max_examples=examples(100))
@given(seed=st.integers(0, 2**32 - 1), T=st.integers(1, 40), lam=st.sampled_from([0.0, 0.5, 0.95, 1.0]),
       gamma=st.sampled_from([0.9, 0.99, 1.0]))
def test_gae_matches_the_textbook_lambda_return(seed, T, lam, gamma):
    rng = np.random.default_rng(seed)
    r, v = rng.normal(size=T), rng.normal(size=T)
    term = rng.random(T) < 0.1
    trunc = ~term & (rng.random(T) < 0.1)
    # V(s_(t+1)) is the next entry, except after the rollout and where an episode was cut off.
    v_next = np.append(v[1:], rng.normal())
    v_next[trunc] = rng.normal(size=trunc.sum())
    adv, ret = gae(r, v, v_next, term, trunc, gamma, lam)
    np.testing.assert_allclose(ret, lambda_return(r, v, v_next, term, trunc, gamma, lam), atol=1e-9)
    np.testing.assert_allclose(adv, ret - v, atol=1e-12)


def test_termination_does_not_bootstrap_and_truncation_does():
    r, v = np.array([1.0, 1.0]), np.array([5.0, 5.0])
    v_next = np.array([10.0, 10.0])
    _, g_term = gae(r, v, v_next, [True, True], [False, False], gamma=0.5, lam=0.0)
    _, g_trunc = gae(r, v, v_next, [False, False], [True, True], gamma=0.5, lam=0.0)
    np.testing.assert_allclose(g_term, [1.0, 1.0])  # nothing after the end
    np.testing.assert_allclose(g_trunc, [1.0 + 0.5 * 10, 1.0 + 0.5 * 10])  # the cut-off state's value


def test_episodes_do_not_leak_into_each_other():
    # Two episodes in one rollout; with λ = 1 each return is its own episode's discounted sum.
    r = np.array([1.0, 2.0, 3.0, 4.0])
    v = np.zeros(4)
    term = np.array([False, True, False, False])
    _, g = gae(r, v, np.zeros(4), term, np.zeros(4, bool), gamma=0.5, lam=1.0)
    np.testing.assert_allclose(g, [1 + 0.5 * 2, 2, 3 + 0.5 * 4, 4])


def test_several_environments_along_trailing_axes():
    rng = np.random.default_rng(0)
    r, v, vn = rng.normal(size=(3, 30, 4))
    term = rng.random((30, 4)) < 0.1
    trunc = ~term & (rng.random((30, 4)) < 0.05)
    _, g = gae(r, v, vn, term, trunc, 0.99, 0.9)
    for e in range(4):
        np.testing.assert_allclose(g[:, e], gae(r[:, e], v[:, e], vn[:, e], term[:, e], trunc[:, e], 0.99, 0.9)[1])


def test_next_values():
    v = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(next_values(v, 9.0), [2, 3, 4, 9])
    np.testing.assert_allclose(next_values(v, 9.0, truncated=[False, True, False, False],
                                           final_values=[0, 7.0, 0, 0]), [2, 7, 4, 9])


def test_explained_variance():
    g = np.array([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(g, g) == 1.0
    assert explained_variance(np.full(4, g.mean()), g) == pytest.approx(0.0)
    assert explained_variance(-g, g) < 0
    assert explained_variance(g + 10.0, g) == pytest.approx(1.0)  # an offset is not variance
    assert explained_variance([1.0, np.nan, 3.0, 4.0], [1.0, 2.0, np.inf, 4.0]) == 1.0  # NaN pairs left out
    assert explained_variance([0.3, 0.3, 0.3], [0.1, 0.1, 0.1]) == 1.0  # constant returns, constant error
    assert explained_variance([0.0, 1.0, 2.0], [0.1, 0.1, 0.1]) == 0.0  # constant returns, varying error
    assert np.isnan(explained_variance([np.nan], [1.0]))


def test_minibatches_cover_every_sample_once_per_epoch():
    batches = list(minibatches(70, batch_size=32, epochs=8, rng=np.random.default_rng(0)))
    assert [len(b) for b in batches] == [32, 32, 6] * 8
    for e in range(8):
        assert sorted(np.concatenate(batches[3 * e:3 * e + 3]).tolist()) == list(range(70))
    again = list(minibatches(70, rng=np.random.default_rng(0)))
    assert all((a == b).all() for a, b in zip(batches, again))


def small_graph(n: int) -> Graph:
    road = Road((0.0, 3.75, 7.5), 0.0, 500.0)
    rng = np.random.default_rng(1)
    return build_graph(StateBatch(road, x=rng.uniform(100, 200, n), y=road.centres[rng.integers(0, 2, n)],
                                  vx=rng.uniform(10, 30, n), vy=0.0, ax=0.0, yaw_rate=0.0, heading=0.0, goal_x=400.0,
                                  goal_y=1.875, other_x=rng.uniform(100, 200, (n, 3)), other_y=1.875, other_vx=20.0,
                                  other_vy=0.0, other_length=4.5, other_width=1.8, other_present=True))


def test_fit_value_takes_clipped_steps():
    torch.manual_seed(0)
    critic = Critic()
    before = torch.cat([p.detach().flatten().clone() for p in critic.parameters()])
    opt = torch.optim.SGD(critic.parameters(), lr=1.0)
    stats = fit_value(critic, small_graph(40), np.full(40, 100.0), opt, clip=1e-3, epochs=1, batch_size=40)
    after = torch.cat([p.detach().flatten() for p in critic.parameters()])
    assert stats["updates"] == 1 and stats["grad_norm"] > 1e-3
    assert (after - before).norm() <= 1e-3 * (1 + 1e-4)  # one SGD step of a gradient clipped to 1e-3


def test_fit_value_lowers_the_loss():
    torch.manual_seed(0)
    critic = Critic()
    g = small_graph(64)
    target = g.ego_attr[:, 1].numpy() * 4.0
    opt = torch.optim.Adam(critic.parameters(), lr=1e-3)
    first = fit_value(critic, g, target, opt, epochs=1)["value_loss"]
    for _ in range(5):
        last = fit_value(critic, g, target, opt)["value_loss"]
    assert last < 0.5 * first


def test_default_discount_and_lambda():
    # With the default γ, a reward one step later counts 0.99 of itself: the λ = 1 return of
    # rewards (0, 1), the episode ending after the second step, is 0.99 at the first step.
    _, g = gae(np.array([0.0, 1.0]), np.zeros(2), np.zeros(2), [False, True], [False, False], lam=1.0)
    np.testing.assert_allclose(g, [0.99, 1.0])
    # The default λ = 0.95 mixes the one-step return 0 + 0.99·V(s_1) and the two-step return 0.99·1:
    # G_0 = 0.05·0.99·V(s_1) + 0.95·0.99, for V(s_1) = 0 and 2.
    _, g = gae(np.array([0.0, 1.0]), np.zeros(2), np.zeros(2), [False, True], [False, False])
    np.testing.assert_allclose(g, [0.95 * 0.99, 1.0])
    _, g = gae(np.array([0.0, 1.0]), np.array([0.0, 2.0]), np.array([2.0, 0.0]), [False, True], [False, False])
    np.testing.assert_allclose(g[0], 0.05 * 0.99 * 2 + 0.95 * 0.99)
