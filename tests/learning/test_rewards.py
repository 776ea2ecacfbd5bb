"""Rewards: robustness and progression checked by hand on small infos, and a value that rises to the goal."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stlkit.learning.rewards import progress_reward, robustness_reward, step_rewards, violation_reward


def info(x, vx, rho=None):
    """A step's info as the environment gives it, for the samples x [m] at speeds vx [m/s]."""
    x = np.asarray(x, dtype=float)
    return {"ego": {"x": x, "vx": np.asarray(vx, dtype=float)},
            "robustness": {"R_I6": np.asarray(rho if rho is not None else np.zeros_like(x), dtype=float)}}


def test_rewards_at_their_extremes():
    # The paper's weights, by what a step pays: +10 for robustness 1 and +8 for full progression
    # (on the goal line at 30 m/s); -10 for robustness -1 standing 350 m or more before the goal.
    best = info([300.0], [30.0], rho=[1.0])
    worst = info([-100.0], [0.0], rho=[-1.0])
    np.testing.assert_allclose(step_rewards(best, "R_I6", 300.0), [18.0])
    np.testing.assert_allclose(step_rewards(worst, "R_I6", 300.0), [-10.0])


def test_robustness_reward_is_ten_times_the_clipped_robustness():
    r = robustness_reward(info([0, 0, 0, 0], [0] * 4, rho=[0.5, -2.0, 0.1, 0.0]), "R_I6")
    np.testing.assert_allclose(r, [5.0, -10.0, 1.0, 0.0])
    with pytest.raises(KeyError, match="R_G1"):
        robustness_reward(info([0], [0]), "R_G1")


def test_progress_reward_by_hand():
    # goal at 400 m: the extent is 1 - (400 - x) / 350 clipped to [0, 1], the rate vx / 30 clipped,
    # each weighted 1/2.
    r = progress_reward(info([40.0, 225.0, 390.0, 400.5], [15.0, 30.0, 45.0, 6.0]), goal_x=400.0)
    extent = np.array([0.0, 0.5, 1 - 10 / 350, 1.0])
    rate = np.array([0.5, 1.0, 1.0, 0.2])
    np.testing.assert_allclose(r, 8.0 * (0.5 * extent + 0.5 * rate))
    np.testing.assert_allclose(r, [2.0, 6.0, 8.0 * (0.5 * (1 - 10 / 350) + 0.5), 4.8])


def test_step_rewards_are_the_sum():
    i = info([100.0, 101.5], [15.0, 15.0], rho=[0.2, -0.1])
    np.testing.assert_allclose(step_rewards(i, "R_I6", 300.0),
                               robustness_reward(i, "R_I6") + progress_reward(i, 300.0))


def test_the_violation_target_pays_only_a_violation_whatever_the_speed_or_place():
    # rho 0.5 (held, far from the sign or slow) pays nothing; -0.2 pays -2; -3 is clipped to -10.
    i = info([0.0, 200.0, 299.0, 300.0], [0.0, 30.0, 10.0, 30.0], rho=[0.5, -0.2, -3.0, 0.0])
    np.testing.assert_allclose(violation_reward(i, "R_I6"), [0.0, -2.0, -10.0, 0.0])
    np.testing.assert_allclose(step_rewards(i, "R_I6", 300.0, target="violation"), [0.0, -2.0, -10.0, 0.0])
    with pytest.raises(ValueError, match="target must be one of robustness, violation"):
        step_rewards(i, "R_I6", 300.0, target="speed")


@given(start=st.floats(150.0, 350.0), speed=st.floats(5.0, 40.0))
def test_progression_pays_more_per_step_the_nearer_the_goal(start, speed):
    goal = 1000.0
    x = goal - start + speed * 0.1 * np.arange(1, 10_000)
    x = x[: np.argmax(x >= goal) + 1]  # the episode ends at the first sample on the goal line
    r = progress_reward(info(x, np.full(len(x), speed)), goal)
    assert (np.diff(r) >= 0).all() and r[-1] == pytest.approx(8.0 * (0.5 + 0.5 * min(speed / 30.0, 1.0)))
