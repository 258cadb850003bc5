"""
The forms of HIRO's observations: flat or Dict, raw or normalised.

Everything HIRO stores and computes (goals, the goal transition h, the intrinsic reward, the c-step
windows) is in raw observation units on one flat vector per state. Only the networks' inputs are
normalised, under a VecNormalize env, with its statistics of now, through its public
``normalize_obs`` and ``unnormalize_obs``; a Dict observation (``MultiInputPolicy``) is laid out flat
by :class:`sb3_hiro.dict_obs.DictLayout` and handed to the high level's network as a dict again.
:class:`ObservationForms` is the one place that turns one form into another.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import is_vectorized_observation
from stable_baselines3.common.vec_env import VecNormalize

from sb3_hiro.dict_obs import DictLayout
from sb3_hiro.goals import ArrayT, LowLevelInput


def flat_space(observation_space: spaces.Space) -> spaces.Box:
    """The observation as HIRO's windows and goals see it: the Box itself, or a Dict laid out flat."""
    if isinstance(observation_space, spaces.Dict):
        return DictLayout(observation_space).flat_space
    assert isinstance(observation_space, spaces.Box)
    return observation_space


class Step(NamedTuple):
    """A collection step's outcome in raw units (:meth:`ObservationForms.step_outcome`)."""

    next_obs: np.ndarray  # the true next states, flat (n_envs, obs_dim): a terminal one where an episode ended
    rewards: np.ndarray  # the original rewards, (n_envs,)
    dones: np.ndarray  # the episode ends, (n_envs,)
    infos: list[dict[str, Any]]
    new_raw_obs: Any  # the observations the envs go on from (the next episode's first where one ended), raw


