"""
Models and replay buffers saved by an earlier version load and act the same
(``tests/data/legacy/<case>.zip``, ``<case>_buffers.pkl``, ``<case>.npz``).

They were saved by the version of sb3-hiro before its modules were split (``sb3_hiro/hiro.py`` as one
class), by this file's ``python tests/test_legacy.py``. Each case is a tiny HIRO trained a few hundred
steps past ``learning_starts`` and saved with ``model.save`` and ``model.save_replay_buffer``;
``<case>.npz`` holds, for a fixed sequence of observations, the hierarchy's deterministic actions and
subgoals, the high level's goals, both levels' critic values on stored transitions, and one seeded
sample of each buffer (the high level's corrected). Do not write them again with a later version: their
point is to keep what an earlier one wrote.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from tiny_env import TinyGoalEnv

from sb3_hiro import HIRO
from sb3_hiro.dict_obs import SuccessInfo

HERE = Path(__file__).parent / "data" / "legacy"

TINY = {"policy_kwargs": {"net_arch": [16, 16]}, "learning_starts": 100, "buffer_size": 1000, "high_buffer_size": 200}
CASES: dict[str, dict[str, Any]] = {
    "pointmaze": {"env": "PointMaze-v0", "policy": "MlpPolicy", "kwargs": {}},
    "pointmaze_learned": {
        "env": "PointMaze-v0",
        "policy": "MlpPolicy",
        "kwargs": {
            "goal_representation": "learned",
            "representation_dim": 2,
            "representation_kwargs": {"net_arch": [16, 16]},
            "low_relabel_fraction": 0.5,
            "correction": "importance",
        },
    },
    "dict": {
        "env": "dict",
        "policy": "MultiInputPolicy",
        "kwargs": {"goal_spec": {"goal_half_range": 3.0, "zeroed": {"observation": (0, 1)}}, "c": 5},
    },
}
STEPS = 400
N_OBS = 24


def make_env(name: str):
    if name == "dict":
        return make_vec_env(TinyGoalEnv, n_envs=1, seed=0, wrapper_class=SuccessInfo)
    return make_vec_env(name, n_envs=1, seed=0)


def observations(env, n: int) -> tuple[Any, np.ndarray]:
    """``n`` observations of one env under random actions, stacked, and the episode starts."""
    env.seed(123)
    obs, rows, starts = env.reset(), [], []
    start = True
    rng = np.random.default_rng(0)
    for _ in range(n):
        rows.append(obs)
        starts.append(start)
        obs, _, dones, _ = env.step(rng.uniform(-1, 1, (1, *env.action_space.shape)).astype(np.float32))
        start = bool(dones[0])
    if isinstance(rows[0], dict):
        return {key: np.concatenate([row[key] for row in rows]) for key in rows[0]}, np.array(starts)
    return np.concatenate(rows), np.array(starts)


def expected(model: HIRO, obs: Any, starts: np.ndarray) -> dict[str, np.ndarray]:
    """What the test compares: the hierarchy's actions and subgoals, goals, critic values and buffer samples."""
    out: dict[str, np.ndarray] = {}
    state, actions, subgoals = None, [], []
    n = len(starts)
    for i in range(n):
        row = {key: value[i : i + 1] for key, value in obs.items()} if isinstance(obs, dict) else obs[i : i + 1]
        action, state = model.predict(row, state=state, episode_start=starts[i : i + 1], deterministic=True)
        actions.append(action)
        subgoals.append(state[0].copy())
    out["actions"] = np.concatenate(actions)
    out["subgoals"] = np.concatenate(subgoals)
    out["high_goals"] = model.high_policy.predict(obs, deterministic=True)[0]
    low = model.replay_buffer
    with th.no_grad():
        low_obs = th.as_tensor(low.observations[:32, 0])
        low_actions = th.as_tensor(low.actions[:32, 0])
        out["low_q"] = th.cat(model.policy.critic(low_obs, low_actions), dim=1).numpy()
        out["low_actor"] = model.policy.actor(low_obs).numpy()
    np.random.seed(0)
    samples = low.sample(16)
    out["low_sample_observations"] = samples.observations.numpy()
    out["low_sample_rewards"] = samples.rewards.numpy()
    np.random.seed(1)
    windows = model.high_replay_buffer.sample_windows(16)
    generator = th.Generator().manual_seed(0)
    data, _ = model.high_replay_buffer.relabel(windows, model.policy.actor, generator)
    out["high_sample_observations"] = data.observations.numpy()
    out["high_sample_actions"] = data.actions.numpy()
    out["high_sample_rewards"] = data.rewards.numpy()
    if model.goal_representation == "learned":
        with th.no_grad():
            flat = model.high_replay_buffer.observations[:32, 0]
            out["phi"] = model.representation(th.as_tensor(model.low_input.representation_input(flat))).numpy()
    out["num_timesteps"] = np.array(model.num_timesteps)
    out["low_size"] = np.array(low.size())
    out["high_size"] = np.array(model.high_replay_buffer.size())
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_a_model_and_buffers_saved_by_the_one_class_version_load_and_act_the_same(name: str) -> None:
    case = CASES[name]
    stored = dict(np.load(HERE / f"{name}.npz"))
    env = make_env(case["env"])
    model = HIRO.load(HERE / f"{name}.zip", env=env, device="cpu")
    model.load_replay_buffer(HERE / f"{name}_buffers.pkl")
    obs: Any = (
        stored.pop("obs")
        if "obs" in stored
        else {key.removeprefix("obs_"): stored.pop(key) for key in [k for k in stored if k.startswith("obs_")]}
    )
    starts = stored.pop("starts")
    values = expected(model, obs, starts)
    assert set(values) == set(stored)
    for key, value in stored.items():
        np.testing.assert_allclose(values[key], value, rtol=1e-6, atol=1e-6, err_msg=key)
    # and it trains on from there
    model.learn(60, reset_num_timesteps=False)
    assert model.num_timesteps == int(stored["num_timesteps"]) + 60


def main() -> None:
    th.set_num_threads(1)
    for name, case in CASES.items():
        env = make_env(case["env"])
        model = HIRO(case["policy"], env, seed=0, device="cpu", **{**TINY, **case["kwargs"]})
        model.learn(STEPS)
        model.save(HERE / f"{name}.zip")
        model.save_replay_buffer(HERE / f"{name}_buffers.pkl")
        # what a load gives (a learned representation's copy in the correction is synced at load, not saved)
        model = HIRO.load(HERE / f"{name}.zip", env=make_env(case["env"]), device="cpu")
        model.load_replay_buffer(HERE / f"{name}_buffers.pkl")
        obs, starts = observations(make_env(case["env"]), N_OBS)
        values = expected(model, obs, starts)
        obs_arrays = {f"obs_{key}": value for key, value in obs.items()} if isinstance(obs, dict) else {"obs": obs}
        np.savez(HERE / f"{name}.npz", starts=starts, **obs_arrays, **values)
        print(name, {key: value.shape for key, value in values.items()})


if __name__ == "__main__":
    main()
