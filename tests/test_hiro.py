import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.type_aliases import ReplayBufferSamples, TrainFreq, TrainFrequencyUnit
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy
from tiny_env import TinyPointEnv

from sb3_hiro import HIRO
from sb3_hiro.buffers import CompactBuffer
from sb3_hiro.td3_learner import td3_update

SMALL = dict(policy_kwargs=dict(net_arch=[32, 32]), learning_starts=50, buffer_size=2000, high_buffer_size=500)


def make_model(n_envs: int = 1, seed: int = 0, **kwargs) -> HIRO:
    env = make_vec_env(TinyPointEnv, n_envs=n_envs, seed=seed)
    return HIRO("MlpPolicy", env, seed=seed, c=5, **{**SMALL, **kwargs})


@pytest.mark.parametrize("n_envs", [1, 2])
def test_learn_runs_and_logs_both_levels(n_envs):
    model = make_model(n_envs)
    model.learn(300, log_interval=10_000)  # no dump: the recorded means stay in the logger
    assert model.num_timesteps >= 300
    assert model.replay_buffer.size() > 0 and model.high_replay_buffer.size() > 0
    assert model._n_high_updates > 0
    assert model._n_updates > 0
    logged = set(model.logger.name_to_value)
    for key in (
        "train/low/critic_loss",
        "train/low/actor_loss",
        "train/high/critic_loss",
        "train/high/actor_loss",
        "correction/original_goal_rate",
        "correction/mean_shift",
        "rollout/intrinsic_reward",
        "rollout/subgoal_final_distance",
        "rollout/subgoal_distance_ratio",
    ):
        assert key in logged, key