class ObservationForms:
    """
    Turns env observations into the forms HIRO uses: flat raw rows (stored, and the goals' units), the
    high level's network input and the low level's.

    Its attribute ``low_input``, the low level's view of a flat observation (``[state, goal]``), is set
    once the model's goal space is built.

    :param observation_space: the env's observation space (a flat Box or a Dict of Boxes)
    :param vec_normalize: returns the env's VecNormalize wrapper, if any (it may change with ``set_env``)
    :param device: where the networks' inputs go
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        vec_normalize: Callable[[], VecNormalize | None],
        device: th.device,
    ) -> None:
        self.observation_space = observation_space
        self.layout = DictLayout(observation_space) if isinstance(observation_space, spaces.Dict) else None
        self.flat_space = self.layout.flat_space if self.layout is not None else flat_space(observation_space)
        self.low_input: LowLevelInput | None = None
        self._vec_normalize = vec_normalize
        self.device = device

    @property
    def normalizer(self) -> VecNormalize | None:
        """The VecNormalize env whose observation statistics the networks' inputs use, if any."""
        env = self._vec_normalize()
        return env if env is not None and env.norm_obs else None

    def flat(self, obs: Any) -> np.ndarray:
        """Env observations (a batch) as flat float32 rows: a Dict's entries laid out in a row."""
        if self.layout is not None:
            return self.layout.flatten(obs)
        return np.asarray(obs, dtype=np.float32).reshape(-1, self.flat_space.shape[0])

    def raw(self, obs: np.ndarray) -> np.ndarray:
        """Raw flat rows from the normalised ones a VecNormalize env returns."""
        env = self.normalizer
        return obs if env is None else np.asarray(env.unnormalize_obs(obs), dtype=np.float32)

    def normalised(self, obs: np.ndarray) -> np.ndarray:
        """Normalised flat rows (the networks' form) from raw ones; the rows themselves without VecNormalize."""
        env = self.normalizer
        return obs if env is None else np.asarray(env.normalize_obs(obs), dtype=np.float32)

    def unnormalized(self, obs: Any) -> Any:
        """An observation a VecNormalize env returned (e.g. a terminal one), raw, in the env's own form."""
        env = self._vec_normalize()
        return obs if env is None else env.unnormalize_obs(obs)

    def high_input(self, obs: np.ndarray | th.Tensor) -> th.Tensor | dict[str, th.Tensor]:
        """
        The high level's network input for normalised flat rows (:meth:`normalised`): a tensor, or a dict
        of tensors for a Dict observation (SB3's MultiInputPolicy).
        """
        tensor = th.as_tensor(obs, device=self.device)
        return tensor if self.layout is None else self.layout.unflatten(tensor)

    def high_samples(self, data: ReplayBufferSamples) -> ReplayBufferSamples:
        """A high-level batch as the high level's networks read it (a Dict observation's entries)."""
        if self.layout is None:
            return data
        return data._replace(
            observations=self.layout.unflatten(data.observations),
            next_observations=self.layout.unflatten(data.next_observations),
        )

    def low_network_input(self, low_obs: ArrayT) -> ArrayT:
        """
        The low level's network input for raw ``[state, goal]`` rows: under VecNormalize the state part is
        normalised by the env's ``normalize_obs`` (dims zeroed for the low level stay 0), the goal stays in
        goal units.
        """
        env = self.normalizer
        if env is None:
            return low_obs
        assert self.low_input is not None
        rows = low_obs.detach().cpu().numpy() if isinstance(low_obs, th.Tensor) else np.asarray(low_obs)
        state_dim = self.low_input.state_dim
        full = np.zeros((*rows.shape[:-1], self.flat_space.shape[0]), dtype=np.float32)
        full[..., self.low_input.state_indices] = rows[..., :state_dim]
        normalised = np.asarray(env.normalize_obs(full), dtype=np.float32)
        state = self.low_input.state(normalised)
        result = np.concatenate([state, rows[..., state_dim:]], axis=-1).astype(np.float32)
        if isinstance(low_obs, th.Tensor):
            return th.as_tensor(result, device=low_obs.device)  # type: ignore[return-value]
        return result  # type: ignore[return-value]

    def low_samples(self, data: ReplayBufferSamples) -> ReplayBufferSamples:
        """A low-level batch (raw ``[state, goal]`` rows) with its inputs as the low level's networks read them."""
        if self.normalizer is None:
            return data
        return data._replace(
            observations=self.low_network_input(data.observations),
            next_observations=self.low_network_input(data.next_observations),
        )

    def step_outcome(
        self, new_obs: Any, rewards: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]], num_timesteps: int
    ) -> Step:
        """
        A collection step's raw true next states (a VecEnv resets an env at its episode's end: the terminal
        state is in ``infos``) and original rewards, checked finite, and the raw observations the envs go on from.

        :param new_obs: the observations ``VecEnv.step`` returned
        :param rewards: its rewards
        :param dones: its episode ends
        :param infos: its infos
        :param num_timesteps: the env steps so far (for the error message)
        """
        venv = self._vec_normalize()
        new_raw_obs = new_obs if venv is None else venv.get_original_obs()
        next_obs = self.flat(new_raw_obs).copy()
        for i in np.flatnonzero(dones):
            if infos[i].get("terminal_observation") is not None:
                next_obs[i] = self.flat(self.unnormalized(infos[i]["terminal_observation"]))[0]
        # the original rewards: the high-level buffer normalises the window's sum when it is sampled, as SB3's do
        raw_rewards = rewards if venv is None else venv.get_original_reward()
        self.check_finite(next_obs, raw_rewards, where=f"collection, step {num_timesteps} (num_timesteps)")
        if dones.any():  # the first observations of the episodes that start now (the others are checked above)
            where = f"collection, the reset after step {num_timesteps} (num_timesteps)"
            self.check_finite(self.flat(new_raw_obs) * dones[:, None], where=where)
        return Step(next_obs, raw_rewards, dones, infos, new_raw_obs)

    def check_finite(self, obs: np.ndarray, rewards: np.ndarray | None = None, where: str = "predict") -> None:
        """
        Raise before a NaN or inf in an observation or a reward reaches the buffers or the networks.

        :param obs: flat observations, shape (n_envs, obs_dim)
        :param rewards: rewards, shape (n_envs,); None: observations only
        :param where: what the error names as the place
        """
        bad_obs = ~np.isfinite(obs)
        bad_rewards = (
            np.zeros(len(obs), dtype=bool) if rewards is None else ~np.isfinite(np.asarray(rewards, dtype=np.float64))
        )
        if not (bad_obs.any() or bad_rewards.any()):
            return
        problems = []
        for i in np.flatnonzero(bad_obs.any(axis=-1) | bad_rewards):
            parts = []
            if bad_obs[i].any():
                dims = np.flatnonzero(bad_obs[i])
                parts.append(f"observation dims {dims.tolist()} = {obs[i][dims].tolist()}")
            if bad_rewards[i]:
                parts.append(f"reward = {float(np.asarray(rewards)[i])}")
            problems.append(f"env {i}: " + ", ".join(parts))
        raise ValueError(
            f"HIRO got a non-finite value at {where}: " + "; ".join(problems) + ". It would spread into both levels' "
            "networks, so nothing of it was stored (the replay buffers and the networks are as before this step). Find "
            "where the env produces it, e.g. by wrapping it in stable_baselines3.common.vec_env.VecCheckNan(env, "
            "raise_exception=True)"
        )

    def predict_input(self, observation: np.ndarray | Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, bool]:
        """
        ``predict``'s observation as flat rows, checked finite: raw, as given (the networks' form), and
        whether it was a batch.

        :param observation: one observation or a batch, in the env's form (as the VecEnv returns it)
        """
        if self.layout is not None:
            if not isinstance(observation, Mapping):
                raise ValueError(
                    f"HIRO's predict takes a dict observation with the keys {self.layout.keys} for this Dict "
                    f"observation space, got {type(observation).__name__}"
                )
            vectorized = is_vectorized_observation(observation, self.observation_space)
            obs = self.layout.flatten(observation)
        else:
            obs = np.asarray(observation, dtype=np.float32)
            vectorized = is_vectorized_observation(obs, self.observation_space)
            obs = obs.reshape((-1, *self.flat_space.shape))
        self.check_finite(obs)
        return self.raw(obs), obs, vectorized

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_vec_normalize"] = None  # a reference into the model: set again when the model is built
        return state
