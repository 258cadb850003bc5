"""The learned goal representation (issue 6, option 5: the paper's "FuN representation" ablation)."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from tiny_env import TinyPointEnv

from sb3_hiro import HIRO
from sb3_hiro.goals import REWARD_EPS
from sb3_hiro.representation import (
    GoalRepresentation,
    LearnedGoalInput,
    RepresentationReplayBuffer,
    recompute_through_representation,
)

SMALL = dict(policy_kwargs=dict(net_arch=[32, 32]), learning_starts=50, buffer_size=2000, high_buffer_size=500)
LEARNED = dict(goal_representation="learned", representation_dim=3, representation_kwargs=dict(net_arch=[16, 16]))


def make_model(n_envs: int = 1, seed: int = 0, **kwargs) -> HIRO:
    env = make_vec_env(TinyPointEnv, n_envs=n_envs, seed=seed)
    return HIRO("MlpPolicy", env, seed=seed, c=5, **{**SMALL, **LEARNED, **kwargs})


def phi_by_hand(model: HIRO, state: np.ndarray) -> np.ndarray:
    """phi(s) = tanh(W3 relu(W2 relu(W1 s + b1) + b2) + b3), from the module's weights."""
    w1, b1, w2, b2, w3, b3 = (p.detach().numpy().astype(np.float64) for p in model.representation.parameters())
    hidden = np.maximum(state @ w1.T + b1, 0)
    hidden = np.maximum(hidden @ w2.T + b2, 0)
    return np.tanh(hidden @ w3.T + b3)