def test_learn_on_subprocess_envs_named_by_module_and_id():
    # the README's form for SubprocVecEnv where the workers do not import the user's script
    from stable_baselines3.common.vec_env import SubprocVecEnv

    env = make_vec_env("sb3_hiro_envs:PointMaze-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    try:
        model = HIRO("MlpPolicy", env, seed=0, **SMALL).learn(200)
        assert model.num_timesteps == 200 and model.high_replay_buffer.size() > 0
        assert model.resolved_goal_spec.goal_indices == (0, 1)  # read from the workers
    finally:
        env.close()


def test_a_second_learn_call_restarts_the_high_level_schedule():
    model = make_model()
    model.learn(300)
    first = model._n_high_updates
    model.learn(300)  # reset_num_timesteps=True: num_timesteps starts again at 0
    assert model._n_high_updates - first == first


def test_learn_with_terminating_episodes_and_progress_bar():
    env = make_vec_env(lambda: TinyPointEnv(terminate_at_target=True), n_envs=2, seed=1)
    model = HIRO("MlpPolicy", env, seed=1, c=3, **SMALL)
    model.learn(200, progress_bar=True)
    lengths = model.high_replay_buffer.window_lengths[: model.high_replay_buffer.size()]
    assert lengths.min() >= 1 and lengths.max() <= 3


def test_windows_are_stored_consistently():
    """Each stored window starts where the previous one of the same episode ended, and carries c steps."""
    model = make_model(learning_starts=1000)  # warm-up only: windows of uniform random goals
    model.learn(100)
    buf = model.high_replay_buffer
    n = buf.size()
    assert n == 100 // 5
    obs, next_obs = buf.observations[:n, 0], buf.next_observations[:n, 0]
    np.testing.assert_array_equal(buf.window_observations[:n, 0], obs)
    # TinyPointEnv episodes are 25 steps = 5 windows: consecutive windows inside an episode chain up
    for i in range(n - 1):
        if (i + 1) % 5 != 0:
            np.testing.assert_allclose(obs[i + 1], next_obs[i], atol=1e-6)
    assert np.all(buf.window_lengths[:n] == 5)
    assert np.all(np.abs(buf.actions[:n, 0]) <= 3.0)  # goals in the goal range
    # timeouts (episode ends at 25 steps) are flagged, and not treated as terminal
    assert buf.timeouts[:n, 0].sum() == 4 and buf.dones[:n, 0].sum() == 4


def test_high_level_reward_is_the_scaled_sum_of_env_rewards():
    rewards = []

    class Recorder(gym.Wrapper):
        def step(self, action):
            out = super().step(action)
            rewards.append(out[1])
            return out

    env = make_vec_env(lambda: Recorder(TinyPointEnv()), n_envs=1, seed=3)
    model = HIRO("MlpPolicy", env, seed=3, c=5, reward_scale=0.1, **SMALL)
    model.learn(50)
    sums = 0.1 * np.array(rewards[:50]).reshape(10, 5).sum(1)
    np.testing.assert_allclose(model.high_replay_buffer.rewards[:10, 0], sums, rtol=1e-5)


def test_low_level_transitions_use_the_intrinsic_reward_and_goal_transition():
    model = make_model(learning_starts=1000)
    model.learn(20)
    buf = model.replay_buffer
    obs, next_obs = buf.observations[:20, 0], buf.next_observations[:20, 0]
    # low-level input is [x, y, gx, gy] (target hidden); reward = -||s + g - s'||, next goal = s + g - s'
    goal, next_goal = obs[:, 2:], next_obs[:, 2:]
    np.testing.assert_allclose(next_goal, obs[:, :2] + goal - next_obs[:, :2], atol=1e-5)
    np.testing.assert_allclose(buf.rewards[:20, 0], -np.sqrt((next_goal**2).sum(1) + 1e-10), atol=1e-5)


def test_predict_sets_a_new_goal_every_c_steps_and_at_episode_start():
    model = make_model()
    env = TinyPointEnv()
    obs, _ = env.reset(seed=0)
    state, starts = None, np.array([True])
    subgoals = []
    for t in range(12):
        _, state = model.predict(obs[None], state=state, episode_start=starts, deterministic=True)
        subgoals.append(state[0].copy())
        assert state[1][0] == t % 5 + 1  # steps since the last goal
        obs, *_ = env.step(env.action_space.sample())
        starts = np.array([False])
    changes = [t for t in range(1, 12) if not np.allclose(subgoals[t], subgoals[t - 1])]
    assert changes == [5, 10]
    # an episode start forces a new goal
    _, state2 = model.predict(obs[None], state=state, episode_start=np.array([True]), deterministic=True)
    assert state2[1][0] == 1


def test_predict_single_and_vectorized_observations():
    model = make_model()
    obs = np.zeros(4, dtype=np.float32)
    action, _state = model.predict(obs, deterministic=True)
    assert action.shape == (2,)
    actions, states = model.predict(np.zeros((3, 4), dtype=np.float32), deterministic=True)
    assert actions.shape == (3, 2) and states[0].shape == (3, 2)


def test_evaluate_policy_runs_the_hierarchy():
    model = make_model(n_envs=2)
    mean, _ = evaluate_policy(model, model.get_env(), n_eval_episodes=4)
    assert np.isfinite(mean)


@pytest.mark.parametrize("overlap", [True, False])
def test_same_seed_gives_identical_actions(overlap):
    actions = []
    for _ in range(2):
        model = make_model(seed=7, overlap_high_level=overlap)
        model.learn(150)
        obs = np.random.default_rng(0).uniform(-3, 3, (8, 4)).astype(np.float32)
        actions.append(model.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(actions[0], actions[1])


def test_save_load_round_trip_with_replay_buffers(tmp_path):
    model = make_model(n_envs=2)
    model.learn(200)
    model.save(tmp_path / "hiro")
    model.save_replay_buffer(tmp_path / "buffers")
    loaded = HIRO.load(tmp_path / "hiro", env=model.get_env())
    loaded.load_replay_buffer(tmp_path / "buffers")
    obs = np.random.default_rng(1).uniform(-3, 3, (5, 4)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    for name in ("policy", "high_policy"):
        for opt in ("actor", "critic"):
            a = getattr(getattr(model, name), opt).optimizer.state_dict()
            b = getattr(getattr(loaded, name), opt).optimizer.state_dict()
            for key in a["state"]:
                th.testing.assert_close(a["state"][key]["exp_avg"], b["state"][key]["exp_avg"])
    assert loaded.replay_buffer.size() == model.replay_buffer.size()
    np.testing.assert_array_equal(loaded.high_replay_buffer.window_actions, model.high_replay_buffer.window_actions)
    assert loaded.high_replay_buffer.low_actor is loaded.policy.actor
    # training resumes from the loaded state
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps >= 300


def _arrays(buffer) -> dict:
    """A buffer's array attributes, those of its dict attributes (``DictReplayBuffer``'s observations) included."""
    found = {}
    for name, value in vars(buffer).items():
        items = value.items() if isinstance(value, dict) else [(None, value)]
        found.update({(name, key): v for key, v in items if isinstance(v, np.ndarray)})
    return found


def _assert_same_arrays(a, b) -> None:
    arrays_a, arrays_b = _arrays(a), _arrays(b)
    assert arrays_a.keys() == arrays_b.keys()
    for key, value in arrays_a.items():
        assert value.shape == arrays_b[key].shape and value.dtype == arrays_b[key].dtype, key
        np.testing.assert_array_equal(value, arrays_b[key], err_msg=str(key))


def test_saved_replay_buffers_leave_out_their_unfilled_rows(tmp_path):
    """A part-filled buffer is written without its unfilled rows and loads back to the same full-capacity arrays; the
    saving model's buffers are left as they were."""
    model = make_model(n_envs=2)
    model.learn(200)
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    whole = pickle.dumps({"low": model.replay_buffer, "high": model.high_replay_buffer})
    assert (tmp_path / "buffers.pkl").stat().st_size < len(whole) / 4
    assert model.replay_buffer.observations.shape[0] == SMALL["buffer_size"] // 2  # per env
    assert model.high_replay_buffer.window_actions.shape[0] == SMALL["high_buffer_size"]
    loaded = make_model(n_envs=2)
    loaded.load_replay_buffer(tmp_path / "buffers.pkl")
    for name in ("replay_buffer", "high_replay_buffer"):
        saved, back = getattr(model, name), getattr(loaded, name)
        assert (back.pos, back.full) == (saved.pos, saved.full)
        _assert_same_arrays(saved, back)
    # the filled rows are sampled from as before, the rest filled on
    loaded.learn(600, reset_num_timesteps=False)
    assert loaded.high_replay_buffer.size() > model.high_replay_buffer.size()


def test_a_buffer_whose_unfilled_rows_hold_data_is_saved_whole(tmp_path):
    """After ``reset()`` the rows past ``pos`` still hold old transitions: the file keeps them, nothing is lost."""
    model = make_model()
    model.learn(200)
    model.replay_buffer.reset()
    model.high_replay_buffer.reset()
    model.save_replay_buffer(tmp_path / "buffers.pkl")
    loaded = make_model()
    loaded.load_replay_buffer(tmp_path / "buffers.pkl")
    assert loaded.replay_buffer.pos == 0 and loaded.replay_buffer.observations[:150].any()
    _assert_same_arrays(model.replay_buffer, loaded.replay_buffer)
    _assert_same_arrays(model.high_replay_buffer, loaded.high_replay_buffer)


@pytest.mark.parametrize("full", [False, True])
def test_compact_buffer_pickles_any_sb3_buffer_back_to_itself(full):
    """The wrapper ``save_replay_buffer`` pickles through takes SB3's own buffers too, dict observations included."""
    space = spaces.Dict({"observation": spaces.Box(-1, 1, (3,)), "desired_goal": spaces.Box(-1, 1, (2,))})
    buffer = DictReplayBuffer(8, space, spaces.Box(-1, 1, (2,)), device="cpu", n_envs=2)
    rng = np.random.default_rng(0)
    for _ in range(8 if full else 3):
        obs = {key: rng.uniform(-1, 1, (2, *box.shape)).astype(np.float32) for key, box in space.spaces.items()}
        buffer.add(obs, obs, rng.uniform(-1, 1, (2, 2)), rng.uniform(size=2), np.zeros(2), [{}, {}])
    back = pickle.loads(pickle.dumps(CompactBuffer(buffer)))
    assert type(back) is DictReplayBuffer and (back.pos, back.full) == (buffer.pos, buffer.full)
    _assert_same_arrays(buffer, back)
    assert back.sample(4).observations["observation"].shape == (4, 3)


def test_load_without_env_predicts(tmp_path):
    model = make_model()
    model.save(tmp_path / "hiro")
    loaded = HIRO.load(tmp_path / "hiro")
    obs = np.zeros((1, 4), dtype=np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


def test_checkpoint_callback_saves_both_buffers(tmp_path):
    model = make_model()
    model.learn(100, callback=CheckpointCallback(50, str(tmp_path), save_replay_buffer=True))
    saved = sorted(p.name for p in tmp_path.iterdir())
    assert any(name.startswith("rl_model_replay_buffer") for name in saved)
    fresh = make_model()
    fresh.load_replay_buffer(next(tmp_path.glob("rl_model_replay_buffer_100_steps.pkl")))
    # as in SB3, the checkpoint at step 100 is taken before that step's transition is stored
    assert fresh.replay_buffer.size() == 99
    assert fresh.high_replay_buffer.size() == 100 // 5 - 1


def test_explicit_goal_spec_and_presets():
    env = make_vec_env(TinyPointEnv, n_envs=1)
    model = HIRO("MlpPolicy", env, goal_space="x", **SMALL)
    assert model.resolved_goal_spec.goal_indices == (0,)
    model = HIRO(
        "MlpPolicy", env, goal_spec={"goal_indices": [1], "goal_half_range": [2.0], "hidden_indices": [2, 3]}, **SMALL
    )
    assert model.goal_action_space.shape == (1,)
    assert model.low_observation_space.shape == (2 + 1,)


@pytest.mark.parametrize("spec", [[0, 1], (0, 1), "xy", 0])
def test_a_goal_spec_that_is_not_a_spec_or_dict_is_refused(spec):
    """A list of dims (a natural slip for ``goal_spec={'goal_indices': [0, 1], ...}``) is named, not read as dict keys."""
    env = make_vec_env(TinyPointEnv, n_envs=1)
    with pytest.raises(TypeError, match=rf"goal_spec=.* must be a sb3_hiro.GoalSpec, a dict .* not a {type(spec).__name__}"):
        HIRO("MlpPolicy", env, goal_spec=spec, **SMALL)


def test_goal_half_range_overrides_the_spec_and_survives_save_load(tmp_path):
    default = make_model().goal_action_space
    model = make_model(goal_half_range=0.5)
    assert np.all(model.goal_action_space.high == 0.5) and model.goal_action_space.shape == default.shape
    per_dim = [0.5 * (i + 1) for i in range(default.shape[0])]
    model = make_model(goal_half_range=per_dim)
    assert np.allclose(model.goal_action_space.high, per_dim)
    model.learn(120)  # warm-up goals and corrections use the new range
    assert np.all(np.abs(model.high_replay_buffer.actions[: model.high_replay_buffer.pos]) <= np.asarray(per_dim) + 1e-6)
    model.save(tmp_path / "model")
    assert np.allclose(HIRO.load(tmp_path / "model").goal_action_space.high, per_dim)


# ------------------------------------------------------------------ bad input
class DictObsEnv(TinyPointEnv):
    def __init__(self):
        super().__init__()
        self.observation_space = spaces.Dict({"obs": spaces.Box(-10, 10, (4,))})


class DiscreteActionEnv(TinyPointEnv):
    def __init__(self):
        super().__init__()
        self.action_space = spaces.Discrete(3)


class UnboundedNoDefaultsEnv(gym.Env):
    observation_space = spaces.Box(-np.inf, np.inf, (3,), dtype=np.float32)
    action_space = spaces.Box(-1, 1, (1,), dtype=np.float32)


@pytest.mark.parametrize(
    ("env", "kwargs", "match"),
    [
        (DiscreteActionEnv(), {}, "continuous action space.*Discrete"),
        (DictObsEnv(), {}, "dict observation space, not MlpPolicy"),
        (
            TinyPointEnv(),
            {"goal_spec": {"goal_indices": (0, 9), "goal_half_range": (1, 1)}},
            r"goal_indices=\(0, 9\).*outside",
        ),
        (UnboundedNoDefaultsEnv(), {}, "publishes no HIRO defaults"),
        (UnboundedNoDefaultsEnv(), {"goal_spec": {"goal_indices": (0,)}}, "unbounded"),
        (TinyPointEnv(), {"c": 0}, "`c` must be a positive integer, got 0"),
        (TinyPointEnv(), {"train_freq": 0}, r"`train_freq` must be a positive integer or a \(positive integer, 'step'"),
        (TinyPointEnv(), {"train_freq": (0, "episode")}, r"`train_freq` must be .*, got \(0, 'episode'\)"),
        (TinyPointEnv(), {"train_freq": (1.5, "step")}, r"`train_freq` must be .*, got \(1.5, 'step'\)"),
        (TinyPointEnv(), {"reward_scale": -1.0}, "`reward_scale` must be positive, got -1.0"),
        (TinyPointEnv(), {"reward_scale": "big"}, "`reward_scale` must be positive, got 'big'"),
        (TinyPointEnv(), {"tau": 2.0}, r"`tau` must be in \(0, 1\], got 2.0"),
        (TinyPointEnv(), {"tau": 0}, r"`tau` must be in \(0, 1\], got 0"),
        (TinyPointEnv(), {"gamma": 1.5}, r"`gamma` must be in \[0, 1\], got 1.5"),
        (TinyPointEnv(), {"high_gamma": -0.1}, r"`high_gamma` must be in \[0, 1\], got -0.1"),
        (TinyPointEnv(), {"actor_learning_rate": -1e-4}, r"`actor_learning_rate` must be a float >= 0 or a schedule"),
        (TinyPointEnv(), {"high_learning_rate": "fast"}, r"`high_learning_rate` must be a float >= 0 or a schedule"),
        (TinyPointEnv(), {"learning_starts": -5}, r"`learning_starts` must be an integer >= 0, got -5"),
        (TinyPointEnv(), {"learning_starts": 10.5}, r"`learning_starts` must be an integer >= 0, got 10.5"),
        (TinyPointEnv(), {"gradient_steps": -2}, r"`gradient_steps` must be an integer >= 0, or -1 .*got -2"),
        (TinyPointEnv(), {"high_gradient_steps": 1.5}, r"`high_gradient_steps` must be an integer >= 0, got 1.5"),
        (TinyPointEnv(), {"n_correction_samples": 2.5}, r"`n_correction_samples` must be an integer >= 0, got 2.5"),
        (TinyPointEnv(), {"correction_std_scale": 0.0}, r"`correction_std_scale` must be positive, got 0.0"),
        (TinyPointEnv(), {"low_relabel_fraction": 1.5}, r"`low_relabel_fraction` must be in \[0, 1\], got 1.5"),
        (TinyPointEnv(), {"correction": "magic"}, "Unknown correction='magic'; allowed values"),
        (TinyPointEnv(), {"critic_loss": "l1"}, "Unknown critic_loss='l1'"),
        (TinyPointEnv(), {"critic_loss": ["huber"]}, r"Unknown critic_loss=\['huber'\]; allowed values"),
        (TinyPointEnv(), {"correction_dtype": "half"}, r"Unknown correction_dtype='half'; allowed values"),
        (TinyPointEnv(), {"goal_space": "xyz"}, "Unknown goal_space='xyz'"),
        (TinyPointEnv(), {"goal_half_range": -1.0}, r"goal_half_range=-1.0 must be one positive number or 2 of them"),
        (TinyPointEnv(), {"goal_half_range": [1.0, 2.0, 3.0]}, r"goal_half_range=\[1.0, 2.0, 3.0\] must be one positive"),
        (TinyPointEnv(), {"goal_half_range": "wide"}, r"goal_half_range='wide' must be one positive number"),
        (TinyPointEnv(), {"goal_half_range": 1.0, "goal_representation": "learned"}, "learned goals live in"),
        (TinyPointEnv(), {"exploration_noise": [0.1, 0.2, 0.3]}, r"`exploration_noise` must be .* list of 2 .*action"),
        (TinyPointEnv(), {"high_exploration_noise": -1.0}, r"`high_exploration_noise` must be a float >= 0"),
        (TinyPointEnv(), {"target_noise_clip": "wide"}, r"`target_noise_clip` must be a float >= 0"),
        (TinyPointEnv(), {"exploration_noise": [0.1, "x"]}, r"`exploration_noise` must be a float >= 0"),
        (TinyPointEnv(), {"target_policy_noise": [0.2, 0.05]}, r"set `high_target_policy_noise` too"),
        (
            TinyPointEnv(),
            {"target_policy_noise": [0.2, 0.05], "high_target_policy_noise": [0.1]},
            r"`high_target_policy_noise` must be .* list of 2 .*goal",
        ),
    ],
)
def test_bad_input_gets_a_clear_error(env, kwargs, match):
    with pytest.raises(ValueError, match=match):
        HIRO("MlpPolicy", env, **kwargs)


@pytest.mark.parametrize(
    "policy, error",
    [("CnnPolicy", ValueError), (SACPolicy, TypeError), (th.nn.Linear, TypeError), (3, TypeError)],
)
def test_a_policy_that_is_not_td3s_is_a_clear_error(policy, error):
    allowed = r"`policy` must be one of \['MlpPolicy', 'MultiInputPolicy'\] or a subclass of stable_baselines3's TD3Policy"
    with pytest.raises(error, match=allowed):
        HIRO(policy, TinyPointEnv())
    assert isinstance(HIRO(TD3Policy, TinyPointEnv()).policy, TD3Policy)


def test_policy_aliases_are_exported_as_in_sb3():
    import sb3_hiro

    assert HIRO.policy_aliases == {"MlpPolicy": sb3_hiro.MlpPolicy, "MultiInputPolicy": sb3_hiro.MultiInputPolicy}
    assert all(issubclass(policy, TD3Policy) for policy in HIRO.policy_aliases.values())


@pytest.mark.parametrize("total_timesteps", [-5, "abc", float("nan"), float("inf"), True, None])
def test_learn_with_bad_total_timesteps_is_a_clear_error(total_timesteps):
    model = HIRO("MlpPolicy", TinyPointEnv(), learning_starts=10, policy_kwargs={"net_arch": [8]})
    with pytest.raises(ValueError, match=r"`total_timesteps` must be a finite number >= 0 \(e.g. 1e7\), got "):
        model.learn(total_timesteps)
    assert model.num_timesteps == 0
    model.learn(np.int64(20)).learn(2e1, reset_num_timesteps=False)  # numpy and float step counts, as in 1e7
    assert model.num_timesteps == 40


def test_edge_values_that_are_allowed():
    # -1 gradient steps (as many as env steps), a whole float warm-up (rl-zoo YAML's !!float), tau 1, gamma 0 or 1,
    # a learning-rate schedule and 0 random correction candidates (the original goal and the achieved change only)
    model = make_model(
        gradient_steps=-1,
        learning_starts=50.0,
        tau=1.0,
        gamma=0.0,
        high_gamma=1.0,
        learning_rate=lambda progress: 1e-3 * progress,
        n_correction_samples=0,
    )
    model.learn(120)
    assert model.num_timesteps == 120


def test_target_policy_noise_per_dim_in_each_levels_units():
    """TD3's target smoothing noise: given per dim in env action / goal units, clipped per dim."""
    model = make_model(
        target_policy_noise=[0.2, 0.05],
        target_noise_clip=[0.5, 0.1],
        high_target_policy_noise=0.3,
        high_target_noise_clip=0.6,
    )
    low_std, low_clip = model.low_learner.target_noise  # TinyPointEnv: actions +-1, goals +-3
    np.testing.assert_allclose(low_std.numpy(), [0.2, 0.05])
    np.testing.assert_allclose(low_clip.numpy(), [0.5, 0.1])
    high_std, high_clip = model.high_learner.target_noise
    np.testing.assert_allclose(high_std.numpy(), [0.1, 0.1], rtol=1e-6)
    np.testing.assert_allclose(high_clip.numpy(), [0.2, 0.2], rtol=1e-6)

    # the noise the low level's TD target sees: next actions minus the target actor's
    n = 20_000
    policy = model.policy
    observations = th.zeros((n, *policy.observation_space.shape))
    seen = {}
    critic_target = policy.critic_target.forward

    def spy(obs, actions):
        seen["actions"] = actions
        return critic_target(obs, actions)

    policy.critic_target.forward = spy
    data = ReplayBufferSamples(observations, th.zeros((n, 2)), observations, th.zeros((n, 1)), th.zeros((n, 1)))
    td3_update(policy, data, 0.99, model.low_learner.target_noise, False, model.tau, model.critic_loss)
    with th.no_grad():
        noise = seen["actions"] - policy.actor_target(observations)
    assert (noise.abs().amax(dim=0) <= th.tensor([0.5, 0.1]) + 1e-5).all()
    std = noise.std(dim=0).numpy()
    assert 0.17 < std[0] < 0.2 and 0.04 < std[1] < 0.05  # truncated at 2.5 and 2 stds


def test_default_target_noise_is_the_releases_absolute_value():
    model = make_model()
    np.testing.assert_allclose(model.low_learner.target_noise[0].numpy(), [0.2, 0.2])
    np.testing.assert_allclose(model.high_learner.target_noise[1].numpy(), [0.5 / 3, 0.5 / 3], rtol=1e-6)


def test_loading_for_other_spaces_is_a_clear_error(tmp_path):
    model = make_model()
    model.save(tmp_path / "hiro")

    class OtherEnv(TinyPointEnv):
        def __init__(self):
            super().__init__()
            self.observation_space = spaces.Box(-10.0, 10.0, (6,), dtype=np.float32)

    with pytest.raises(ValueError, match="Observation spaces do not match"):
        HIRO.load(tmp_path / "hiro", env=make_vec_env(OtherEnv))


def test_loading_a_foreign_replay_buffer_is_a_clear_error(tmp_path):
    from stable_baselines3.common.save_util import save_to_pkl

    save_to_pkl(tmp_path / "td3_buffer.pkl", [1, 2, 3])
    model = make_model()
    with pytest.raises(ValueError, match="does not hold HIRO replay buffers"):
        model.load_replay_buffer(tmp_path / "td3_buffer.pkl")


def test_critic_weight_decay_applies_to_both_critics_only(tmp_path):
    model = make_model(critic_weight_decay=1e-4)
    model.save(tmp_path / "model")
    for policy in (model.policy, model.high_policy, *(lambda m: (m.policy, m.high_policy))(HIRO.load(tmp_path / "model"))):
        assert all(group["weight_decay"] == 1e-4 for group in policy.critic.optimizer.param_groups)
        assert all(group["weight_decay"] == 0 for group in policy.actor.optimizer.param_groups)
    assert all(group["weight_decay"] == 0 for group in make_model().policy.critic.optimizer.param_groups)


@pytest.mark.parametrize("value", [-1e-4, "1e-4", True, None])
def test_critic_weight_decay_rejects_bad_values(value):
    with pytest.raises(ValueError, match="critic_weight_decay"):
        make_model(critic_weight_decay=value)


@pytest.mark.parametrize("handle", [True, False])
def test_time_limit_is_terminal_only_when_asked(handle):
    """handle_timeout_termination=False: an episode cut by the time limit is a terminal state at both levels."""
    model = make_model(handle_timeout_termination=handle, learning_starts=1000)
    model.learn(200)  # TinyPointEnv's episodes are cut at 50 steps: 4 time limits, no real termination
    assert model.replay_buffer.handle_timeout_termination is handle
    assert model.high_replay_buffer.handle_timeout_termination is handle
    low = model.replay_buffer
    ends = low.dones[: low.size()].astype(bool)
    assert ends.sum() >= 3
    assert (low.dones[: low.size()] * (1 - low.timeouts[: low.size()])).sum() == (0 if handle else ends.sum())
    high = model.high_replay_buffer
    masked = high.dones[: high.size()] * (1 - high.timeouts[: high.size()])
    assert masked.sum() == (0 if handle else high.dones[: high.size()].sum())
    with pytest.raises(ValueError, match="handle_timeout_termination"):
        make_model(handle_timeout_termination="no")


def test_vec_normalize_keeps_goals_windows_and_rewards_raw(tmp_path):
    """Under VecNormalize the buffers hold raw states; goals, h and the intrinsic reward are in raw goal units."""
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env(TinyPointEnv, n_envs=2, seed=0), norm_obs=True, norm_reward=True)
    model = HIRO("MlpPolicy", env, seed=0, c=5, **SMALL)
    model.learn(400)
    high = model.high_replay_buffer
    n = high.size()
    assert np.all(np.abs(high.actions[:n, 0]) <= 3.0 + 1e-5)  # stored goals: inside the goal range
    windows, lengths = high.window_observations[:n], high.window_lengths[:n]
    # raw positions: a window starts at its stored s_t, and the point moves at most 1 per step in x and y
    np.testing.assert_allclose(windows[:, 0], high.observations[:n, 0])
    steps = np.abs(np.diff(windows[..., :2], axis=1))
    inside = np.arange(1, windows.shape[1])[None, :] < lengths[:, None]
    assert np.all(steps[inside] <= 1.0 + 1e-5)
    assert np.all(np.abs(windows[..., 2:]) <= 5.0 + 1e-5)  # the targets, raw
    # the low level's buffer: raw [x, y, goal] rows, and the intrinsic reward -||s + g - s'|| in raw units
    low = model.replay_buffer
    m = low.size()
    obs, next_obs = low.observations[:m].reshape(-1, 4), low.next_observations[:m].reshape(-1, 4)
    done = low.dones[:m].reshape(-1).astype(bool)
    expected = -np.linalg.norm(obs[:, :2] + obs[:, 2:] - next_obs[:, :2], axis=-1)
    np.testing.assert_allclose(low.rewards[:m].reshape(-1)[~done], expected[~done], atol=1e-4)
    assert np.all(np.abs(next_obs[:, :2] - obs[:, :2])[~done] <= 1.0 + 1e-5)
    # the networks read normalised states
    assert not np.allclose(model._forms.low_network_input(obs[:5]), obs[:5])

    # saved with its VecNormalize statistics, the model predicts the same after loading
    env.training = False  # as for an evaluation: the statistics stay as saved
    model.save(tmp_path / "model")
    env.save(str(tmp_path / "vecnormalize.pkl"))
    obs = env.reset()
    actions, state = model.predict(obs, deterministic=True)
    env2 = VecNormalize.load(str(tmp_path / "vecnormalize.pkl"), make_vec_env(TinyPointEnv, n_envs=2, seed=0))
    env2.training = False
    loaded = HIRO.load(tmp_path / "model", env=env2)
    actions2, state2 = loaded.predict(obs, deterministic=True)
    np.testing.assert_allclose(actions, actions2, atol=1e-5)
    np.testing.assert_allclose(state[0], state2[0], atol=1e-4)


def test_learned_representation_refuses_normalised_observations():
    from stable_baselines3.common.vec_env import VecNormalize

    env = VecNormalize(make_vec_env(TinyPointEnv, n_envs=1, seed=0))
    with pytest.raises(ValueError, match="norm_obs"):
        HIRO("MlpPolicy", env, goal_representation="learned", **SMALL)


class _NanAt(gym.Wrapper):
    """TinyPointEnv that returns a NaN in observation dim 1 (or in the reward) at its ``at``-th step."""

    def __init__(self, env: gym.Env, at: int, in_reward: bool = False) -> None:
        super().__init__(env)
        self.at, self.in_reward, self.count = at, in_reward, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.count += 1
        if self.count == self.at:
            if self.in_reward:
                reward = float("nan")
            else:
                obs = obs.copy()
                obs[1] = np.inf
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("in_reward", [False, True])
def test_non_finite_observations_and_rewards_are_refused_at_collection(in_reward):
    env = make_vec_env(lambda: _NanAt(TinyPointEnv(), at=80, in_reward=in_reward), n_envs=1)
    model = HIRO("MlpPolicy", env, seed=0, c=5, **SMALL)
    with pytest.raises(ValueError, match="non-finite") as error:
        model.learn(200)
    message = str(error.value)
    assert "env 0" in message and "VecCheckNan" in message and "step 80" in message
    assert ("reward = nan" in message) if in_reward else ("observation dims [1]" in message)
    # nothing of the bad step was stored, and the networks are finite
    assert model.replay_buffer.size() == 79
    assert np.isfinite(model.replay_buffer.observations[:79]).all() and np.isfinite(model.replay_buffer.rewards[:79]).all()
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


def test_predict_refuses_a_non_finite_observation():
    model = make_model()
    with pytest.raises(ValueError, match=r"predict.*observation dims \[0\]"):
        model.predict(np.array([np.nan, 0.0, 1.0, 1.0], dtype=np.float32))


def test_predict_refuses_a_state_or_episode_start_it_did_not_return():
    model = make_model()
    obs = np.zeros((2, 4), dtype=np.float32)
    _, state = model.predict(obs)
    for bad in [("x",), (state[0],), (*state, state[1]), ("a", state[1])]:
        with pytest.raises(ValueError, match=r"predict state must be \(subgoals of shape \(2, 2\), steps of shape \(2,\)\)"):
            model.predict(obs, state=bad)
    with pytest.raises(ValueError, match=r"got shapes \(1, 2\) and \(1,\)"):
        model.predict(obs, state=(state[0][:1], state[1][:1]))
    with pytest.raises(ValueError, match=r"episode_start=.* one flag per observation \(2\), got 3"):
        model.predict(obs, state=state, episode_start=np.array([True, False, True]))
    model.predict(obs, state=state, episode_start=np.array([True, False]))  # the right ones still work


@pytest.mark.parametrize("name", ["buffer_size", "batch_size"])
@pytest.mark.parametrize("value", [0, -5])
def test_buffer_and_batch_sizes_must_be_positive(name, value):
    with pytest.raises(ValueError, match=f"`{name}` must be a positive integer, got {value}"):
        make_model(**{name: value})


def test_load_names_the_algorithm_that_saved_another_zip(tmp_path):
    from stable_baselines3 import TD3

    TD3("MlpPolicy", "Pendulum-v1", buffer_size=100).save(tmp_path / "td3")
    with pytest.raises(ValueError, match=r"td3 is not a HIRO model: it was saved by stable_baselines3's TD3"):
        HIRO.load(tmp_path / "td3")
    with open(tmp_path / "td3.zip", "rb") as f, pytest.raises(ValueError, match="not a HIRO model"):
        HIRO.load(f)
    make_model().save(tmp_path / "hiro")
    assert isinstance(HIRO.load(tmp_path / "hiro.zip"), HIRO)


def test_building_a_model_on_a_float64_env_warns_nothing():
    import warnings

    import sb3_hiro_envs  # noqa: F401

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        HIRO("MlpPolicy", "PointMaze-v0", buffer_size=100, high_buffer_size=100)


def test_a_list_train_freq_is_the_tuple_it_spells():
    """YAML and JSON give ``[1, "episode"]``: HIRO reads it as ``(1, "episode")``, not as a step count."""
    model = make_model(train_freq=[1, "episode"])
    assert model.train_freq == TrainFreq(1, TrainFrequencyUnit.EPISODE)
    with pytest.raises(ValueError, match=r"`train_freq` must be .*, got \(0, 'episode'\)"):
        make_model(train_freq=[0, "episode"])


def test_episode_bursts_update_both_levels_with_the_peers_counts():
    """train_freq=(1, "episode"), gradient_steps=-1: at each episode's end, one low-level update per env step of
    the episode and one high-level update per high_train_freq steps (HRAC's PyTorch HIRO's schedule)."""
    model = make_model(train_freq=(1, "episode"), gradient_steps=-1, high_train_freq=5, learning_starts=50)
    model.learn(50)  # the warm-up: two episodes of 25 steps, no update
    assert model._n_updates == 0 and model._n_high_updates == 0
    for episode in range(1, 4):
        model.learn(25, reset_num_timesteps=False)
        model._join_high_level()
        assert model._n_updates == 25 * episode
        assert model._n_high_updates == 5 * episode


@pytest.mark.parametrize("overlap", [True, False])
@pytest.mark.parametrize("flush", [True, False])
def test_learn_flushes_denormals_in_both_threads_and_restores_the_setting(flush: bool, overlap: bool) -> None:
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_hiro.hiro import denormals_flushed

    seen = {"main": set(), "high": set()}

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            seen["main"].add(denormals_flushed())
            return True

    model = make_model(flush_denormal=flush, overlap_high_level=overlap)
    update = model.high_learner.update

    def recorded(*args, **kwargs):
        seen["high"].add(denormals_flushed())
        return update(*args, **kwargs)

    model.high_learner.update = recorded
    assert not denormals_flushed()
    model.learn(300, callback=Record())
    assert seen == {"main": {flush}, "high": {flush}}
    assert not denormals_flushed()  # as before learn


def _high_level_threads() -> list:
    import threading

    from sb3_hiro.high_level import HIGH_LEVEL_THREAD

    return [thread for thread in threading.enumerate() if thread.name.startswith(HIGH_LEVEL_THREAD)]


@pytest.mark.parametrize("interrupt", [KeyboardInterrupt, RuntimeError])
def test_the_high_level_thread_ends_with_learn_on_return_exception_or_interrupt(interrupt) -> None:
    from stable_baselines3.common.callbacks import BaseCallback

    class Stop(BaseCallback):
        """Raises once the high level has had a background job (past the warm-up)."""

        def _on_step(self) -> bool:
            if self.model.num_timesteps > 150:
                raise interrupt("stop")
            return True

    model = make_model(overlap_high_level=True)
    model.learn(120)
    assert model._n_high_updates > 0 and not _high_level_threads()  # returned: the thread ended
    with pytest.raises(interrupt, match="stop"):
        model.learn(300, callback=Stop(), reset_num_timesteps=False)
    assert not _high_level_threads() and not model._high_job.running
    updates = model._n_high_updates
    model.learn(100, reset_num_timesteps=False)  # a new learn starts a new thread
    assert model._n_high_updates > updates and not _high_level_threads()


def test_a_failing_high_level_job_raises_from_learn_and_its_thread_ends() -> None:
    model = make_model(overlap_high_level=True)

    def failing(*args, **kwargs):
        raise FloatingPointError("high-level update failed")

    model.high_learner.update = failing
    with pytest.raises(FloatingPointError, match="high-level update failed"):
        model.learn(300)
    assert not _high_level_threads()


def test_the_low_levels_normalised_input_is_vec_normalizes_own_normalisation_of_the_state() -> None:
    """Under VecNormalize, the low level reads [state part of normalize_obs(s), g]: its goal stays in goal units."""
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_hiro import GoalSpec

    env = VecNormalize(make_vec_env(TinyPointEnv, n_envs=1, seed=0), norm_obs=True)
    spec = GoalSpec(goal_indices=(0, 1), goal_half_range=(3.0, 3.0), hidden_indices=(3,), zeroed_indices=(0,))
    model = HIRO("MlpPolicy", env, goal_spec=spec, seed=0, c=5, **SMALL)
    model.learn(100)  # VecNormalize's statistics move away from 0 and 1
    rng = np.random.default_rng(0)
    obs = rng.uniform(-5, 5, (6, 4)).astype(np.float32)
    goal = rng.uniform(-3, 3, (6, 2)).astype(np.float32)
    expected = model.low_input(env.normalize_obs(obs), goal)
    np.testing.assert_allclose(model._forms.low_network_input(model.low_input(obs, goal)), expected, rtol=1e-6, atol=1e-6)
    assert np.all(expected[:, 0] == 0)  # a zeroed dim stays 0
    tensor = model._forms.low_network_input(th.as_tensor(model.low_input(obs, goal)))
    np.testing.assert_allclose(tensor.numpy(), expected, rtol=1e-6, atol=1e-6)
