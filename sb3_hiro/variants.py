"""
The variants and ablations of HIRO that the paper evaluates (section 5 "Ablative Analysis", Table 1
and the appendix "Benchmark Details, FuN"), as the pieces :class:`sb3_hiro.HIRO` switches on.

All are off by default; the defaults are the authors' release.

- lower-level goal relabelling (HER-style, "With lower-level re-labelling"):
  :class:`GoalRelabelReplayBuffer`, ``HIRO(low_relabel_fraction=...)``
- low-level pre-training with Gaussian goals, then frozen ("With pre-training"):
  :func:`pretraining_goals`, ``HIRO(low_pretrain_steps=..., freeze_low_level=True)``
- the behaviour policy's log-probability of the low-level actions, for the appendix's
  importance-based relabelling: :func:`behaviour_log_probs`, ``HIRO(correction="importance")``
- FuN's learned goal representation ("FuN representation"), goals and low-level reward in ``phi(s)``:
  :mod:`sb3_hiro.representation`, ``HIRO(goal_representation="learned")``

The FuN correction and FuN's cosine reward are pure functions next to the paper's own:
:func:`sb3_hiro.correction.fun_transition_goals`, :func:`sb3_hiro.goals.cosine_intrinsic_reward`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_hiro.buffers import HIROReplayBuffer
from sb3_hiro.goals import INTRINSIC_REWARDS, goal_transition

#: Default std of the pre-training goals, in units of the goal half-range (the paper only says
#: "goals sampled from a Gaussian"; 0.5 is the spread the correction's candidates use).
PRETRAIN_GOAL_STD_SCALE = 0.5


def _scaled_reward(reward_fn: Callable[..., Any], scale: float, *args: Any) -> Any:
    """``scale * reward_fn(*args)``."""
    return scale * reward_fn(*args)


def make_intrinsic_reward(name: str, sparse_reward_radius: float = 1.0, scale: float = 1.0) -> Callable[..., Any]:
    """
    The low level's reward function ``r(s, g, s')`` named ``name`` (see ``sb3_hiro.goals.INTRINSIC_REWARDS``).

    :param name: ``"l2"`` (the paper's eq. (3)), ``"cosine"`` (FuN) or ``"sparse"``
    :param sparse_reward_radius: the radius of ``"sparse"`` (goal units)
    :param scale: the reward's factor (1: the paper's reward as it is)
    :return: a function of (goal dims of s, goal, goal dims of s'), on numpy arrays or tensors
    """
    if name not in INTRINSIC_REWARDS:
        raise ValueError(f"Unknown intrinsic_reward={name!r}; allowed values are {list(INTRINSIC_REWARDS)}")
    reward_fn = INTRINSIC_REWARDS[name]
    if name == "sparse":
        reward_fn = functools.partial(reward_fn, radius=sparse_reward_radius)
    return reward_fn if scale == 1.0 else functools.partial(_scaled_reward, reward_fn, float(scale))


def uniform_goals(n: int, half_range: np.ndarray) -> np.ndarray:
    """``n`` goals drawn uniformly from the goal range ``[-half_range, half_range]``, shape (n, G)."""
    return (np.random.uniform(-1.0, 1.0, size=(n, len(half_range))) * half_range).astype(np.float32)


def pretraining_goals(n: int, half_range: np.ndarray, std_scale: float = PRETRAIN_GOAL_STD_SCALE) -> np.ndarray:
    """
    Goals of the low level's pre-training: ``N(0, (std_scale * half_range)^2)`` per dim, clipped to the
    goal range (the paper: "pre-train the lower-level policy for 2M steps (using goals sampled from a
    Gaussian)").

    :param n: number of goals
    :param half_range: goal half-range, shape (G,)
    :param std_scale: the std in units of ``half_range``
    :return: the goals, shape (n, G)
    """
    goals = np.random.normal(size=(n, len(half_range))) * (std_scale * half_range)
    return np.clip(goals, -half_range, half_range).astype(np.float32)


def behaviour_log_probs(low_actor: th.nn.Module, low_obs: np.ndarray, scaled_action: np.ndarray) -> np.ndarray:
    """
    One step's term of the behaviour policy's log-probability, in eq. (5)'s units:
    ``-||a - mu_beta(s, g)||^2`` with actions scaled to [-1, 1], ``mu_beta`` the actor that acted.

    :param low_actor: the low-level actor that chose the action (before its exploration noise)
    :param low_obs: the low level's inputs ``[state, goal]``, shape (n, S + G)
    :param scaled_action: the actions taken, scaled to [-1, 1], shape (n, A)
    :return: shape (n,)
    """
    with th.no_grad():
        device = next(low_actor.parameters()).device
        mean = low_actor(th.as_tensor(low_obs, device=device)).cpu().numpy()
    return -((scaled_action - mean) ** 2).sum(-1).astype(np.float32)


class GoalRelabelReplayBuffer(HIROReplayBuffer):
    """
    The low level's replay buffer with HER-style goal relabelling (the paper's ablation "With
    lower-level re-labelling": "re-labeling experiences with randomly sampled goals").

    At sample time a fraction ``relabel_fraction`` of the transitions (each one independently) gets a
    new goal ``g~`` drawn uniformly from the goal range; its next goal becomes ``h(s, g~, s')`` and its
    reward ``r(s, g~, s')`` is recomputed. The stored transitions are never overwritten. For this the
    buffer also stores the raw goal dims of s and s' (the low level's input may zero some of them).

    The goal is the last ``goal_dim`` entries of the low level's input ``[state, goal]``.

    :param args: :class:`sb3_hiro.buffers.HIROReplayBuffer`'s arguments (SB3's ``ReplayBuffer``'s): the size,
        the low level's input space, the env's action space, ...
    :param goal_half_range: the goal half-range, shape (G,)
    :param relabel_fraction: probability that a sampled transition is relabelled, in [0, 1]
    :param intrinsic_reward: the reward to recompute (``"l2"``, ``"cosine"`` or ``"sparse"``)
    :param sparse_reward_radius: the radius of the ``"sparse"`` reward
    :param intrinsic_reward_scale: the reward's factor
    :param stored_dims: the width of what is stored of s and s' beside the transition (``None``: the goal dim)
    :param kwargs: :class:`sb3_hiro.buffers.HIROReplayBuffer`'s keyword arguments
    """

    state_goal_dims: np.ndarray
    next_state_goal_dims: np.ndarray

    def __init__(
        self,
        *args: Any,
        goal_half_range: Sequence[float] | np.ndarray = (1.0,),
        relabel_fraction: float = 0.0,
        intrinsic_reward: str = "l2",
        sparse_reward_radius: float = 1.0,
        intrinsic_reward_scale: float = 1.0,
        stored_dims: int | None = None,
        **kwargs: Any,
    ):
        if not 0.0 <= relabel_fraction <= 1.0:
            raise ValueError(f"`low_relabel_fraction` must be in [0, 1], got {relabel_fraction!r}")
        make_intrinsic_reward(intrinsic_reward)  # checks the name
        super().__init__(*args, **kwargs)
        self.goal_half_range = np.asarray(goal_half_range, dtype=np.float32)
        self.goal_dim = len(self.goal_half_range)
        self.relabel_fraction = float(relabel_fraction)
        self.intrinsic_reward = intrinsic_reward
        self.sparse_reward_radius = sparse_reward_radius
        self.intrinsic_reward_scale = float(intrinsic_reward_scale)
        width = self.goal_dim if stored_dims is None else stored_dims
        self.state_goal_dims = np.zeros((self.buffer_size, self.n_envs, width), dtype=np.float32)
        self.next_state_goal_dims = np.zeros_like(self.state_goal_dims)
        #: which transitions of the last sampled batch were relabelled
        self.last_relabelled = np.zeros(0, dtype=bool)

    def add(  # type: ignore[override]
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
        state_goal_dims: np.ndarray | None = None,
        next_state_goal_dims: np.ndarray | None = None,
    ) -> None:
        """
        SB3's ``add``, plus the raw goal dims of s and s' (shape (n_envs, G) each), which relabelling needs.
        """
        if state_goal_dims is None or next_state_goal_dims is None:
            raise ValueError("GoalRelabelReplayBuffer.add needs state_goal_dims and next_state_goal_dims")
        self.state_goal_dims[self.pos] = state_goal_dims
        self.next_state_goal_dims[self.pos] = next_state_goal_dims
        super().add(obs, next_obs, action, reward, done, infos)

    def _relabel(
        self, rows: np.ndarray, envs: np.ndarray, obs: np.ndarray, next_obs: np.ndarray, rewards: np.ndarray
    ) -> np.ndarray:
        """Relabel a ``relabel_fraction`` of the sampled transitions in place (goal, next goal, reward); return which."""
        relabel = np.random.random(len(rows)) < self.relabel_fraction
        if relabel.any():
            rows, envs = rows[relabel], envs[relabel]
            state, next_state = self.state_goal_dims[rows, envs], self.next_state_goal_dims[rows, envs]
            goals = uniform_goals(int(relabel.sum()), self.goal_half_range)
            scale = getattr(self, "intrinsic_reward_scale", 1.0)  # a buffer saved before the scale existed: 1
            reward_fn = make_intrinsic_reward(self.intrinsic_reward, self.sparse_reward_radius, scale)
            obs[relabel, -self.goal_dim :] = goals
            next_obs[relabel, -self.goal_dim :] = goal_transition(state, goals, next_state)
            rewards[relabel, 0] = reward_fn(state, goals, next_state)
        return relabel

    def _relabelled_rows(self, batch_inds: np.ndarray, env: VecNormalize | None) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """The sampled rows' env indices and SB3's five fields, relabelled (:meth:`_relabel`) and normalised."""
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs = self.observations[batch_inds, env_indices, :].copy()
        next_obs = self.next_observations[batch_inds, env_indices, :].copy()
        rewards = self.rewards[batch_inds, env_indices].reshape(-1, 1).copy()
        self.last_relabelled = self._relabel(batch_inds, env_indices, obs, next_obs, rewards)
        fields = self._transition_rows(
            batch_inds,
            env_indices,
            self._normalize_obs(obs, env),
            self._normalize_obs(next_obs, env),
            self._normalize_reward(rewards, env),
        )
        return env_indices, fields

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        _, data = self._relabelled_rows(batch_inds, env)
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))
