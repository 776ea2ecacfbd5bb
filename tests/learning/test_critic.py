"""The critic: the layer against a per-node oracle, invariances, gradients everywhere, and a quick fit."""

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.learning.critic import Critic, MaxConv, evaluate
from stlkit.learning.graph import StateBatch, build_graph
from stlkit.learning.td import explained_variance, fit_value, make_optimizer
from tests.examples import examples
from tests.learning.test_graph import ROAD
from tests.learning.test_graph import ordinary_traffic as traffic


def reference_conv(conv: MaxConv, h: torch.Tensor, edge_index: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    """The layer's formula node by node: tanh(max_j W[h_i ‖ h_j ‖ e_ij] + b + R h_i + c), max of nothing = 0."""
    out = []
    for i in range(len(h)):
        into = (edge_index[1] == i).nonzero().squeeze(1)
        msgs = [conv.message(torch.cat([h[i], h[edge_index[0, k]], e[k]])) for k in into]
        agg = torch.stack(msgs).amax(0) if msgs else torch.zeros(conv.message.out_features)
        out.append(torch.tanh(agg + conv.root(h[i])))
    return torch.stack(out)


def test_layer_matches_its_formula_node_by_node():
    torch.manual_seed(0)
    g = build_graph(traffic(np.random.default_rng(0), 3, 6))
    keep = g.edge_index[1] != 1  # node 1 loses its neighbours
    ei, ea = g.edge_index[:, keep], g.edge_attr[keep]
    for conv, h in [(MaxConv(5, 7, 80), g.x), (MaxConv(80, 7, 80), torch.randn(g.num_nodes, 80))]:
        with torch.no_grad():
            fast = conv(h, h, ei[0], ei[1], ea)
            torch.testing.assert_close(fast, reference_conv(conv, h, ei, ea), atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(fast[1], torch.tanh(conv.root(h[1])))  # no neighbours: its own features


def test_only_the_egos_receptive_field_is_computed_and_it_changes_nothing():
    torch.manual_seed(1)
    critic = Critic()
    g = build_graph(traffic(np.random.default_rng(1), 20))
    with torch.no_grad():
        full = critic.readout(critic.embed_nodes(g)[g.ego_index], g.ego_attr)
        torch.testing.assert_close(critic(g), full, atol=1e-5, rtol=1e-5)


def test_the_receptive_field_graph_gives_the_same_values():
    torch.manual_seed(1)
    critic = Critic()
    s = traffic(np.random.default_rng(7), 30)
    cut = build_graph(s, hops=3)
    assert cut.edge_index.shape[1] < 0.8 * build_graph(s).edge_index.shape[1]
    with torch.no_grad():
        torch.testing.assert_close(critic(cut), critic(build_graph(s)), atol=1e-5, rtol=1e-5)


def test_layers_are_registered_as_parameters():
    critic = Critic()
    names = {n.split(".")[0] + "." + n.split(".")[1] for n, _ in critic.named_parameters() if n.startswith("convs")}
    assert names == {"convs.0", "convs.1", "convs.2"}
    conv_params = sum(p.numel() for p in critic.convs.parameters())
    assert conv_params == (17 * 80 + 80 + 5 * 80 + 80) + 2 * (167 * 80 + 80 + 80 * 80 + 80)


def test_every_parameter_receives_a_gradient():
    torch.manual_seed(2)
    critic = Critic()
    g = build_graph(traffic(np.random.default_rng(2), 64))
    loss = torch.nn.functional.mse_loss(critic(g), torch.randn(64))
    loss.backward()
    for name, p in critic.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_the_ego_hears_the_traffic():
    """V changes when a vehicle that only reaches the ego through the message passing changes."""
    torch.manual_seed(3)
    s = traffic(np.random.default_rng(3), 32)
    faster = StateBatch(**{**s.__dict__, "other_vx": s.other_vx + 5.0})
    critic = Critic()
    assert np.abs(evaluate(critic, s) - evaluate(critic, faster)).min() > 0


@settings(max_examples=examples(20))
@given(seed=st.integers(0, 2**32 - 1), B=st.integers(1, 5), M=st.integers(0, 12))
def test_permuting_the_other_vehicles_does_not_change_v(seed, B, M):
    rng = np.random.default_rng(seed)
    s = traffic(rng, B, M)
    perm = np.argsort(rng.random((B, M)), axis=1)  # a different order in every state
    shuffled = StateBatch(s.road, **{k: (np.take_along_axis(np.asarray(v), perm, 1) if k.startswith("other_") else v)
                                     for k, v in s.__dict__.items() if k != "road"})
    torch.manual_seed(seed % 1000)
    critic = Critic()
    np.testing.assert_allclose(evaluate(critic, shuffled), evaluate(critic, s), atol=1e-5)


def test_batched_values_equal_one_by_one():
    torch.manual_seed(4)
    critic = Critic()
    s = traffic(np.random.default_rng(4), 8)
    one = [evaluate(critic, StateBatch(s.road, **{k: np.asarray(v)[b:b + 1] for k, v in s.__dict__.items()
                                                  if k != "road"}))[0] for b in range(8)]
    np.testing.assert_allclose(evaluate(critic, s), one, atol=1e-5)


def test_evaluate_returns_numpy_values_without_gradients():
    critic = Critic()
    s = traffic(np.random.default_rng(5), 5)
    v = evaluate(critic, s)
    assert isinstance(v, np.ndarray) and v.shape == (5,) and v.dtype == np.float64
    assert all(p.grad is None for p in critic.parameters())
    assert evaluate(critic, traffic(np.random.default_rng(5), 0)).shape == (0,)


def test_a_linear_value_is_learnt_in_a_few_rounds():
    """A value that is a linear function of the state (speed, lane, gaps ahead) is fitted to EV > 0.9
    within 15 rounds of two epochs (seeded: it takes 6 here), whatever the machine's speed."""
    torch.manual_seed(6)
    s = traffic(np.random.default_rng(6), 256)
    g = build_graph(s)
    ahead = np.where(s.other_present & (s.other_x > s.x[:, None]) & (s.other_x < s.x[:, None] + 50), 1.0, 0.0)
    target = 3.0 * (s.vx - 20) / 10 - 2.0 * ROAD.lane_of(s.y) + 0.5 * ahead.sum(1)  # (256,)
    critic = Critic()
    opt = make_optimizer(critic)
    rng = np.random.default_rng(0)
    ev = -np.inf
    for _ in range(15):
        fit_value(critic, g, target, opt, epochs=2, rng=rng)
        with torch.no_grad():
            ev = explained_variance(critic(g).numpy(), target)
        if ev > 0.9:
            break
    assert ev > 0.9, ev
