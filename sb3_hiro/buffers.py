"""
HIRO's replay buffers: the shared base of all of them, and the high level's, one entry per c-step window,
relabelled at sample time.

The low level's buffers of the variants build on the same base: :class:`sb3_hiro.variants.GoalRelabelReplayBuffer`
(HER-style relabelling) and :class:`sb3_hiro.representation.RepresentationReplayBuffer` (a learned goal
representation).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_hiro.correction import CORRECTION_DTYPES, CORRECTIONS, fun_transition_goals, off_policy_correction
from sb3_hiro.goals import GoalSpec, LowLevelInput


class HIROReplayBuffer(ReplayBuffer):
    """
    The base of HIRO's replay buffers: SB3's ``ReplayBuffer`` (its signature, storage and sampling),
    without ``optimize_memory_usage``, which the relabelling at sample time cannot use.

    :param buffer_size: maximum number of entries (per env)
    :param observation_space: the space of the stored observations
    :param action_space: the space of the stored actions
    :param device: PyTorch device of the samples
    :param n_envs: number of parallel envs
    :param optimize_memory_usage: not supported (must be False)
    :param handle_timeout_termination: treat time-limit ends as non-terminal
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
    ):
        if optimize_memory_usage:
            raise ValueError(f"{type(self).__name__} does not support optimize_memory_usage=True")
        super().__init__(buffer_size, observation_space, action_space, device, n_envs, False, handle_timeout_termination)

    def _check_not_empty(self) -> None:
        if self.size() == 0:
            raise ValueError(f"Cannot sample from an empty {type(self).__name__}: add() at least one entry first")

    def _transition_rows(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, obs: np.ndarray, next_obs: np.ndarray, rewards: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """SB3's five sampled fields of the rows ``(batch_inds, env_indices)``, with the observations and rewards given."""
        return (
            obs,
            self.actions[batch_inds, env_indices, :],
            next_obs,
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            rewards,
        )


class CompactBuffer:
    """
    A replay buffer as it is pickled by ``HIRO.save_replay_buffer``: without the rows it has never filled.

    An SB3 buffer allocates its full capacity up front, so a buffer saved early in training would write
    mostly zeros. This wrapper pickles each storage array (a direct attribute whose first dim is
    ``buffer_size``, or a value of a dict attribute, as the observations of a ``DictReplayBuffer``) cut at
    the filled size when every byte past it is zero, and unpickles to the buffer itself, each array
    zero-padded back to its full shape. It is lossless: an array whose unfilled tail holds data (e.g. after
    ``reset()``) is pickled whole.

    :param buffer: the replay buffer to pickle
    """

    def __init__(self, buffer: ReplayBuffer):
        self.buffer = buffer

    def __reduce__(self) -> tuple[Callable[..., ReplayBuffer], tuple[Any, ...]]:
        buffer = self.buffer
        getstate = getattr(buffer, "__getstate__", None)  # Python >= 3.11 gives every object one
        state = dict(getstate() if getstate is not None else buffer.__dict__)
        filled = buffer.buffer_size if buffer.full else buffer.pos
        full_shapes: dict[tuple[str, ...], tuple[int, ...]] = {}

        def cut(key: tuple[str, ...], value: Any) -> Any:
            if not (
                isinstance(value, np.ndarray)
                and value.dtype.kind in "biufc"
                and value.ndim > 0
                and value.shape[0] == buffer.buffer_size > filled
                and value.flags.c_contiguous
                and not value[filled:].view(np.uint8).any()
            ):
                return value
            full_shapes[key] = value.shape
            return value[:filled]

        for name, value in list(state.items()):
            if isinstance(value, dict):
                state[name] = {k: cut((name, k), v) for k, v in value.items()}
            else:
                state[name] = cut((name,), value)
        return _uncompacted, (type(buffer), state, full_shapes)


def _uncompacted(cls: type, state: dict[str, Any], full_shapes: dict[tuple[str, ...], tuple[int, ...]]) -> Any:
    """The buffer that :class:`CompactBuffer` pickled, its cut arrays zero-padded back to their full shapes."""
    for key, shape in full_shapes.items():
        holder = state
        for name in key[:-1]:
            holder = holder[name]
        cut = holder[key[-1]]
        padded = np.zeros(shape, dtype=cut.dtype)
        padded[: len(cut)] = cut
        holder[key[-1]] = padded
    buffer = cls.__new__(cls)
    if hasattr(buffer, "__setstate__"):
        buffer.__setstate__(state)
    else:
        buffer.__dict__.update(state)
    return buffer


def _check_correction(correction: str | None, correction_dtype: str) -> None:
    if correction not in CORRECTIONS:
        raise ValueError(f"Unknown correction={correction!r}; allowed values are {list(CORRECTIONS)}")
    if correction_dtype not in CORRECTION_DTYPES:
        raise ValueError(f"Unknown correction_dtype={correction_dtype!r}; allowed values are {list(CORRECTION_DTYPES)}")


class WindowSamples(NamedTuple):
    """High-level windows sampled from a :class:`HierarchicalReplayBuffer`, before the correction."""

    observations: th.Tensor  # s_t, (B, obs_dim)
    goals: th.Tensor  # stored g_t in goal units, (B, G)
    next_observations: th.Tensor  # s_{t+c}, (B, obs_dim)
    dones: th.Tensor  # terminal (not time-limit) ends, (B, 1)
    rewards: th.Tensor  # scaled reward sums, (B, 1)
    low_states: th.Tensor  # the low level's view of s_t .. s_{t+c-1}, (B, c, S)
    state_goal_dims: th.Tensor  # goal dims of s_t .. s_{t+c-1}, (B, c, G)
    window_actions: th.Tensor  # a_t .. a_{t+c-1} scaled to [-1, 1], (B, c, A)
    window_lengths: th.Tensor  # valid steps, (B,)
    final_goal_dims: th.Tensor  # goal dims of s_{t+c}, (B, G)
    behaviour_log_probs: th.Tensor | None = None  # -sum_i ||a_i - mu_beta(s_i, g_i)||^2, (B,); "importance" only


class HierarchicalReplayBuffer(HIROReplayBuffer):
    """
    Replay buffer of high-level transitions, one per window of (at most) c low-level steps.

    Each entry holds ``s_t``, the goal ``g_t``, the scaled reward sum, ``s_{t+c}``, done/timeout,
    the window's c states ``s_t .. s_{t+c-1}`` and c low-level actions ``a_t .. a_{t+c-1}`` (scaled to
    [-1, 1]), and the window's length (an episode can end mid-window). The stored goal is never
    overwritten: :meth:`sample` returns SB3 ``ReplayBufferSamples`` whose ``actions`` are the goals
    *corrected* for the current low-level policy (:func:`sb3_hiro.correction.off_policy_correction`),
    scaled to [-1, 1] like every SB3 buffer's actions.

    Like SB3's ``HerReplayBuffer`` holds its env, this buffer holds the current low-level actor by
    reference (:meth:`set_low_level_actor`); the reference is dropped when pickled and set again by
    ``HIRO.load_replay_buffer``.

    :param buffer_size: maximum number of windows
    :param observation_space: the environment's observation space (the high level's input)
    :param action_space: the goal space, ``Box(-half_range, half_range)``
    :param device: PyTorch device of the sampled tensors (and of the correction)
    :param n_envs: number of parallel envs (windows of all envs share one flat ring buffer)
    :param optimize_memory_usage: not supported (must be False)
    :param handle_timeout_termination: treat time-limit ends as non-terminal (the release: no
        terminal masking at the time limit)
    :param c: the window length, the paper's c
    :param low_action_dim: size of the low-level action
    :param goal_spec: the resolved goal spec (goal dims, their ranges, the low level's view)
    :param correction: ``"sampling"`` (the paper's correction), ``None`` (no correction), ``"fun"``
        (FuN's transition policy gradient: one sample around ``s_{t+c} - s_t``) or ``"importance"``
        (the appendix's importance-based relabelling; needs ``behaviour_log_probs`` in :meth:`add`)
    :param n_correction_samples: number of Gaussian candidates (the release: 8, so 10 in all)
    :param correction_std_scale: their standard deviation in units of the goal half-range (the release: 0.5)
    :param goal_half_range: the goals' half-range, if it is not the goal spec's (a learned goal
        representation: 1 on each of its dims, with ``low_input`` replaced by a
        :class:`sb3_hiro.representation.LearnedGoalInput`)
    :param correction_dtype: ``"float32"`` or ``"bfloat16"``: the dtype of the low-level actor's pass that
        scores the candidates (:func:`sb3_hiro.correction.candidate_log_probs`)
    """

    window_observations: np.ndarray
    window_actions: np.ndarray
    window_lengths: np.ndarray
    window_behaviour_log_probs: np.ndarray
    #: the goals' half-range if it is not ``goal_spec.half_range`` (class default: buffers pickled before it existed)
    goal_half_range: np.ndarray | None = None
    #: the dtype of the correction's actor pass (class default: buffers pickled before it existed)
    correction_dtype: str = "float32"

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        c: int = 10,
        low_action_dim: int = 1,
        goal_spec: GoalSpec | None = None,
        correction: str | None = "sampling",
        n_correction_samples: int = 8,
        correction_std_scale: float = 0.5,
        goal_half_range: np.ndarray | None = None,
        correction_dtype: str = "float32",
    ):
        _check_correction(correction, correction_dtype)
        if goal_spec is None:
            raise ValueError("HierarchicalReplayBuffer needs a goal_spec")
        if isinstance(observation_space, spaces.Box) and observation_space.dtype != np.float32:
            # the networks run in float32: store float32 whatever the env's dtype (MuJoCo envs give float64)
            # bounds cast first: Box would warn that it lowers their precision
            low, high = observation_space.low.astype(np.float32), observation_space.high.astype(np.float32)
            observation_space = spaces.Box(low, high, dtype=np.float32)
        # Windows end at different steps in different envs: one flat ring buffer for all envs.
        super().__init__(buffer_size, observation_space, action_space, device, 1, optimize_memory_usage)
        self.n_envs_collecting = n_envs
        self.handle_timeout_termination = handle_timeout_termination
        self.c = c
        self.goal_spec = goal_spec
        self.correction = correction
        self.n_correction_samples = n_correction_samples
        self.correction_std_scale = correction_std_scale
        self.correction_dtype = correction_dtype
        self.goal_half_range = None if goal_half_range is None else np.asarray(goal_half_range, dtype=np.float32)
        obs_dim = int(np.prod(self.obs_shape))
        self.low_input = LowLevelInput(goal_spec, obs_dim)
        self.window_observations = np.zeros((self.buffer_size, c, obs_dim), dtype=np.float32)
        self.window_actions = np.zeros((self.buffer_size, c, low_action_dim), dtype=np.float32)
        self.window_lengths = np.zeros((self.buffer_size,), dtype=np.int64)
        self.window_behaviour_log_probs = np.zeros((self.buffer_size,), dtype=np.float32)
        self.low_actor: Callable[[th.Tensor], th.Tensor] | None = None
        #: statistics of the last correction: how often each candidate won, mean shift from g_t
        self.last_correction_stats: dict[str, float] = {}

    def set_low_level_actor(self, low_actor: Callable[[th.Tensor], th.Tensor] | None) -> None:
        """
        Set the low-level actor the correction scores candidates with (held by reference).

        :param low_actor: maps ``[low-level state, goal]`` rows to actions in [-1, 1]
        """
        self.low_actor = low_actor

    def configure_correction(
        self, correction: str | None, correction_dtype: str = "float32", low_input: LowLevelInput | None = None
    ) -> None:
        """
        Set how the correction relabels the windows from now on (e.g. a loaded buffer for its model's settings).

        :param correction: as the constructor's ``correction``
        :param correction_dtype: as the constructor's ``correction_dtype``
        :param low_input: the low level's view of the stored states (``None``: keep this buffer's), e.g. a
            :class:`sb3_hiro.representation.LearnedGoalInput` for a learned goal representation
        """
        _check_correction(correction, correction_dtype)
        self.correction, self.correction_dtype = correction, correction_dtype
        if low_input is not None:
            self.low_input = low_input

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # Like HerReplayBuffer drops its env: the actor is set again on load
        state["low_actor"] = None
        return state

    def add(  # type: ignore[override]
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        goals: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        timeouts: np.ndarray,
        window_observations: np.ndarray,
        window_actions: np.ndarray,
        window_lengths: np.ndarray,
        behaviour_log_probs: np.ndarray | None = None,
    ) -> None:
        """
        Store k finished windows at once (k may be 0).

        :param obs: s_t, shape (k, obs_dim)
        :param next_obs: s_{t+c} (the state after the window's last step), shape (k, obs_dim)
        :param goals: g_t in goal units (not scaled), shape (k, goal_dim)
        :param reward: the scaled sum of env rewards over the window, shape (k,)
        :param done: whether the episode terminated at the window's end, shape (k,)
        :param timeouts: whether it was cut by the time limit, shape (k,)
        :param window_observations: s_t .. s_{t+c-1}, shape (k, c, obs_dim), rows past the length unused
        :param window_actions: a_t .. a_{t+c-1} scaled to [-1, 1], shape (k, c, action_dim)
        :param window_lengths: number of valid steps of each window, shape (k,)
        :param behaviour_log_probs: ``-sum_i ||a_i - mu_beta(s_i, g_i)||^2`` of each window under the
            actor that acted (0 for the warm-up's uniform actions), shape (k,); for ``"importance"``
        """
        k = len(obs)
        if k == 0:
            return
        if k > self.buffer_size:
            raise ValueError(f"Cannot add {k} windows to a buffer of size {self.buffer_size}")
        idx = (self.pos + np.arange(k)) % self.buffer_size
        self.observations[idx, 0] = obs
        self.next_observations[idx, 0] = next_obs
        self.actions[idx, 0] = goals
        self.rewards[idx, 0] = reward
        self.dones[idx, 0] = done
        self.timeouts[idx, 0] = timeouts if self.handle_timeout_termination else 0.0
        self.window_observations[idx] = window_observations
        self.window_actions[idx] = window_actions
        self.window_lengths[idx] = window_lengths
        if behaviour_log_probs is not None:
            self.window_behaviour_log_probs[idx] = behaviour_log_probs
        if self.pos + k >= self.buffer_size:
            self.full = True
        self.pos = int((self.pos + k) % self.buffer_size)

    def sample_windows(self, batch_size: int, env: VecNormalize | None = None) -> WindowSamples:
        """
        Sample windows uniformly, *without* correcting their goals yet (see :meth:`relabel`).

        :param batch_size: number of windows
        :param env: VecNormalize env to normalise observations and rewards with (optional)
        :return: the windows as tensors on the buffer's device
        """
        self._check_not_empty()
        upper_bound = self.buffer_size if self.full else self.pos
        return self.windows_at(np.random.randint(0, upper_bound, size=batch_size), env)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        """
        Sample windows uniformly, with their goals corrected for the current low-level actor (:meth:`relabel`).

        :param batch_size: number of windows
        :param env: VecNormalize env to normalise observations and rewards with (optional)
        :return: SB3 ``ReplayBufferSamples`` whose ``actions`` are the corrected goals, scaled to [-1, 1]
        """
        self._check_not_empty()
        return super().sample(batch_size, env)

    def windows_at(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> WindowSamples:
        """
        The windows stored at ``batch_inds``, before the correction (see :meth:`relabel`).

        :param batch_inds: indices into the buffer
        :param env: VecNormalize env to normalise observations and rewards with (optional)
        :return: the windows as tensors on the buffer's device
        """
        raw_window_obs = self.window_observations[batch_inds]
        window_obs = self.to_torch(raw_window_obs)
        return WindowSamples(
            observations=self.to_torch(self._normalize_obs(self.observations[batch_inds, 0], env)),
            goals=self.to_torch(self.actions[batch_inds, 0]),
            next_observations=self.to_torch(self._normalize_obs(self.next_observations[batch_inds, 0], env)),
            dones=self.to_torch(self.dones[batch_inds] * (1 - self.timeouts[batch_inds])),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_inds], env)),
            # the low level reads normalised states (VecNormalize); the goal dims stay raw
            low_states=self.low_input.state(self.to_torch(self._normalize_obs(raw_window_obs, env))),
            state_goal_dims=self.low_input.goal_dims(window_obs),
            window_actions=self.to_torch(self.window_actions[batch_inds]),
            window_lengths=self.to_torch(self.window_lengths[batch_inds]),
            final_goal_dims=self.low_input.goal_dims(self.to_torch(self.next_observations[batch_inds, 0])),
            behaviour_log_probs=(
                self.to_torch(self.window_behaviour_log_probs[batch_inds]) if self.correction == "importance" else None
            ),
        )

    def relabel(
        self,
        windows: WindowSamples,
        low_actor: Callable[[th.Tensor], th.Tensor] | None = None,
        generator: th.Generator | None = None,
    ) -> tuple[ReplayBufferSamples, dict[str, float]]:
        """
        Turn sampled windows into SB3 samples whose actions are the corrected goals, scaled to [-1, 1].

        :param windows: windows from :meth:`sample_windows`
        :param low_actor: the low-level actor to score candidates with (default: the one set by
            :meth:`set_low_level_actor`)
        :param generator: torch random generator of the Gaussian candidates (default: the global one)
        :return: the samples and the correction's statistics (empty without correction)
        """
        goals, stats = windows.goals, {}
        half_range = self.to_torch(self.goal_spec.half_range if self.goal_half_range is None else self.goal_half_range)
        if self.correction == "fun":
            achieved_change = windows.final_goal_dims - windows.state_goal_dims[:, 0]
            corrected = fun_transition_goals(achieved_change, half_range, generator=generator)
            stats = {"mean_shift": (corrected - goals).norm(dim=-1).mean().item()}
            goals = corrected
        elif self.correction is not None:
            low_actor = low_actor or self.low_actor
            if low_actor is None:
                raise RuntimeError("The correction needs the low-level actor: call set_low_level_actor() first")
            corrected, best = off_policy_correction(
                low_actor,
                low_states=windows.low_states,
                state_goal_dims=windows.state_goal_dims,
                actions=windows.window_actions,
                lengths=windows.window_lengths,
                original_goals=goals,
                final_goal_dims=windows.final_goal_dims,
                half_range=half_range,
                n_samples=self.n_correction_samples,
                std_scale=self.correction_std_scale,
                generator=generator,
                behaviour_log_probs=windows.behaviour_log_probs,
                dtype=self.correction_dtype,
            )
            stats = {
                "original_goal_rate": (best == 0).float().mean().item(),
                "achieved_change_rate": (best == 1).float().mean().item(),
                "mean_shift": (corrected - goals).norm(dim=-1).mean().item(),
            }
            goals = corrected
        samples = ReplayBufferSamples(
            windows.observations, goals / half_range, windows.next_observations, windows.dones, windows.rewards
        )
        return samples, stats

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        samples, self.last_correction_stats = self.relabel(self.windows_at(batch_inds, env))
        return samples
