"""The paper's variants and ablations as HIRO options (issue 6): each does what its docstring says."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from tiny_env import TinyPointEnv

from sb3_hiro import HIRO, off_policy_correction
from sb3_hiro.buffers import HierarchicalReplayBuffer
from sb3_hiro.correction import FUN_STD_SCALE, fun_transition_goals, importance_relabelling_choice
from sb3_hiro.goals import INTRINSIC_REWARDS, GoalSpec, cosine_intrinsic_reward, goal_transition, sparse_intrinsic_reward
from sb3_hiro.variants import GoalRelabelReplayBuffer, behaviour_log_probs, make_intrinsic_reward, pretraining_goals

SMALL = dict(policy_kwargs=dict(net_arch=[32, 32]), learning_starts=50, buffer_size=2000, high_buffer_size=500)


def make_model(seed: int = 0, **kwargs) -> HIRO:
    env = make_vec_env(TinyPointEnv, n_envs=1, seed=seed)
    return HIRO("MlpPolicy", env, seed=seed, c=5, **{**SMALL, **kwargs})


def low_params(model: HIRO) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


# ------------------------------------------------------------------ 1. corrections
def test_fun_correction_samples_around_the_achieved_change_with_std_0_1_half_range():
    half = th.tensor([10.0, 0.5])
    achieved = th.tensor([[2.0, -0.1]]).expand(20000, 2)
    goals = fun_transition_goals(achieved, half, generator=th.Generator().manual_seed(0))
    th.testing.assert_close(goals.mean(0), achieved[0], atol=0.02, rtol=0)
    th.testing.assert_close(goals.std(0), FUN_STD_SCALE * half, atol=0.0, rtol=0.03)
    # clipped to the goal range
    near_edge = fun_transition_goals(th.tensor([[9.9, 0.5]]).expand(5000, 2), half, generator=th.Generator().manual_seed(1))
    assert bool((near_edge.abs() <= half).all()) and float((near_edge[:, 0] == 10.0).float().mean()) > 0.1


def window_buffer(correction, n=50, **kwargs) -> HierarchicalReplayBuffer:
    obs_space = spaces.Box(-np.inf, np.inf, (3,), dtype=np.float32)
    spec = GoalSpec((0, 1), (2.0, 2.0), hidden_indices=(2,)).resolve(obs_space)
    buf = HierarchicalReplayBuffer(n, obs_space, spec.goal_space(), device="cpu", c=3, low_action_dim=1, goal_spec=spec,
                                   correction=correction, **kwargs)  # fmt: skip
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    window_obs = np.repeat(obs[:, None], 3, 1)
    buf.add(obs=obs, next_obs=obs + np.float32(0.5), goals=np.full((n, 2), -1.5, dtype=np.float32), reward=np.zeros(n),
            done=np.zeros(n), timeouts=np.zeros(n), window_observations=window_obs, window_actions=np.zeros((n, 3, 1)),
            window_lengths=np.full(n, 3))  # fmt: skip
    return buf


def test_fun_correction_in_the_buffer_needs_no_low_level_actor_and_relabels_every_goal():
    buf = window_buffer("fun")  # s_{t+c} - s_t = 0.5 on both goal dims; stored goals -1.5
    windows = buf.sample_windows(2000)
    samples, stats = buf.relabel(windows, generator=th.Generator().manual_seed(0))
    goals = samples.actions * 2.0  # back to goal units
    assert abs(float(goals.mean()) - 0.5) < 0.02 and abs(float(goals.std()) - 0.1 * 2.0) < 0.02
    assert set(stats) == {"mean_shift"}


def test_importance_relabelling_picks_the_log_ratio_closest_to_zero():
    scores = th.tensor([[-5.0, -0.1], [-1.0, -3.0], [-0.2, -2.0]])  # (K=3, B=2)
    behaviour = th.tensor([-1.2, -2.5])
    # window 0: |(-5,-1,-0.2) + 1.2| -> candidate 1; window 1: |(-0.1,-3,-2) + 2.5| -> 1 and 2 tie at 0.5: first
    assert importance_relabelling_choice(scores, behaviour).tolist() == [1, 1]
    # a behaviour log-probability of 0 (deterministic or warm-up actions) reduces to the paper's argmax
    assert importance_relabelling_choice(scores, th.zeros(2)).tolist() == scores.argmax(0).tolist()


def test_importance_correction_keeps_the_original_goal_when_the_actor_did_not_change():
    th.manual_seed(0)
    actor = th.nn.Sequential(th.nn.Linear(3 + 2, 8), th.nn.Tanh(), th.nn.Linear(8, 1), th.nn.Tanh())
    gen = th.Generator().manual_seed(0)
    low_states, sg = th.randn(16, 4, 3, generator=gen), th.randn(16, 4, 2, generator=gen)
    original = th.rand(16, 2, generator=gen) - 0.5
    rolled = sg[:, :1] + original.unsqueeze(1) - sg
    with th.no_grad():
        actions = actor(th.cat([low_states, rolled], -1)) + 0.05 * th.randn(16, 4, 1, generator=gen)
        behaviour = -((actions - actor(th.cat([low_states, rolled], -1))) ** 2).sum((1, 2))
    _, best = off_policy_correction(actor, low_states, sg, actions, th.full((16,), 4), original, sg[:, -1],
                                    th.tensor([1.0, 1.0]), generator=gen, behaviour_log_probs=behaviour)  # fmt: skip
    assert bool((best == 0).all())  # the behaviour policy is the current one: log-ratio exactly 0


def test_importance_collection_stores_the_behaviour_log_probs_of_each_window():
    # gradient_steps=0: the low-level actor that acted is still the current one
    model = make_model(correction="importance", learning_starts=20, gradient_steps=0)
    model.learn(60)
    buf = model.high_replay_buffer
    n = buf.size()
    assert np.all(buf.window_behaviour_log_probs[: 20 // 5] == 0.0)  # warm-up windows: uniform actions count 0
    low = model.low_input
    for i in range(20 // 5, n):
        window_obs = buf.window_observations[i]
        goals = buf.actions[i, 0] + low.goal_dims(window_obs[0]) - low.goal_dims(window_obs)  # h rolled from s_t
        expected = behaviour_log_probs(model.policy.actor, low(window_obs, goals), buf.window_actions[i]).sum()
        assert buf.window_behaviour_log_probs[i] == pytest.approx(expected, rel=1e-4, abs=1e-5)
        assert expected < 0  # the stored actions carry exploration noise


@pytest.mark.parametrize("correction", ["fun", "importance"])
def test_learn_runs_with_each_correction(correction):
    model = make_model(correction=correction)
    model.learn(150)
    assert model._n_high_updates > 0


# ------------------------------------------------------------------ 4. intrinsic rewards
def test_cosine_reward_matches_hand_computed_values():
    s = np.zeros((4, 2))
    s_next = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 3.0], [0.0, 0.0]])
    g = np.array([[1.0, 1.0], [-2.0, 0.0], [0.0, 0.5], [1.0, 0.0]])
    # cos(s' - s, g): 45 degrees, opposite, same direction, no move
    np.testing.assert_allclose(cosine_intrinsic_reward(s, g, s_next), [2**-0.5, -1.0, 1.0, 0.0], atol=1e-6)
    th.testing.assert_close(
        cosine_intrinsic_reward(th.zeros(1, 2), th.tensor([[3.0, 4.0]]), th.tensor([[4.0, 3.0]])), th.tensor([24 / 25])
    )


def test_sparse_reward_is_zero_within_the_radius_else_minus_one():
    s, g = np.zeros((3, 2)), np.array([[1.0, 0.0]] * 3)
    s_next = np.array([[0.6, 0.0], [0.0, 0.0], [1.0, 0.99]])  # distance to s + g: 0.4, 1.0, 0.99
    np.testing.assert_array_equal(sparse_intrinsic_reward(s, g, s_next, radius=1.0), [0.0, -1.0, 0.0])


@pytest.mark.parametrize(
    ("name", "reward"),
    [("cosine", cosine_intrinsic_reward), ("sparse", lambda s, g, n: sparse_intrinsic_reward(s, g, n, radius=0.7))],
)
def test_low_level_transitions_store_the_chosen_intrinsic_reward(name, reward):
    model = make_model(learning_starts=1000, intrinsic_reward=name, sparse_reward_radius=0.7)
    model.learn(20)
    buf = model.replay_buffer
    obs, next_obs = buf.observations[:20, 0], buf.next_observations[:20, 0]  # [x, y, gx, gy]
    np.testing.assert_allclose(buf.rewards[:20, 0], reward(obs[:, :2], obs[:, 2:], next_obs[:, :2]), atol=1e-5)


@pytest.mark.parametrize("name", ["l2", "sparse"])
def test_the_intrinsic_reward_scale_multiplies_stored_and_relabelled_rewards(name):
    model = make_model(learning_starts=1000, intrinsic_reward=name, intrinsic_reward_scale=0.1, low_relabel_fraction=1.0)
    model.learn(20)
    buf = model.replay_buffer
    assert buf.intrinsic_reward_scale == 0.1  # its relabelling scales alike
    obs, next_obs = buf.observations[:20, 0], buf.next_observations[:20, 0]  # [x, y, gx, gy]
    reward = make_intrinsic_reward(name)
    np.testing.assert_allclose(buf.rewards[:20, 0], 0.1 * reward(obs[:, :2], obs[:, 2:], next_obs[:, :2]), atol=1e-6)
    # relabelled at sample time: the new goal's reward, scaled alike
    relabelling = filled_relabel_buffer(1.0, intrinsic_reward_name=name, scale=0.1)
    inds = np.random.default_rng(0).integers(0, 400, size=500)
    sample = relabelling._get_samples(inds)
    s, s_next = relabelling.state_goal_dims[inds, 0], relabelling.next_state_goal_dims[inds, 0]
    goals = sample.observations[:, 2:].numpy()
    assert relabelling.last_relabelled.all()
    np.testing.assert_allclose(sample.rewards[:, 0].numpy(), 0.1 * reward(s, goals, s_next), atol=1e-6)
    assert make_intrinsic_reward("l2", scale=1.0) is INTRINSIC_REWARDS["l2"]  # the default path is the paper's function


# ------------------------------------------------------------------ 2. lower-level relabelling
def filled_relabel_buffer(
    fraction: float, n: int = 400, intrinsic_reward_name: str = "l2", scale: float = 1.0
) -> GoalRelabelReplayBuffer:
    reward = make_intrinsic_reward(intrinsic_reward_name, scale=scale)
    obs_space = spaces.Box(-np.inf, np.inf, (4,), dtype=np.float32)  # [state (2, x zeroed), goal (2)]
    buf = GoalRelabelReplayBuffer(n, obs_space, spaces.Box(-1, 1, (1,)), device="cpu", goal_half_range=(3.0, 3.0),
                                  relabel_fraction=fraction, intrinsic_reward=intrinsic_reward_name,
                                  intrinsic_reward_scale=scale)  # fmt: skip
    rng = np.random.default_rng(0)
    for _ in range(n):
        s, s_next, g = rng.normal(size=(1, 2)), rng.normal(size=(1, 2)), rng.uniform(-3, 3, (1, 2))
        g_next = goal_transition(s, g, s_next)
        buf.add(np.concatenate([[[0.0, s[0, 1]]], g], 1), np.concatenate([[[0.0, s_next[0, 1]]], g_next], 1),
                np.zeros((1, 1)), reward(s, g, s_next), np.zeros(1), [{}],
                state_goal_dims=s, next_state_goal_dims=s_next)  # fmt: skip
    return buf


@pytest.mark.parametrize("reward_name", ["l2", "cosine"])
def test_relabelling_changes_about_the_requested_fraction_and_recomputes_rewards(reward_name):
    buf = filled_relabel_buffer(0.3, intrinsic_reward_name=reward_name)
    np.random.seed(0)
    inds = np.random.randint(0, 400, size=4000)
    sample = buf._get_samples(inds)
    stored_goals = buf.observations[inds, 0, 2:]
    changed = ~np.isclose(sample.observations[:, 2:].numpy(), stored_goals).all(1)
    assert 0.27 < changed.mean() < 0.33
    np.testing.assert_array_equal(changed, buf.last_relabelled)
    assert np.all(np.abs(sample.observations[:, 2:].numpy()) <= 3.0)  # relabelled goals in the goal range
    # every sample, relabelled or not, is consistent: next goal = h(s, g, s') and reward = r(s, g, s')
    s, s_next = buf.state_goal_dims[inds, 0], buf.next_state_goal_dims[inds, 0]
    goals = sample.observations[:, 2:].numpy()
    np.testing.assert_allclose(sample.next_observations[:, 2:].numpy(), goal_transition(s, goals, s_next), atol=1e-5)
    reward = INTRINSIC_REWARDS[reward_name]
    np.testing.assert_allclose(sample.rewards[:, 0].numpy(), reward(s, goals, s_next), atol=1e-5)
    # the state part (x zeroed in the low level's input) is untouched
    np.testing.assert_array_equal(sample.observations[:, :2].numpy(), buf.observations[inds, 0, :2])


def test_hiro_stores_raw_goal_dims_for_relabelling_and_keeps_the_default_buffer_otherwise():
    assert type(make_model().replay_buffer) is ReplayBuffer
    model = make_model(low_relabel_fraction=0.5, learning_starts=20)
    model.learn(60)
    buf = model.replay_buffer
    assert isinstance(buf, GoalRelabelReplayBuffer) and buf.relabel_fraction == 0.5
    np.testing.assert_array_equal(buf.state_goal_dims[:60, 0], buf.observations[:60, 0, :2])  # TinyPointEnv: x, y
    np.testing.assert_array_equal(buf.next_state_goal_dims[:60, 0], buf.next_observations[:60, 0, :2])
    assert 0.3 < buf.last_relabelled.mean() < 0.7  # the low-level updates sampled relabelled batches


# ------------------------------------------------------------------ 3. pre-training
def test_pretraining_goals_are_gaussian_with_the_given_scale_and_clipped():
    np.random.seed(0)
    half = np.array([10.0, 1.0], dtype=np.float32)
    goals = pretraining_goals(20000, half, std_scale=0.2)
    np.testing.assert_allclose(goals.mean(0), [0.0, 0.0], atol=0.05)
    np.testing.assert_allclose(goals.std(0), 0.2 * half, rtol=0.03)
    assert np.all(np.abs(pretraining_goals(5000, half, std_scale=2.0)) <= half)


def test_pretraining_trains_the_low_level_alone_then_freezes_it():
    model = make_model(low_pretrain_steps=100, freeze_low_level=True, learning_starts=20)
    initial = low_params(model)
    model.learn(100)
    # pre-training: the low level learned, the high level stored no window and did no update
    assert any(not th.equal(a, b) for a, b in zip(initial, low_params(model), strict=True))
    assert model.high_replay_buffer.size() == 0 and model._n_high_updates == 0
    goals = model.replay_buffer.observations[20:100:5, 0, 2:]  # each window's first goal: a pre-training goal
    assert np.all(np.abs(goals) <= 3.0) and goals.std() > 0.3
    frozen, n_low_updates = low_params(model), model._n_updates
    model.learn(100, reset_num_timesteps=False)
    # after: low-level parameters unchanged, the high level trains
    assert all(th.equal(a, b) for a, b in zip(frozen, low_params(model), strict=True))
    assert model._n_updates == n_low_updates
    assert model.high_replay_buffer.size() > 0 and model._n_high_updates > 0
    # and the frozen low level acts without exploration noise
    buf = model.replay_buffer
    with th.no_grad():
        mean = model.policy.actor(th.as_tensor(buf.observations[100:200, 0])).numpy()
    np.testing.assert_allclose(buf.actions[100:200, 0], mean, atol=1e-6)


# ------------------------------------------------------------------ 6. goal-space presets of AntMaze-v0
@pytest.mark.parametrize(("goal_space", "goal_dim"), [(None, 15), ("full", 15), ("xy", 2)])
def test_antmaze_goal_space_presets(goal_space, goal_dim):
    env = gym.make("AntMaze-v0")
    model = HIRO("MlpPolicy", env, goal_space=goal_space, policy_kwargs=dict(net_arch=[8]), buffer_size=9, high_buffer_size=9)
    spec = model.resolved_goal_spec
    assert spec.goal_indices == tuple(range(goal_dim)) and model.goal_action_space.shape == (goal_dim,)
    assert spec.zeroed_indices == (0, 1) and spec.hidden_indices == (30, 31)  # the target is hidden
    assert model.low_observation_space.shape == (30 + goal_dim,)
    expected = (10, 10, 0.5, 1, 1, 1, 1, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3)[:goal_dim]
    np.testing.assert_allclose(spec.half_range, expected)
    env.close()


# ------------------------------------------------------------------ save / load, bad input
def test_save_load_with_variants(tmp_path):
    kwargs = dict(correction="importance", intrinsic_reward="sparse", sparse_reward_radius=0.5, low_relabel_fraction=0.25)
    model = make_model(**kwargs)
    model.learn(100)
    model.save(tmp_path / "hiro")
    model.save_replay_buffer(tmp_path / "buffers")
    loaded = HIRO.load(tmp_path / "hiro", env=model.get_env())
    loaded.load_replay_buffer(tmp_path / "buffers")
    for key, value in kwargs.items():
        assert getattr(loaded, key) == value
    assert isinstance(loaded.replay_buffer, GoalRelabelReplayBuffer) and loaded._store_goal_dims
    obs = np.random.default_rng(1).uniform(-3, 3, (5, 4)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    loaded.learn(50, reset_num_timesteps=False)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"correction": "magic"}, r"Unknown correction='magic'; allowed values are \['sampling', None, 'fun', 'importance'\]"),
        ({"intrinsic_reward": "l1"}, r"Unknown intrinsic_reward='l1'; allowed values are \['l2', 'cosine', 'sparse'\]"),
        ({"low_relabel_fraction": 1.5}, r"`low_relabel_fraction` must be in \[0, 1\], got 1.5"),
        ({"low_relabel_fraction": 0.5, "replay_buffer_class": ReplayBuffer}, "needs replay_buffer_class=None or a"),
        ({"low_pretrain_steps": -1}, "`low_pretrain_steps` must be an integer >= 0, got -1"),
        ({"sparse_reward_radius": 0.0}, "`sparse_reward_radius` must be positive"),
        ({"intrinsic_reward_scale": 0.0}, "`intrinsic_reward_scale` must be positive, got 0.0"),
        ({"intrinsic_reward_scale": float("inf")}, "`intrinsic_reward_scale` must be positive, got inf"),
        ({"pretrain_goal_std_scale": -1.0}, "`pretrain_goal_std_scale` must be positive"),
    ],
)
def test_bad_variant_options_get_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HIRO("MlpPolicy", TinyPointEnv(), **kwargs)


def test_the_intrinsic_reward_scale_is_saved_and_loaded(tmp_path):
    model = make_model(learning_starts=1000, intrinsic_reward_scale=0.25)
    model.save(tmp_path / "model")
    loaded = HIRO.load(tmp_path / "model", env=model.get_env())
    assert loaded.intrinsic_reward_scale == 0.25
    loaded.learn(20)
    buf = loaded.replay_buffer
    obs, next_obs = buf.observations[:20, 0], buf.next_observations[:20, 0]
    expected = 0.25 * make_intrinsic_reward("l2")(obs[:, :2], obs[:, 2:], next_obs[:, :2])
    np.testing.assert_allclose(buf.rewards[:20, 0], expected, atol=1e-6)
