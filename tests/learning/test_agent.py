"""The critic as the planner's cost: batched values equal one-by-one values of the same states, and
those states are the ones the trainer learns from."""

import numpy as np
import pytest
import torch

from stlkit.errors import DataError
from stlkit.learning.agent import CriticCost, load_critic_cost
from stlkit.learning.checkpoint import save_checkpoint
from stlkit.learning.critic import Critic, evaluate
from stlkit.learning.graph import StateBatch, build_graph
from stlkit.learning.train import executed_states
from stlkit.planner.lattice import PlannerConfig, sample
from stlkit.planner.plan import baseline
from stlkit.planner.sim import EnvConfig, ReplayEnv
from stlkit.traffic.generator import GeneratorConfig
from tests.recordings import generated


@pytest.fixture(scope="module")
def critic():
    torch.manual_seed(0)
    return Critic(value_scale=100.0).eval()


@pytest.fixture(scope="module")
def env():
    traffic = generated(GeneratorConfig(duration=60.0, seed=5, density=20.0, slow_trucks=0.5), 1)
    env = ReplayEnv(traffic, baseline(), EnvConfig(time_limit=15.0))
    env.reset(seed=2)
    for _ in range(4):  # some history, and traffic around the ego
        env.step(None)
    return env


@pytest.fixture(scope="module")
def fan(env):
    situation = env.situation()
    return sample(situation.state, situation.road, env.planner.config, desired_speed=30.0), situation


def one_state(c, situation, b, k) -> StateBatch:
    """The state of candidate b at its sample k, among the others at that sample, built by hand."""
    f = situation.future()
    return StateBatch(situation.road, x=[c.x[b, k]], y=[c.y[b, k]], vx=[c.s_d[b, k]], vy=[c.d_d[b, k]],
                      ax=[c.s_dd[b, k]], yaw_rate=[c.yaw_rate[b, k]], heading=[c.heading[b, k]],
                      goal_x=[situation.goal_x], goal_y=[situation.goal_y], other_x=f.x[None, :, k],
                      other_y=f.y[None, :, k], other_vx=f.vx[None, :, k], other_vy=f.vy[None, :, k],
                      other_length=f.length[None], other_width=f.width[None], other_present=f.present[None, :, k])


def test_critics_asking_about_the_same_candidates_share_one_graph(critic, fan, env):
    """The second critic of a cycle reuses the first one's graph, and values as it would alone; other
    points, another number of layers, other candidates or another situation build their own."""
    from stlkit.learning.agent import shared_graph

    c, situation = fan
    torch.manual_seed(1)
    other = Critic(value_scale=100.0).eval()
    first, second = CriticCost(critic, name="value_R_I6"), CriticCost(other, name="value_R_G1")
    g = shared_graph(first, c, situation)
    assert shared_graph(second, c, situation) is g
    alone = evaluate(other, second.states(c, situation)).reshape(len(c), -1).mean(axis=1)
    np.testing.assert_array_equal(second(c, situation), alone)
    assert shared_graph(CriticCost(critic, points=(5, 10)), c, situation) is not g
    assert shared_graph(CriticCost(Critic(layers=2).eval()), c, situation) is not g
    assert shared_graph(first, c.take(np.arange(10)), situation) is not g
    assert shared_graph(first, c, env.situation()) is not g


def test_values_equal_evaluating_the_states_one_by_one(critic, fan):
    c, situation = fan
    assert len(c) == 375  # level 1
    cost = CriticCost(critic, points=(5, 10, 15, 20), reduce="mean", name="value_R_I6")
    v = cost(c, situation)
    assert v.shape == (375,) and np.isfinite(v).all()
    for b in np.random.default_rng(0).choice(len(c), 8, replace=False):
        single = [evaluate(critic, one_state(c, situation, b, k))[0] for k in (5, 10, 15, 20)]
        np.testing.assert_allclose(v[b], np.mean(single), rtol=1e-5, atol=1e-3)


def test_reductions(critic, fan):
    c, situation = fan
    c = c.take(np.arange(0, 375, 25))
    per_point = evaluate(critic, CriticCost(critic, points=(4, 8, 20)).states(c, situation)).reshape(len(c), 3)
    for reduce, expected in (("mean", per_point.mean(1)), ("min", per_point.min(1)), ("last", per_point[:, -1])):
        np.testing.assert_allclose(CriticCost(critic, points=(4, 8, 20), reduce=reduce)(c, situation), expected,
                                   rtol=1e-5, atol=1e-3)
    assert CriticCost(critic)(c.take([]), situation).shape == (0,)
    with pytest.raises(ValueError, match="reduce"):
        CriticCost(critic, reduce="median")
    with pytest.raises(ValueError, match="points"):
        CriticCost(critic, points=(0, 5))
    with pytest.raises(ValueError, match="beyond"):
        CriticCost(critic, points=(5, 25))(c, situation)


def test_the_planner_adds_minus_w_v(critic, fan):
    c, situation = fan
    cost = CriticCost(critic, name="value_R_G1")
    plan = baseline(PlannerConfig(), critics=[(cost, 0.3)]).plan(situation)
    costed = plan.costed  # valid, and not ruled out by the rule cost's bound
    assert costed.sum() > 10
    np.testing.assert_allclose(plan.selection.breakdown["value_R_G1"][costed], -0.3 * cost(c.take(costed), situation),
                               rtol=1e-5, atol=1e-3)


def test_the_states_valued_in_planning_are_those_the_trainer_learns_from(critic, env):
    # What the ego executes is the first samples of the chosen candidate, among the others at
    # those samples: the trainer's state of an executed step is the planner's state of that sample.
    situation = env.situation()
    plan = env.planner.plan(situation)
    _, _, _, _, info = env.step(plan.trajectory)
    planned = build_graph(CriticCost(critic, points=(1, 2, 3, 4, 5)).states(plan.trajectory, situation))
    executed = build_graph(executed_states(env, info))
    for name in ("x", "edge_index", "edge_attr", "batch", "ego_index", "ego_attr"):
        torch.testing.assert_close(getattr(planned, name), getattr(executed, name), rtol=1e-5, atol=1e-5)


def test_load_critic_cost_from_a_run_folder(critic, fan, tmp_path):
    c, situation = fan
    save_checkpoint(tmp_path / "critic.pt", critic, step=10,
                    config={"rule": "R_G1", "points": [5, 20], "reduce": "min"})
    cost = load_critic_cost(tmp_path)
    assert (cost.name, cost.points.tolist(), cost.reduce) == ("value_R_G1", [5, 20], "min")
    np.testing.assert_allclose(cost(c, situation), CriticCost(critic, (5, 20), "min")(c, situation), rtol=1e-6)
    assert load_critic_cost(tmp_path / "critic.pt", weight_name="value").name == "value"
    (tmp_path / "critic.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DataError, match="critic.pt"):
        load_critic_cost(tmp_path)
