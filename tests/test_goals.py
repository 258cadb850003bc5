import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_hiro import GoalSpec, LowLevelInput, goal_transition, intrinsic_reward


def test_goal_transition_matches_hand_computed_values():
    s, g, s_next = np.array([1.0, 2.0]), np.array([3.0, -1.0]), np.array([2.5, 0.5])
    # h(s, g, s') = s + g - s' = (1 + 3 - 2.5, 2 - 1 - 0.5)
    np.testing.assert_allclose(goal_transition(s, g, s_next), [1.5, 0.5])


def test_goal_transition_keeps_the_absolute_goal_fixed():
    rng = np.random.default_rng(0)
    s, g = rng.normal(size=3), rng.normal(size=3)
    for _ in range(5):
        s_next = rng.normal(size=3)
        g_next = goal_transition(s, g, s_next)
        np.testing.assert_allclose(s_next + g_next, s + g)
        s, g = s_next, g_next


def test_intrinsic_reward_matches_hand_computed_values():
    s, g, s_next = np.array([0.0, 0.0]), np.array([3.0, 4.0]), np.array([0.0, 0.0])
    assert intrinsic_reward(s, g, s_next) == pytest.approx(-5.0)
    # reaching the goal exactly: -sqrt(1e-10)
    assert intrinsic_reward(s, g, s + g) == pytest.approx(-1e-5)


def test_goal_equations_work_on_torch_and_batches():
    s, g, s_next = th.zeros(4, 2), th.ones(4, 2), th.zeros(4, 2)
    assert intrinsic_reward(s, g, s_next).shape == (4,)
    assert th.allclose(intrinsic_reward(s, g, s_next), th.full((4,), -(2**0.5)))


def test_low_level_input_hides_and_zeroes_dims():
    spec = GoalSpec((0, 1), (10.0, 10.0), hidden_indices=(4, 5), zeroed_indices=(0, 1))
    low = LowLevelInput(spec, obs_dim=6)
    obs = np.arange(6, dtype=np.float32)
    goal = np.array([7.0, 8.0], dtype=np.float32)
    np.testing.assert_array_equal(low(obs, goal), [0, 0, 2, 3, 7, 8])
    np.testing.assert_array_equal(low.goal_dims(obs), [0, 1])
    np.testing.assert_array_equal(low(th.as_tensor(obs), th.as_tensor(goal)).numpy(), [0, 0, 2, 3, 7, 8])


def test_goal_spec_errors_name_the_argument():
    box = spaces.Box(-np.inf, np.inf, (4,))
    with pytest.raises(ValueError, match="goal_indices.*outside"):
        GoalSpec((0, 7), (1.0, 1.0)).resolve(box)
    with pytest.raises(ValueError, match="no goal_half_range.*unbounded"):
        GoalSpec((0, 1), ()).resolve(box)
    with pytest.raises(ValueError, match="goal_half_range"):
        GoalSpec((0, 1), (1.0, -1.0)).resolve(box)
    with pytest.raises(ValueError, match="Unknown goal_space"):
        GoalSpec.from_dict({"goal_indices": (0,), "presets": {"xy": {}}}, preset="xyz")


def test_goal_spec_takes_ranges_from_a_bounded_space():
    spec = GoalSpec((0, 1), ()).resolve(spaces.Box(-2.0, 3.0, (4,)))
    assert spec.goal_half_range == (5.0, 5.0)