def test_phi_is_a_two_hidden_layer_mlp_with_a_bounded_output_and_sets_the_goal_space():
    model = HIRO("MlpPolicy", TinyPointEnv(), goal_representation="learned", **SMALL)
    phi = model.representation
    assert isinstance(phi, GoalRepresentation)
    linears = [m for m in phi.modules() if isinstance(m, th.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(2, 300), (300, 300), (300, 2)]  # x, y -> d = 2
    assert isinstance(list(phi.net)[-1], th.nn.Tanh)
    with th.no_grad():
        out = phi(th.randn(1000, 2) * 1e3)
    assert bool((out.abs() <= 1).all()) and float(out.abs().max()) > 0.9
    assert model.goal_action_space.shape == (2,) and np.all(model.goal_action_space.high == 1.0)
    assert np.all(model.goal_action_space.low == -1.0)
    assert isinstance(model.low_input, LearnedGoalInput) and isinstance(model.replay_buffer, RepresentationReplayBuffer)
    # the default stays the paper's raw goal dims
    raw = HIRO("MlpPolicy", TinyPointEnv(), **SMALL)
    assert raw.representation is None and type(raw.replay_buffer) is ReplayBuffer
    assert raw.goal_action_space.shape == (2,) and np.all(raw.goal_action_space.high == 3.0)


def test_goals_next_goals_and_rewards_live_in_phi_space():
    model = make_model(learning_starts=1000)  # warm-up only: phi does not change
    model.learn(20)
    buf = model.replay_buffer
    s, s_next = buf.state_goal_dims[:20, 0], buf.next_state_goal_dims[:20, 0]
    # phi's input: the observation without the hidden target (x, y of TinyPointEnv), not zeroed
    np.testing.assert_array_equal(s, buf.observations[:20, 0, :2])
    phi_s, phi_next = phi_by_hand(model, s), phi_by_hand(model, s_next)
    goals, next_goals = buf.observations[:20, 0, 2:], buf.next_observations[:20, 0, 2:]
    assert goals.shape == (20, 3) and np.all(np.abs(goals[::5]) <= 1.0)  # each window's first goal: in [-1, 1]^d
    np.testing.assert_allclose(next_goals, phi_s + goals - phi_next, atol=1e-5)
    # one reward by hand: -sqrt(||phi(s) + g - phi(s')||^2 + 1e-10)
    expected = -np.sqrt(((phi_s[7] + goals[7] - phi_next[7]) ** 2).sum() + REWARD_EPS)
    assert buf.rewards[7, 0] == pytest.approx(expected, abs=1e-5)
    # within a window the subgoal phi(s_t) + g_t is fixed: g_{t+1} = g_t + phi(s_t) - phi(s_{t+1})
    np.testing.assert_allclose(goals[1:5], next_goals[0:4], atol=1e-6)
    # at sample time both are recomputed through the current phi
    with th.no_grad():
        model.representation.net[0].weight.mul_(2.0)
    samples = buf.sample(64)
    with th.no_grad():
        next_obs, rewards = recompute_through_representation(model.representation, samples, model._intrinsic_reward)
    phi_s, phi_next = phi_by_hand(model, samples.states.numpy()), phi_by_hand(model, samples.next_states.numpy())
    g = samples.observations[:, 2:].numpy()
    np.testing.assert_allclose(next_obs[:, 2:].numpy(), phi_s + g - phi_next, atol=1e-5)
    np.testing.assert_allclose(rewards[:, 0].numpy(), -np.sqrt(((phi_s + g - phi_next) ** 2).sum(-1) + REWARD_EPS), atol=1e-5)
    np.testing.assert_array_equal(next_obs[:, :2].numpy(), samples.next_observations[:, :2].numpy())


@pytest.mark.parametrize(("n_envs", "overlap"), [(1, True), (2, True), (2, False)])
def test_learn_trains_phi_with_either_level_schedule(n_envs, overlap):
    model = make_model(n_envs, overlap_high_level=overlap)
    initial = [p.detach().clone() for p in model.representation.parameters()]
    model.learn(200)
    assert model._n_high_updates > 0 and model._n_updates > 0
    assert all(not th.equal(a, b) for a, b in zip(initial, model.representation.parameters(), strict=True))
    # the high level's windows read phi through a frozen copy, synced at each job's launch
    frozen = model.high_replay_buffer.low_input.representation
    assert frozen is model._goals.frozen and frozen is not model.representation
    assert not any(p.requires_grad for p in frozen.parameters())


def test_save_load_restores_phi_and_its_optimiser_exactly(tmp_path):
    model = make_model(low_relabel_fraction=0.3, correction="fun")
    model.learn(150)
    model.save(tmp_path / "hiro")
    model.save_replay_buffer(tmp_path / "buffers")
    loaded = HIRO.load(tmp_path / "hiro", env=model.get_env())
    loaded.load_replay_buffer(tmp_path / "buffers")
    assert loaded.goal_representation == "learned" and loaded.representation_dim == 3
    for key, value in model.representation.state_dict().items():
        assert th.equal(value, loaded.representation.state_dict()[key]), key
    saved_state = model.representation.optimizer.state_dict()["state"]
    loaded_state = loaded.representation.optimizer.state_dict()["state"]
    assert saved_state.keys() == loaded_state.keys() and len(saved_state) > 0
    for key, value in saved_state.items():
        assert all(th.equal(value[name], loaded_state[key][name]) for name in value)
    assert isinstance(loaded.replay_buffer, RepresentationReplayBuffer)
    np.testing.assert_array_equal(loaded.replay_buffer.state_goal_dims, model.replay_buffer.state_goal_dims)
    assert loaded.high_replay_buffer.low_input.representation is loaded._goals.frozen
    obs = np.random.default_rng(1).uniform(-3, 3, (5, 4)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    loaded.learn(50, reset_num_timesteps=False)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"goal_representation": "fun"}, r"Unknown goal_representation='fun'; allowed values are \['raw', 'learned'\]"),
        ({"goal_representation": "learned", "representation_dim": 0}, "`representation_dim` must be a positive integer"),
        ({"goal_representation": "learned", "representation_kwargs": {"lr": 1e-3}}, r"Unknown key\(s\) \['lr'\]"),
        ({"goal_representation": "learned", "replay_buffer_class": ReplayBuffer}, "needs replay_buffer_class=None or a"),
    ],
)
def test_bad_representation_options_get_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HIRO("MlpPolicy", TinyPointEnv(), **kwargs)
