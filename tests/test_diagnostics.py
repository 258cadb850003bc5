"""The low-level probe measures what it says: a controller that steers to the goal scores near 0, an untrained one near 1."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sb3_hiro_envs  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO
from sb3_hiro.diagnostics import low_level_probe


def _point_model(**kwargs) -> HIRO:
    return HIRO("MlpPolicy", "PointMaze-v0", buffer_size=100, high_buffer_size=100, seed=0, **kwargs)


def _steer_to_goal(model: HIRO):
    """A hand-written Point low level: turn towards the goal (or away from it and reverse), then drive."""
    yaw_index = int(np.flatnonzero(model.low_input.state_indices == 2)[0])
    half = (model.action_space.high - model.action_space.low) / 2  # speed 1, turn 0.25

    def actions(low_obs: np.ndarray, explore: bool) -> np.ndarray:
        rows = []
        for row in low_obs:
            yaw, (dx, dy) = row[yaw_index], row[-2:]
            angle = (math.atan2(dy, dx) - yaw + math.pi) % (2 * math.pi) - math.pi
            sign = 1.0
            if abs(angle) > math.pi / 2:  # reversing needs less turning
                sign, angle = -1.0, (angle + 2 * math.pi) % (2 * math.pi) - math.pi
            turn = float(np.clip(angle, -0.25, 0.25))
            speed = sign * min(1.0, math.hypot(dx, dy) / 0.2) * max(0.0, math.cos(angle - turn))
            rows.append(np.array([speed, turn]) / half)
        return np.array(rows, dtype=np.float32)

    return actions


def test_probe_scores_a_steering_controller_near_zero_and_an_untrained_one_near_one() -> None:
    model = _point_model()
    untrained = low_level_probe(model, "PointMaze-v0", trials=20, fraction=0.4, seed=0)
    model._low_level_actions = _steer_to_goal(model)
    steered = low_level_probe(model, "PointMaze-v0", trials=20, fraction=0.4, seed=0)
    assert untrained.shape == steered.shape == (20,)
    assert untrained.mean() > 0.9
    assert steered.mean() < 0.3


def test_probe_is_deterministic_and_leaves_the_global_rng_alone() -> None:
    model = _point_model()
    state = np.random.get_state()
    first = low_level_probe(model, "PointMaze-v0", trials=5, seed=3)
    assert np.array_equal(first, low_level_probe(model, "PointMaze-v0", trials=5, seed=3))
    after = np.random.get_state()
    assert np.array_equal(state[1], after[1]) and state[2] == after[2]


@pytest.mark.parametrize(
    ("kwargs", "match"), [({"trials": 0}, "trials"), ({"fraction": 0.0}, "fraction"), ({"fraction": 1.5}, "fraction")]
)
def test_probe_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        low_level_probe(_point_model(), "PointMaze-v0", **kwargs)


def test_probe_refuses_a_learned_representation() -> None:
    with pytest.raises(ValueError, match="goal_representation='learned'"):
        low_level_probe(_point_model(goal_representation="learned"), "PointMaze-v0", trials=1)
