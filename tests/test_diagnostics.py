"""The low-level probe measures what it says: a controller that steers to the goal scores near 0, an untrained one near 1."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

import sb3_hiro_envs  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO
from sb3_hiro.diagnostics import (
    ANT_GOAL_GROUPS,
    clone_low_level,
    high_level_goal_saturation,
    low_level_probe,
    point_steering_controller,
    subgoal_distance_by_dims,
)


def _point_model(**kwargs) -> HIRO:
    return HIRO("MlpPolicy", "PointMaze-v0", buffer_size=100, high_buffer_size=100, seed=0, **kwargs)


def test_probe_scores_a_steering_controller_near_zero_and_an_untrained_one_near_one() -> None:
    model = _point_model()
    untrained = low_level_probe(model, "PointMaze-v0", trials=20, fraction=0.4, seed=0)
    steering = point_steering_controller(model)
    steered = low_level_probe(model, "PointMaze-v0", trials=20, fraction=0.4, seed=0, low_level=steering)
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


@pytest.mark.parametrize("goal_space", ["full", "xy"])
def test_steering_controller_refuses_an_ant(goal_space: str) -> None:
    model = HIRO("MlpPolicy", "AntMaze-v0", goal_space=goal_space, buffer_size=100, high_buffer_size=100)
    with pytest.raises(ValueError, match="Point task"):
        point_steering_controller(model)


class _ConstantGoal(th.nn.Module):
    def __init__(self, value: float, goal_dim: int) -> None:
        super().__init__()
        self.value, self.goal_dim = value, goal_dim

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return th.full((obs.shape[0], self.goal_dim), self.value)


@pytest.mark.parametrize(("value", "share"), [(1.0, 1.0), (-0.95, 1.0), (0.5, 0.0)])
def test_goal_saturation_counts_goals_at_the_edge_of_the_range(value: float, share: float) -> None:
    model = _point_model()
    model.high_policy.actor = _ConstantGoal(value, 2)
    assert high_level_goal_saturation(model, "PointMaze-v0", episodes=1) == share


@pytest.mark.parametrize(("kwargs", "match"), [({"episodes": 0}, "episodes"), ({"threshold": 1.0}, "threshold")])
def test_goal_saturation_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        high_level_goal_saturation(_point_model(), "PointMaze-v0", **kwargs)


def test_a_low_level_cloned_from_the_steering_controller_steers() -> None:
    """Behaviour cloning fits the actor to the controller: the loss falls and the probe comes near the controller's."""
    model = _point_model(policy_kwargs={"net_arch": [64, 64]})
    state, torch_state = np.random.get_state(), th.get_rng_state()
    losses = clone_low_level(model, point_steering_controller(model), "PointMaze-v0", steps=1500, samples=5000, seed=0)
    assert losses[-1] < 0.3 * losses[0]
    assert np.array_equal(state[1], np.random.get_state()[1]) and th.equal(torch_state, th.get_rng_state())
    for actor, target in zip(model.policy.actor.parameters(), model.policy.actor_target.parameters(), strict=True):
        assert th.equal(actor, target)
    assert low_level_probe(model, "PointMaze-v0", trials=20, fraction=0.4, seed=0).mean() < 0.5


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"steps": 0}, "steps"),
        ({"samples": -1}, "samples"),
        ({"batch_size": 2.5}, "batch_size"),
        ({"learning_rate": 0}, "learning_rate"),
    ],
)
def test_cloning_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    model = _point_model()
    with pytest.raises(ValueError, match=match):
        clone_low_level(model, point_steering_controller(model), "PointMaze-v0", **kwargs)


def test_cloning_refuses_a_learned_representation() -> None:
    model = _point_model(goal_representation="learned")
    with pytest.raises(ValueError, match="goal_representation='learned'"):
        clone_low_level(model, lambda rows, explore: rows[:, :2], "PointMaze-v0")


class _BackAndForth(_ConstantGoal):
    """Goals of ±value of the range, the sign flipped at every decision: the point stays clear of the walls."""

    def forward(self, obs: th.Tensor) -> th.Tensor:
        self.value = -self.value
        return super().forward(obs)


