"""HIRO with ``MultiInputPolicy`` on goal-conditioned Dict observations (observation / achieved_goal / desired_goal)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from tiny_env import TinyGoalEnv, TinyPointEnv

from sb3_hiro import HIRO
from sb3_hiro.dict_obs import DictLayout, SuccessInfo, dict_goal_spec, step_success

SMALL = dict(policy_kwargs=dict(net_arch=[32, 32]), learning_starts=50, buffer_size=2000, high_buffer_size=500, c=5)
SPEC = {"goal_half_range": 3.0, "zeroed": {"observation": (0, 1)}}


def make(n_envs: int = 1, **kwargs) -> HIRO:
    env = make_vec_env(TinyGoalEnv, n_envs=n_envs, seed=0, wrapper_class=SuccessInfo)
    return HIRO("MultiInputPolicy", env, seed=0, **{"goal_spec": SPEC, **SMALL, **kwargs})


def test_layout_flattens_and_unflattens_in_the_spaces_order() -> None:
    layout = DictLayout(TinyGoalEnv().observation_space)
    assert layout.keys == ["achieved_goal", "desired_goal", "observation"]
    obs = {"observation": np.arange(4.0), "achieved_goal": np.array([10.0, 11.0]), "desired_goal": np.array([20.0, 21.0])}
    flat = layout.flatten(obs)
    np.testing.assert_array_equal(flat, [[10, 11, 20, 21, 0, 1, 2, 3]])
    back = layout.unflatten(th.as_tensor(flat))
    np.testing.assert_array_equal(back["observation"].numpy(), [[0, 1, 2, 3]])


def test_goal_spec_by_key_addresses_achieved_goal_and_hides_desired_goal() -> None:
    layout = DictLayout(TinyGoalEnv().observation_space)
    spec = dict_goal_spec(layout, SPEC)
    assert spec.goal_indices == (0, 1) and spec.goal_half_range == (3.0, 3.0)
    assert spec.hidden_indices == (0, 1, 2, 3)  # achieved_goal and desired_goal: the low level reads observation only
    assert spec.zeroed_indices == (4, 5)


def test_goal_dims_by_key_join_entries_in_the_given_order() -> None:
    layout = DictLayout(TinyGoalEnv().observation_space)  # achieved_goal 0-1, desired_goal 2-3, observation 4-7
    spec = dict_goal_spec(
        layout, {"goal_dims": {"achieved_goal": None, "observation": (3, 2)}, "goal_half_range": (3, 3, 1, 1)}
    )
    assert spec.goal_indices == (0, 1, 7, 6) and spec.goal_half_range == (3.0, 3.0, 1.0, 1.0)
    assert spec.hidden_indices == (0, 1, 2, 3)


def test_goals_over_two_entries_learn_with_h_on_every_goal_dim() -> None:
    spec = {"goal_dims": {"achieved_goal": None, "observation": (2, 3)}, "goal_half_range": (3.0, 3.0, 1.0, 1.0)}
    model = make(goal_spec=spec)
    model.learn(200)
    assert model.resolved_goal_half_range.tolist() == [3.0, 3.0, 1.0, 1.0] and model.low_input.dim == 4 + 4
    buf, n = model.replay_buffer, model.replay_buffer.size()
    obs, next_obs = buf.observations[:n, 0], buf.next_observations[:n, 0]
    # the goal's last two dims follow the velocity (observation 2, 3) by h: g' = s + g - s'
    not_done = ~buf.dones[:n, 0].astype(bool)
    np.testing.assert_allclose((obs[:, 2:4] + obs[:, -2:] - next_obs[:, 2:4])[not_done], next_obs[not_done][:, -2:], atol=1e-5)


@pytest.mark.parametrize("n_envs", [1, 2])
def test_learn_save_load_predict_evaluate(n_envs: int, tmp_path) -> None:
    model = make(n_envs)
    assert type(model.high_policy).__name__ == "MultiInputPolicy" and type(model.policy).__name__ == "TD3Policy"
    model.learn(300)
    assert model.high_replay_buffer.size() > 0 and model._n_high_updates > 0
    # the low level's input: observation with x, y zeroed, then the goal; no achieved or desired goal
    low = model.replay_buffer.observations[: model.replay_buffer.size()].reshape(-1, model.low_input.dim)
    assert model.low_input.dim == 4 + 2 and np.all(low[:, :2] == 0)
    model.save(tmp_path / "model")
    model.save_replay_buffer(tmp_path / "buffers")
    env = model.get_env()
    loaded = HIRO.load(tmp_path / "model", env=env)
    loaded.load_replay_buffer(tmp_path / "buffers")
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    actions2, state2 = loaded.predict(obs, deterministic=True)
    np.testing.assert_allclose(actions, actions2, atol=1e-6)
    # the state carries the subgoal across calls, as for Box observations
    _, state3 = loaded.predict(obs, state=state2, episode_start=np.zeros(n_envs, dtype=bool), deterministic=True)
    np.testing.assert_allclose(state3[0], state2[0])
    loaded.learn(100, reset_num_timesteps=False)
    mean, _ = evaluate_policy(loaded, make_vec_env(TinyGoalEnv, n_envs=1, wrapper_class=SuccessInfo), n_eval_episodes=2)
    assert np.isfinite(mean)


def test_eval_callback_reports_the_envs_success() -> None:
    model = make()
    callback = EvalCallback(make_vec_env(TinyGoalEnv, n_envs=1, wrapper_class=SuccessInfo), eval_freq=100, n_eval_episodes=2)
    model.learn(200, callback=callback)
    assert len(callback._is_success_buffer) == 2  # the last evaluation's episodes, from info["is_success"]


@pytest.mark.parametrize(
    ("info", "success"),
    [({"is_success": True}, True), ({"success": 1.0}, True), ({"is_success": False, "success": True}, False), ({}, None)],
)
def test_step_success_reads_sb3s_key_then_gymnasium_robotics(info: dict, success: bool | None) -> None:
    assert step_success(info) is success


def test_a_string_env_id_gets_its_success_reported() -> None:
    gym.register("TinyGoal-v0", entry_point=TinyGoalEnv, max_episode_steps=25)
    model = HIRO("MultiInputPolicy", "TinyGoal-v0", goal_spec=SPEC, **SMALL)
    env = model.get_env()
    env.reset()
    _, _, _, infos = env.step(np.zeros((1, 2), dtype=np.float32))
    assert "is_success" in infos[0]


def test_mlp_policy_on_a_dict_env_names_multi_input_policy() -> None:
    with pytest.raises(ValueError, match="MultiInputPolicy"):
        HIRO("MlpPolicy", make_vec_env(TinyGoalEnv), goal_spec=SPEC)


def test_multi_input_policy_on_a_box_env_names_mlp_policy() -> None:
    with pytest.raises(ValueError, match="MlpPolicy"):
        HIRO("MultiInputPolicy", make_vec_env(TinyPointEnv))


def test_a_dict_without_the_goal_keys_needs_a_goal_spec() -> None:
    class NoGoals(gym.ObservationWrapper):
        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            self.observation_space = spaces.Dict({"state": env.observation_space})

        def observation(self, observation):
            return {"state": observation}

    env = make_vec_env(lambda: NoGoals(TinyPointEnv()))
    with pytest.raises(ValueError, match=r"lacks \['observation', 'achieved_goal', 'desired_goal'\]"):
        HIRO("MultiInputPolicy", env)
    # naming the keys of the env makes it work
    spec = {"goal_key": "state", "goal_dims": (0, 1), "goal_half_range": 3.0, "low_level_keys": ("state",)}
    HIRO("MultiInputPolicy", env, goal_spec=spec, **SMALL).learn(100)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ({"goal_key": "position"}, "no key 'position'"),
        ({"goal_dims": (0, 5), "goal_half_range": 1.0}, r"dims \[5\] of 'achieved_goal' do not exist"),
        ({"goal_half_range": 1.0, "zeroed": {"desired_goal": (0,)}}, "not read by the low level"),
        ({"goal_half_range": 1.0, "low_level_keys": ("velocity",)}, "no key 'velocity'"),
        ({"goal_indices": (0, 1)}, "Unknown key"),
        ({}, "pass goal_half_range"),
        ({"goal_key": "observation", "goal_dims": {"achieved_goal": None}}, "leave out goal_key"),
        ({"goal_dims": {}}, "names no key"),
        ({"goal_dims": {"achieved_goal": (0, 0)}, "goal_half_range": 1.0}, "names a dim twice"),
        ({"goal_dims": {"achieved_goal": None, "speed": (0,)}, "goal_half_range": 1.0}, "no key 'speed'"),
        ({"goal_dims": {"achieved_goal": None, "observation": (2,)}}, "'achieved_goal' and 'observation', which is unbounded"),
    ],
)
def test_bad_dict_goal_specs_are_named(spec: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        HIRO("MultiInputPolicy", make_vec_env(TinyGoalEnv), goal_spec=spec, **SMALL)


def test_goal_half_range_argument_fills_an_unbounded_goal() -> None:
    model = HIRO("MultiInputPolicy", make_vec_env(TinyGoalEnv), goal_spec={}, goal_half_range=2.0, **SMALL)
    assert model.resolved_goal_spec.goal_half_range == (2.0, 2.0)


@pytest.mark.parametrize(("env_id", "half_range", "zeroed"), [("PointMaze_UMaze-v3", 2.5, 2), ("AntMaze_UMaze-v5", 10.0, 0)])
def test_gymnasium_robotics_mazes_need_nothing_else(env_id: str, half_range: float, zeroed: int) -> None:
    gymnasium_robotics = pytest.importorskip("gymnasium_robotics")
    gym.register_envs(gymnasium_robotics)
    model = HIRO("MultiInputPolicy", env_id, learning_starts=50, buffer_size=1000, high_buffer_size=200, seed=0)
    spec = model.resolved_goal_spec
    assert spec.goal_half_range == (half_range, half_range) and len(spec.zeroed_indices) == zeroed
    model.learn(150)
    env = model.get_env()
    env.reset()
    _, _, _, infos = env.step(np.zeros((1, *model.action_space.shape), dtype=np.float32))
    assert "is_success" in infos[0]  # the env's info["success"], as SB3's evaluation reads it


def test_the_low_level_probe_reads_a_dict_observation() -> None:
    gymnasium_robotics = pytest.importorskip("gymnasium_robotics")
    gym.register_envs(gymnasium_robotics)
    from sb3_hiro.diagnostics import low_level_probe

    model = HIRO("MultiInputPolicy", "PointMaze_UMaze-v3", buffer_size=100, high_buffer_size=100, seed=0)

    def steer(low_obs: np.ndarray, deterministic: bool = True) -> np.ndarray:  # [observation (x, y zeroed), goal]
        return np.clip(30 * low_obs[:, -2:] - low_obs[:, 2:4], -1, 1).astype(np.float32)

    untrained = low_level_probe(model, "PointMaze_UMaze-v3", trials=20, fraction=0.1, seed=0)
    steered = low_level_probe(model, "PointMaze_UMaze-v3", trials=20, fraction=0.1, seed=0, low_level=steer)
    assert untrained.mean() > 0.9 and steered.mean() < 0.5
    # a goal of one dim has no x, y to probe
    one_dim = HIRO("MultiInputPolicy", "PointMaze_UMaze-v3", goal_spec={"goal_dims": (0,), "goal_half_range": 2.5}, seed=0)
    with pytest.raises(ValueError, match="needs x, y as the first two goal dims; this model's goals have 1 dim"):
        low_level_probe(one_dim, "PointMaze_UMaze-v3", trials=1)


def test_a_goal_over_two_entries_is_saved_and_loaded(tmp_path) -> None:
    spec = {"goal_dims": {"achieved_goal": None, "observation": (2, 3)}, "goal_half_range": (3.0, 3.0, 1.0, 1.0)}
    model = make(goal_spec=spec)
    model.learn(100)
    model.save(tmp_path / "model")
    loaded = HIRO.load(tmp_path / "model", env=model.get_env())
    assert loaded.resolved_goal_spec == model.resolved_goal_spec
    obs = model.get_env().reset()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_the_high_level_snapshot_reads_a_dict_observation() -> None:
    gymnasium_robotics = pytest.importorskip("gymnasium_robotics")
    gym.register_envs(gymnasium_robotics)
    from sb3_hiro.diagnostics import evaluation_windows, high_level_snapshot

    model = HIRO("MultiInputPolicy", "PointMaze_UMaze-v3", buffer_size=100, high_buffer_size=100, seed=0)
    windows = evaluation_windows(model, "PointMaze_UMaze-v3", seed=0, env_kwargs={"max_episode_steps": 30})
    obs, _ = gym.make("PointMaze_UMaze-v3").reset(seed=0)
    assert len(windows) == 30 // model.c and windows[0].state.shape == model.flat_observations(obs)[0].shape
    row = high_level_snapshot(model, "PointMaze_UMaze-v3", seed=0, env_kwargs={"max_episode_steps": 30})
    assert row["goal0_x"] == pytest.approx(windows[0].goal[0]) and 0.0 <= row["edge_share"] <= 1.0