def test_subgoal_distance_by_dims_sees_a_steering_low_level_close_its_subgoals() -> None:
    """Goals of 0.3 of the range: the steering controller closes most of each, an untrained low level none."""
    model = _point_model()
    model.high_policy.actor = _BackAndForth(0.3, 2)
    groups = {"x": (0,), "x, y": (0, 1)}
    untrained = subgoal_distance_by_dims(model, "PointMaze-v0", groups, episodes=1)
    steered = subgoal_distance_by_dims(model, "PointMaze-v0", groups, episodes=1, low_level=point_steering_controller(model))
    assert "low_level_actions" not in vars(model)  # the model's own low level again
    assert set(steered) == set(groups)
    assert steered["x, y"][1] == pytest.approx(untrained["x, y"][1]) == pytest.approx(0.3 * 5 * np.sqrt(2), rel=1e-3)
    assert untrained["x, y"][0] > 0.9
    assert steered["x, y"][0] < 0.5
    assert list(subgoal_distance_by_dims(model, "PointMaze-v0", episodes=1)) == ["all"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"episodes": 0}, "episodes"), ({"groups": {"z": (2,)}}, "groups\\['z'\\]"), ({"groups": {"none": ()}}, "none")],
)
def test_subgoal_distance_by_dims_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        subgoal_distance_by_dims(_point_model(), "PointMaze-v0", **kwargs)


def test_ant_goal_groups_cover_the_full_goal_once() -> None:
    model = HIRO("MlpPolicy", "AntMaze-v0", goal_space="full", buffer_size=100, high_buffer_size=100)
    indices = sorted(i for group in ANT_GOAL_GROUPS.values() for i in group)
    assert indices == list(range(len(model.resolved_goal_half_range))) == list(range(15))


def test_high_level_snapshot_reads_the_proposal_and_the_probe_directions() -> None:
    from sb3_hiro.diagnostics import PROBE_DIRECTIONS, high_level_snapshot

    model = _point_model()
    row = high_level_snapshot(model, "PointMaze-v0", seed=3)
    assert {f"q_dir{d}" for d in PROBE_DIRECTIONS} <= set(row)
    qs = [row[f"q_dir{d}"] for d in PROBE_DIRECTIONS]
    assert row["best_probe_dir"] == PROBE_DIRECTIONS[int(np.argmax(qs))]
    assert row["q_best_probe_minus_goal0"] == pytest.approx(max(qs) - row["q_goal0"])
    assert abs(row["goal0_x"]) <= 5.0 and abs(row["goal0_y"]) <= 5.0
    assert np.isfinite(row["low_ratio_first"]) and np.isfinite(row["low_ratio_mean"])
    assert row["q_dir_spread"] == pytest.approx((max(qs) - min(qs)) / np.abs(qs).mean())
    assert 0.0 <= row["edge_share"] <= 1.0
    assert row == high_level_snapshot(model, "PointMaze-v0", seed=3)  # deterministic


def test_the_snapshot_counts_a_high_level_at_the_corner_of_its_range() -> None:
    from sb3_hiro.diagnostics import evaluation_windows, high_level_snapshot

    model = _point_model()
    model.high_policy.actor = _ConstantGoal(-1.0, 2)
    windows = evaluation_windows(model, "PointMaze-v0", seed=0)
    assert len(windows) == 500 // model.c
    corner = -model.resolved_goal_half_range
    np.testing.assert_allclose(np.stack([w.goal for w in windows]), np.tile(corner, (len(windows), 1)))
    row = high_level_snapshot(model, "PointMaze-v0", seed=0)
    half_x, half_y = model.resolved_goal_half_range
    assert (row["goal0_x"], row["goal0_y"], row["edge_share"]) == (-half_x, -half_y, 1.0)
    assert row["low_ratio_mean"] == pytest.approx(np.mean([w.distance_ratio for w in windows]))


def test_correction_snapshot_on_a_region_and_on_all_windows() -> None:
    from sb3_hiro.diagnostics import correction_snapshot

    model = _point_model(learning_starts=100)
    model.learn(600)
    everything = correction_snapshot(model, 1000, region=(-100.0, 100.0, -100.0, 100.0))
    assert everything["region_windows"] == model.high_replay_buffer.size()
    assert everything["original_goal_rate"] == pytest.approx(everything["region_original_goal_rate"])
    assert everything["score_chosen"] >= everything["score_original"]
    nowhere = correction_snapshot(model, 10, region=(1e3, 1e3 + 1, 0.0, 1.0))
    assert nowhere["region_windows"] == 0 and np.isnan(nowhere["region_mean_shift"])
    with pytest.raises(ValueError, match="empty"):
        correction_snapshot(_point_model())
