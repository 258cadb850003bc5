"""HIRO: data-efficient hierarchical reinforcement learning (Nachum et al., 2018) on Stable-Baselines3."""

from __future__ import annotations

import copy
import dataclasses
import io
import pathlib
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    ReplayBufferSamples,
    RolloutReturn,
    Schedule,
    TrainFreq,
)
from stable_baselines3.common.utils import FloatSchedule, is_vectorized_observation, should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.td3.policies import TD3Policy

from sb3_hiro import representation as goal_representations
from sb3_hiro import variants
from sb3_hiro.buffers import HierarchicalReplayBuffer
from sb3_hiro.correction import CORRECTION_DTYPES, CORRECTIONS
from sb3_hiro.dict_obs import DictLayout, SuccessInfo, check_goal_keys, dict_goal_spec, env_dict_goal_spec
from sb3_hiro.goals import INTRINSIC_REWARDS, ArrayT, GoalSpec, LowLevelInput, goal_transition
from sb3_hiro.policies import MlpPolicy, MultiInputPolicy
from sb3_hiro.td3_learner import CRITIC_LOSSES, TD3Learner, td3_update

SelfHIRO = TypeVar("SelfHIRO", bound="HIRO")


def _per_dim(value: Any, dims: int) -> np.ndarray | None:
    """A float or one value per dim as a float64 vector of ``dims`` values; ``None`` if it is neither."""
    if isinstance(value, (str, bool)) or value is None:
        return None
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):  # e.g. a list with a string in it
        return None
    if array.ndim > 1 or (array.ndim == 1 and array.shape[0] != dims):
        return None
    return np.broadcast_to(array, (dims,))


def _noise_vector(name: str, value: Any, dims: int, units: str) -> np.ndarray:
    """A noise std or clip given as a float or one value per dim, as a float32 vector of ``dims`` values."""
    array = _per_dim(value, dims)
    if array is None or not np.all(array >= 0):
        raise ValueError(f"`{name}` must be a float >= 0 or a list of {dims} floats >= 0 (one per {units} dim), got {value!r}")
    return array.astype(np.float32)


def _is_number(value: Any, integer: bool = False) -> bool:
    kinds = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    return isinstance(value, kinds) and not isinstance(value, (bool, np.bool_)) and bool(np.isfinite(value))


def _positive(name: str, value: float, integer: bool = False) -> None:
    if not _is_number(value, integer) or not value > 0:
        kind = "a positive integer" if integer else "positive"
        raise ValueError(f"`{name}` must be {kind}, got {value!r}")


def _in_range(name: str, value: Any, low: float, high: float, low_open: bool = False) -> None:
    """Raise a ValueError naming the argument unless ``value`` is a number in [low, high] (``(low, high]`` if ``low_open``)."""
    if not _is_number(value) or not (low < value if low_open else low <= value) or not value <= high:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ValueError(f"`{name}` must be in {interval}, got {value!r}")


def _learning_rate(name: str, value: Any) -> None:
    if value is not None and not callable(value) and not (_is_number(value) and value >= 0):
        raise ValueError(f"`{name}` must be a float >= 0 or a schedule (a callable of the remaining progress), got {value!r}")


#: saved parameters that only a HIRO model has
_HIRO_SAVED_KEYS = ("c", "high_buffer_size", "high_train_freq")


def _one_of(name: str, value: Any, allowed: Any) -> None:
    """Raise a ValueError naming the argument, its value and the allowed values if ``value`` is not one of them."""
    try:
        known = value in allowed
    except TypeError:  # an unhashable value (a list, say) is none of them
        known = False
    if not known:
        raise ValueError(f"Unknown {name}={value!r}; allowed values are {list(allowed)}")


def _saved_by_other_algorithm(path: str | pathlib.Path | io.BufferedIOBase) -> str | None:
    """
    Which algorithm saved the SB3 zip at ``path``, if it was not HIRO (``None``: HIRO's, or not readable here,
    in which case SB3's own load reports the problem).
    """
    import json
    import re
    import zipfile

    try:
        if isinstance(path, (str, pathlib.Path)):
            candidates = [pathlib.Path(path), pathlib.Path(f"{path}.zip")]
            file = next((candidate for candidate in candidates if candidate.is_file()), None)
            if file is None:
                return None
            with zipfile.ZipFile(file) as archive:
                data = json.loads(archive.read("data"))
        else:
            position = path.tell()
            with zipfile.ZipFile(path) as archive:
                data = json.loads(archive.read("data"))
            path.seek(position)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    if all(key in data for key in _HIRO_SAVED_KEYS):
        return None
    policy = data.get("policy_class", {})
    module = str(policy.get("__module__", "an unknown module")) if isinstance(policy, dict) else "an unknown module"
    found = re.search(r"<function (\w+)\.__init__", str(policy.get("__init__", ""))) if isinstance(policy, dict) else None
    policy_name = f"{module}.{found.group(1)}" if found else module
    parts = module.split(".")
    library = parts[0] if parts else module
    algo = parts[1].upper() if len(parts) > 2 and parts[-1] == "policies" else None
    who = f"{library}'s {algo}" if algo else "another algorithm"
    return f"{who} (policy {policy_name}; HIRO's saved settings {list(_HIRO_SAVED_KEYS)} are missing)"


#: the name of the background thread of the high level's correction and updates (``overlap_high_level``)
HIGH_LEVEL_THREAD = "hiro-high-level"


def denormals_flushed() -> bool:
    """Whether this thread flushes denormal floats to zero now (torch can set it, not read it)."""
    return bool(th.tensor([1e-39], dtype=th.float32).mul(1.0).item() == 0.0)


class HIRO(OffPolicyAlgorithm):
    """
    HIRO: HIerarchical Reinforcement learning with Off-policy correction.

    Data-Efficient Hierarchical Reinforcement Learning, Nachum, Gu, Lee and Levine, NeurIPS 2018.
    Paper: https://arxiv.org/abs/1805.08296 ; authors' release: tensorflow/models research/efficient-hrl.

    Two TD3 agents. Every ``c`` steps the high level (``model.high_policy``, input: the env
    observation) proposes a goal ``g``: a desired *relative* change of the goal dims of the state.
    Between its decisions the goal is carried by the goal transition ``h(s, g, s') = s + g - s'``.
    The low level (``model.policy``, input: the state without the task's hidden dims, with x, y
    zeroed, and the goal) acts in the env and learns from the intrinsic reward
    ``-||s + g - s'||``. The high level learns from ``reward_scale * sum of env rewards`` over each
    window, with its stored goals relabelled by the off-policy correction each time they are sampled.

    All defaults follow the authors' release (``hiro_orig``). Noise scales are in the units of each
    level's action (absolute), as in the release: the env's action units for the low level, goal
    units for the high level.

    :param policy: the policy class of both levels ("MlpPolicy": SB3's ``TD3Policy``)
    :param env: the environment (a Box observation and action space), or its registered ID
    :param goal_spec: which observation dims are goals, their half-ranges, which dims the low level
        must not see and which it sees as zero: a :class:`sb3_hiro.GoalSpec` or a dict of its fields.
        ``None`` reads the env's published defaults (``env.unwrapped.hiro_goal_spec``, as every
        ``sb3_hiro_envs`` task has).
    :param goal_space: name of a goal preset of the env (``"full"``: the paper's 15 qpos dims of the
        ant; ``"xy"``: the position only); ``None`` takes the env's default (the paper's)
    :param goal_half_range: replaces the goal spec's half-range of each goal dim (one float for all
        dims, or one per dim): the high level proposes goals in ``[-goal_half_range, goal_half_range]``.
        ``None`` keeps the spec's (the release's: x, y 10 for the ant)
    :param c: the paper's c: env steps between two high-level decisions
    :param learning_rate: critic learning rate of both levels (constant or schedule)
    :param actor_learning_rate: actor learning rate of both levels (constant or schedule)
    :param high_learning_rate: critic learning rate of the high level, if it differs
    :param high_actor_learning_rate: actor learning rate of the high level, if it differs
    :param buffer_size: size of the low-level replay buffer (transitions)
    :param high_buffer_size: size of the high-level replay buffer (windows)
    :param learning_starts: env steps of random warm-up (uniform actions and goals) before learning
    :param batch_size: minibatch size of the low level
    :param high_batch_size: minibatch size of the high level (``None``: ``batch_size``)
    :param tau: soft update coefficient of both levels' target networks
    :param gamma: discount factor of the low level
    :param high_gamma: discount factor of the high level, per window (``None``: ``gamma``)
    :param train_freq: update the low level every ``train_freq`` steps (SB3's meaning: an int, or a tuple such as
        ``(1, "episode")``; a list, as YAML and JSON give it, is read as that tuple)
    :param gradient_steps: low-level gradient steps per rollout (-1: as many as env steps)
    :param high_train_freq: env steps between high-level updates
    :param high_gradient_steps: high-level gradient steps per ``high_train_freq`` env steps
    :param policy_delay: critic updates per actor and target update, both levels
    :param target_policy_noise: std of the low level's target policy smoothing noise (env action
        units; the release: 0.2 for both levels); a float or one value per action dim
    :param target_noise_clip: clip of that noise (env action units); a float or one value per action dim
    :param high_target_policy_noise: the same for the high level (goal units); ``None``: the value of
        ``target_policy_noise``, which must then be a float
    :param high_target_noise_clip: clip of the high level's target noise (goal units); ``None``: the
        value of ``target_noise_clip``, which must then be a float
    :param exploration_noise: std of the low level's Gaussian exploration noise (env action units);
        a float or one value per action dim
    :param high_exploration_noise: std of the high level's Gaussian exploration noise (goal units);
        a float or one value per goal dim
    :param reward_scale: scale of the high level's reward, ``reward_scale * sum of env rewards``
    :param correction: ``"sampling"``: the paper's off-policy correction; ``None``: no correction;
        ``"fun"``: FuN's transition policy gradient (the goal replaced by one sample of
        ``N(s_{t+c} - s_t, (0.1 * half_range)^2)``, clipped); ``"importance"``: the appendix's
        importance-based relabelling (the candidate minimising the squared log-ratio of the current
        and the behaviour low-level policy; costs one more low-level actor pass per env step)
    :param n_correction_samples: Gaussian candidates of the correction (10 candidates in all)
    :param correction_std_scale: their std in units of the goal half-range ("sampling", "importance")
    :param correction_dtype: ``"float32"`` (the release) or ``"bfloat16"``: the candidates are ranked by
        the low-level actor under bfloat16 autocast (its pass is almost all of the correction's work,
        and 3x faster on a CPU with AVX-512 bf16), and the close calls are decided in float32
        (:func:`sb3_hiro.correction._bfloat16_choice`). It picked float32's candidate on 100 % of the
        windows of trained PointMaze models, and corrected an Ant batch 1.3x faster; on small networks
        ([64, 64]) it is slower (``benchmarks/correction_dtype.py``)
    :param intrinsic_reward: the low level's reward: ``"l2"`` (the paper's ``-||s + g - s'||``),
        ``"cosine"`` (FuN's ``cos(s' - s, g)``) or ``"sparse"`` (0 within ``sparse_reward_radius`` of
        the subgoal ``s + g``, else -1)
    :param sparse_reward_radius: the radius of the ``"sparse"`` reward (goal units)
    :param low_relabel_fraction: the HER-style ablation: the fraction of sampled low-level
        transitions relabelled with a goal drawn uniformly from the goal range, their next goal and
        reward recomputed (:class:`sb3_hiro.variants.GoalRelabelReplayBuffer`); 0: no relabelling
    :param low_pretrain_steps: the pre-training ablation: for the first ``low_pretrain_steps`` env
        steps the low level trains alone, on goals drawn from ``N(0, (pretrain_goal_std_scale *
        half_range)^2)`` (clipped) every ``c`` steps instead of the high level's, which neither stores
        windows nor trains meanwhile (the paper: 2M steps). The warm-up (``learning_starts``) counts in.
    :param pretrain_goal_std_scale: the std of the pre-training goals, in units of the goal half-range
    :param freeze_low_level: after ``low_pretrain_steps``, no more low-level updates, and the low level
        acts without exploration noise (the paper's pre-training variant)
    :param goal_representation: the space the goals and the low level's reward live in: ``"raw"`` (the
        paper: the goal dims ``s[goal_indices]``, ranges of the goal spec) or ``"learned"`` (the FuN
        ablation: ``phi(s)``, a two-hidden-layer MLP with a tanh output, goal half-range 1 on each of its
        dims, trained by the low level's critic loss with the reward and next goal recomputed through
        ``phi``; see :mod:`sb3_hiro.representation`). ``"learned"`` also stores ``phi``'s inputs in the
        low-level buffer (:class:`sb3_hiro.representation.RepresentationReplayBuffer`).
    :param representation_dim: the size of ``phi(s)``, i.e. of the goals (``None``: as many as the goal
        spec's goal dims); ``"learned"`` only
    :param representation_kwargs: ``phi``'s ``net_arch`` (default [300, 300]), ``activation_fn`` (ReLU),
        ``learning_rate`` (1e-4, constant) and ``optimizer_kwargs`` (fused Adam); ``"learned"`` only
    :param critic_loss: ``"huber"`` (the release, delta 1) or ``"mse"`` (SB3's TD3)
    :param critic_weight_decay: L2 weight decay of both levels' critic optimizers (Adam's
        ``weight_decay``; the actors have none). 0: the release; 1e-4: HRAC's PyTorch HIRO
    :param handle_timeout_termination: treat an episode cut by the time limit as not terminal, so both
        levels bootstrap from its last state (the release, SB3's default). ``False`` treats it as a
        terminal state, as HRAC's PyTorch HIRO does
    :param overlap_high_level: run the high level's correction and updates on a background thread,
        overlapped with the next env steps and low-level updates (a second CPU core, or the GPU's
        queue, does the work). They use the same sampled windows and the same low-level actor as the
        sequential schedule; the only difference is that the goals proposed while an update is in
        flight come from the high-level actor as it was when that update started (one high-level
        update, i.e. ``high_train_freq`` env steps, behind). Deterministic for a given seed. On the
        CPU, torch runs single-threaded per op during ``learn`` (restored after). ``False``: the
        release's strictly sequential schedule.
    :param flush_denormal: during ``learn``, flush denormal floats to zero (``torch.set_flush_denormal``) in
        the threads that train, restored after. Adam's second moments of units whose gradients stay
        near 0 decay through the denormal range (below 1.2e-38) for thousands of steps, and the CPU
        computes on denormals many times more slowly: 12 % of the low-level actor's Adam states were
        denormal after 200k PointMaze steps, and a fused Adam step on denormal states took 26x longer.
        Only values below 1.2e-38 change (to 0).
    :param action_noise: not used (HIRO's Gaussian exploration is set by ``exploration_noise``)
    :param replay_buffer_class: low-level replay buffer class (``None``: SB3's ``ReplayBuffer``)
    :param replay_buffer_kwargs: its keyword arguments
    :param policy_kwargs: keyword arguments of the low-level policy (default: [300, 300] nets,
        fused Adam)
    :param high_policy_kwargs: keyword arguments of the high-level policy (``None``: ``policy_kwargs``)
    :param stats_window_size: window of the rollout statistics
    :param tensorboard_log: tensorboard log folder
    :param verbose: verbosity level
    :param seed: random seed
    :param device: device of both levels (cpu, cuda, auto)
    :param _init_setup_model: whether to build the networks at creation
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MultiInputPolicy}
    policy: TD3Policy
    high_policy: TD3Policy
    replay_buffer: ReplayBuffer
    high_replay_buffer: HierarchicalReplayBuffer

    def __init__(
        self,
        policy: str | type[TD3Policy],
        env: GymEnv | str,
        goal_spec: GoalSpec | Mapping[str, Any] | None = None,
        goal_space: str | None = None,
        goal_half_range: float | Sequence[float] | None = None,
        c: int = 10,
        learning_rate: float | Schedule = 1e-3,
        actor_learning_rate: float | Schedule = 1e-4,
        high_learning_rate: float | Schedule | None = None,
        high_actor_learning_rate: float | Schedule | None = None,
        buffer_size: int = 200_000,
        high_buffer_size: int = 200_000,
        learning_starts: int = 2500,
        batch_size: int = 100,
        high_batch_size: int | None = None,
        tau: float = 0.005,
        gamma: float = 0.99,
        high_gamma: float | None = None,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        high_train_freq: int = 10,
        high_gradient_steps: int = 1,
        policy_delay: int = 2,
        target_policy_noise: float | list[float] = 0.2,
        target_noise_clip: float | list[float] = 0.5,
        high_target_policy_noise: float | list[float] | None = None,
        high_target_noise_clip: float | list[float] | None = None,
        exploration_noise: float | list[float] = 1.0,
        high_exploration_noise: float | list[float] = 1.0,
        reward_scale: float = 0.1,
        correction: str | None = "sampling",
        n_correction_samples: int = 8,
        correction_std_scale: float = 0.5,
        correction_dtype: str = "float32",
        intrinsic_reward: str = "l2",
        sparse_reward_radius: float = 1.0,
        low_relabel_fraction: float = 0.0,
        low_pretrain_steps: int = 0,
        pretrain_goal_std_scale: float = variants.PRETRAIN_GOAL_STD_SCALE,
        freeze_low_level: bool = False,
        goal_representation: str = "raw",
        representation_dim: int | None = None,
        representation_kwargs: dict[str, Any] | None = None,
        critic_loss: str = "huber",
        critic_weight_decay: float = 0.0,
        handle_timeout_termination: bool = True,
        overlap_high_level: bool = True,
        flush_denormal: bool = True,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        high_policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        if isinstance(env, str):
            # SB3 would make it plainly; a goal-conditioned Dict env (Gymnasium-Robotics) also gets its
            # info["success"] reported as the info["is_success"] that SB3's evaluation reads
            made = gym.make(env)
            env = SuccessInfo(made) if isinstance(made.observation_space, spaces.Dict) else made
        self._dict_layout: DictLayout | None = None
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=None,  # checked below, with a clearer error
            support_multi_env=True,
        )
        self.goal_spec = goal_spec
        self.goal_space = goal_space
        self.goal_half_range = goal_half_range
        self.c = c
        self.actor_learning_rate = actor_learning_rate
        self.high_learning_rate = high_learning_rate
        self.high_actor_learning_rate = high_actor_learning_rate
        self.high_buffer_size = high_buffer_size
        self.high_batch_size = high_batch_size
        self.high_gamma = high_gamma
        self.high_train_freq = high_train_freq
        self.high_gradient_steps = high_gradient_steps
        self.policy_delay = policy_delay
        self.target_policy_noise = target_policy_noise
        self.target_noise_clip = target_noise_clip
        self.high_target_policy_noise = high_target_policy_noise
        self.high_target_noise_clip = high_target_noise_clip
        self.exploration_noise = exploration_noise
        self.high_exploration_noise = high_exploration_noise
        self.reward_scale = reward_scale
        self.correction = correction
        self.n_correction_samples = n_correction_samples
        self.correction_std_scale = correction_std_scale
        self.correction_dtype = correction_dtype
        self.intrinsic_reward = intrinsic_reward
        self.sparse_reward_radius = sparse_reward_radius
        self.low_relabel_fraction = low_relabel_fraction
        self.low_pretrain_steps = low_pretrain_steps
        self.pretrain_goal_std_scale = pretrain_goal_std_scale
        self.freeze_low_level = freeze_low_level
        self.goal_representation = goal_representation
        self.representation_dim = representation_dim
        self.representation_kwargs = representation_kwargs
        self.critic_loss = critic_loss
        self.critic_weight_decay = critic_weight_decay
        self.handle_timeout_termination = handle_timeout_termination
        self.overlap_high_level = overlap_high_level
        self.flush_denormal = flush_denormal
        self.high_policy_kwargs = high_policy_kwargs
        self._n_high_updates = 0
        self._high_update_marker: int | None = None
        self._last_rollout_steps = getattr(self, "n_envs", 1)  # env steps of the last collect_rollouts (all envs)

        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ set-up
    def _get_policy_from_name(self, policy_name: str) -> type[BasePolicy]:
        if policy_name not in self.policy_aliases:
            raise ValueError(
                f"Unknown policy {policy_name!r} for HIRO: `policy` must be one of {list(self.policy_aliases)} "
                "or a subclass of stable_baselines3's TD3Policy"
            )
        return self.policy_aliases[policy_name]

    def _check_policy_class(self) -> None:
        if not (isinstance(self.policy_class, type) and issubclass(self.policy_class, TD3Policy)):
            raise TypeError(
                f"`policy` must be one of {list(self.policy_aliases)} or a subclass of stable_baselines3's TD3Policy "
                f"(HIRO's two levels are TD3 policies), got {self.policy_class!r}"
            )

    def _check_train_freq(self) -> None:
        # YAML and JSON spell the tuple as a list, which SB3's conversion would read as a step count
        if isinstance(self.train_freq, list):
            self.train_freq = tuple(self.train_freq)
        # SB3 collects ``frequency`` steps or episodes per rollout: 0 (or less) would collect none, and learn() hang
        frequency = self.train_freq[0] if isinstance(self.train_freq, tuple) and self.train_freq else self.train_freq
        if not _is_number(frequency, integer=True) or frequency < 1:
            raise ValueError(
                "`train_freq` must be a positive integer or a (positive integer, 'step' or 'episode') tuple, "
                f"got {self.train_freq!r}"
            )

    def _check_arguments(self) -> None:
        if not isinstance(self.action_space, spaces.Box):
            raise ValueError(
                f"HIRO needs a continuous action space: env action_space={self.action_space} is not a gymnasium.spaces.Box"
            )
        dict_policy = issubclass(self.policy_class, MultiInputPolicy)
        if isinstance(self.observation_space, spaces.Dict):
            if not dict_policy:
                raise ValueError(
                    f"HIRO's policy {self.policy_class.__name__} needs a Box observation space; for this Dict observation "
                    f"space ({list(self.observation_space.spaces)}) use policy='MultiInputPolicy'"
                )
        elif not isinstance(self.observation_space, spaces.Box):
            raise ValueError(
                f"HIRO needs a Box observation space (policy='MlpPolicy') or a goal-conditioned Dict one "
                f"(policy='MultiInputPolicy'), got observation_space={self.observation_space}; flatten it, e.g. with "
                "gymnasium.wrappers.FlattenObservation"
            )
        elif dict_policy:
            raise ValueError(
                f"policy='MultiInputPolicy' is for Dict observations; this env's is {self.observation_space}: use 'MlpPolicy'"
            )
        elif len(self.observation_space.shape) != 1:
            raise ValueError(f"HIRO needs a flat (1-D) Box observation space, got shape {self.observation_space.shape}")
        _positive("c", self.c, integer=True)
        _positive("reward_scale", self.reward_scale)
        _in_range("tau", self.tau, 0.0, 1.0, low_open=True)
        _in_range("gamma", self.gamma, 0.0, 1.0)
        if self.high_gamma is not None:
            _in_range("high_gamma", self.high_gamma, 0.0, 1.0)
        for name in ("learning_rate", "actor_learning_rate", "high_learning_rate", "high_actor_learning_rate"):
            _learning_rate(name, getattr(self, name))
        # a whole float (rl-zoo YAML's ``!!float 1e4``) counts as SB3's TD3 takes it
        starts = self.learning_starts
        if not _is_number(starts) or starts < 0 or starts != int(starts):
            raise ValueError(f"`learning_starts` must be an integer >= 0, got {self.learning_starts!r}")
        if not _is_number(self.gradient_steps, integer=True) or self.gradient_steps < -1:
            raise ValueError(
                "`gradient_steps` must be an integer >= 0, or -1 (as many as the rollout's env steps), "
                f"got {self.gradient_steps!r}"
            )
        if not _is_number(self.high_gradient_steps, integer=True) or self.high_gradient_steps < 0:
            raise ValueError(f"`high_gradient_steps` must be an integer >= 0, got {self.high_gradient_steps!r}")
        _positive("correction_std_scale", self.correction_std_scale)
        _positive("high_train_freq", self.high_train_freq, integer=True)
        _positive("policy_delay", self.policy_delay, integer=True)
        _positive("buffer_size", self.buffer_size, integer=True)
        _positive("batch_size", self.batch_size, integer=True)
        _positive("high_buffer_size", self.high_buffer_size, integer=True)
        if self.high_batch_size is not None:
            _positive("high_batch_size", self.high_batch_size, integer=True)
        for name, allowed in (
            ("correction", CORRECTIONS),
            ("critic_loss", CRITIC_LOSSES),
            ("correction_dtype", CORRECTION_DTYPES),
            ("intrinsic_reward", INTRINSIC_REWARDS),
            ("goal_representation", goal_representations.GOAL_REPRESENTATIONS),
        ):
            _one_of(name, getattr(self, name), allowed)
        if isinstance(self.critic_weight_decay, bool) or not (
            isinstance(self.critic_weight_decay, (int, float, np.floating, np.integer)) and self.critic_weight_decay >= 0
        ):
            raise ValueError(f"`critic_weight_decay` must be a float >= 0, got {self.critic_weight_decay!r}")
        if not isinstance(self.handle_timeout_termination, (bool, np.bool_)):
            raise ValueError(f"`handle_timeout_termination` must be True or False, got {self.handle_timeout_termination!r}")
        if not _is_number(self.n_correction_samples, integer=True) or self.n_correction_samples < 0:
            raise ValueError(f"`n_correction_samples` must be an integer >= 0, got {self.n_correction_samples!r}")
        _positive("sparse_reward_radius", self.sparse_reward_radius)
        _positive("pretrain_goal_std_scale", self.pretrain_goal_std_scale)
        _in_range("low_relabel_fraction", self.low_relabel_fraction, 0.0, 1.0)
        if self.low_relabel_fraction > 0 and not (
            self.replay_buffer_class is None or issubclass(self.replay_buffer_class, variants.GoalRelabelReplayBuffer)
        ):
            raise ValueError(
                f"low_relabel_fraction={self.low_relabel_fraction} needs replay_buffer_class=None or a "
                f"sb3_hiro.variants.GoalRelabelReplayBuffer, got {self.replay_buffer_class.__name__}"
            )
        if self.goal_representation == "learned" and not (
            self.replay_buffer_class is None
            or issubclass(self.replay_buffer_class, goal_representations.RepresentationReplayBuffer)
        ):
            raise ValueError(
                f"goal_representation='learned' needs replay_buffer_class=None or a "
                f"sb3_hiro.representation.RepresentationReplayBuffer, got {self.replay_buffer_class.__name__}"
            )
        if not isinstance(self.low_pretrain_steps, (int, np.integer)) or self.low_pretrain_steps < 0:
            raise ValueError(f"`low_pretrain_steps` must be an integer >= 0, got {self.low_pretrain_steps!r}")

    @property
    def _flat_space(self) -> spaces.Box:
        """The observation as HIRO's windows and goals see it: the Box itself, or a Dict laid out flat."""
        if isinstance(self.observation_space, spaces.Dict):
            return DictLayout(self.observation_space).flat_space if self._dict_layout is None else self._dict_layout.flat_space
        assert isinstance(self.observation_space, spaces.Box)
        return self.observation_space

    def _flat_obs(self, obs: Any) -> np.ndarray:
        """Env observations (a batch) as flat float32 rows: a Dict's entries laid out in a row."""
        if self._dict_layout is not None:
            return self._dict_layout.flatten(obs)
        return np.asarray(obs, dtype=np.float32).reshape(-1, self._flat_space.shape[0])

    def _resolve_dict_goal_spec(self) -> GoalSpec:
        """The flat goal spec of a Dict observation: a GoalSpec as given, a spec by key, or the env's defaults."""
        assert self._dict_layout is not None
        if isinstance(self.goal_spec, GoalSpec):
            return self.goal_spec
        spec = self.goal_spec
        if spec is None and self.env is not None:
            spec = env_dict_goal_spec(self.env)
        if spec is None:
            assert isinstance(self.observation_space, spaces.Dict)
            check_goal_keys(self.observation_space, None)
            spec = {}
        if self.goal_space is not None:
            raise ValueError(
                f"goal_space={self.goal_space!r} names a preset of the sb3_hiro_envs tasks; a Dict observation's goals "
                "are set by goal_spec={'goal_key': ..., 'goal_dims': ...}"
            )
        flat = dict_goal_spec(self._dict_layout, spec)
        if not flat.goal_half_range and self.goal_half_range is None:
            raise ValueError(
                f"the goals live in {spec.get('goal_key', 'achieved_goal')!r}, which is unbounded, and no range is given: "
                "pass goal_half_range=... (one value, or one per goal dim), or goal_spec={'goal_half_range': ...}"
            )
        if not flat.goal_half_range:
            half_range = _per_dim(self.goal_half_range, flat.goal_dim)
            if half_range is not None:
                flat = dataclasses.replace(flat, goal_half_range=tuple(float(v) for v in half_range))
        return flat

    def _resolve_goal_spec(self) -> GoalSpec:
        spec = self.goal_spec
        if spec is not None and not isinstance(spec, (GoalSpec, Mapping)):
            raise TypeError(
                f"goal_spec={spec!r} must be a sb3_hiro.GoalSpec, a dict (e.g. {{'goal_indices': [0, 1], "
                "'goal_half_range': [10.0, 10.0]}) or None (the env's published defaults), "
                f"not a {type(spec).__name__}" + ("; a preset's name goes to goal_space=..." if isinstance(spec, str) else "")
            )
        if self._dict_layout is not None:
            spec = self._resolve_dict_goal_spec()
        elif isinstance(spec, GoalSpec):
            if self.goal_space is not None:
                spec = GoalSpec.from_dict({**spec.__dict__, "presets": spec.presets}, preset=self.goal_space)
        elif spec is not None:
            spec = GoalSpec.from_dict(spec, preset=self.goal_space)
        else:
            defaults = None
            if self.env is not None:
                try:
                    defaults = self.env.get_attr("hiro_goal_spec", indices=[0])[0]
                except AttributeError:
                    defaults = None
            if defaults is None:
                raise ValueError(
                    "goal_spec=None and the env publishes no HIRO defaults (no `hiro_goal_spec` attribute): "
                    "pass goal_spec={'goal_indices': ..., 'goal_half_range': ...} (see sb3_hiro.GoalSpec)"
                )
            spec = GoalSpec.from_dict(defaults, preset=self.goal_space)
        assert isinstance(spec, GoalSpec)
        spec = spec.resolve(self._flat_space)
        if self.goal_half_range is None:
            return spec
        if self.goal_representation != "raw":
            raise ValueError(
                f"goal_half_range={self.goal_half_range!r} sets the range of raw goals, but "
                f"goal_representation={self.goal_representation!r}: learned goals live in [-1, 1]^d; leave it None"
            )
        half_range = _per_dim(self.goal_half_range, spec.goal_dim)
        if half_range is None or not np.all(np.isfinite(half_range) & (half_range > 0)):
            raise ValueError(
                f"goal_half_range={self.goal_half_range!r} must be one positive number or {spec.goal_dim} of them "
                f"(one per goal dim {spec.goal_indices}), all finite"
            )
        return dataclasses.replace(spec, goal_half_range=tuple(float(v) for v in half_range))

    def _setup_model(self) -> None:
        self._check_policy_class()
        self._check_train_freq()
        self._check_arguments()
        self._dict_layout = DictLayout(self.observation_space) if isinstance(self.observation_space, spaces.Dict) else None
        if self._dict_layout is not None and self._obs_normalizer() is not None:
            raise ValueError(
                "HIRO's MultiInputPolicy does not take a VecNormalize env that normalises observations (norm_obs=True): "
                "use VecNormalize(norm_obs=False), or normalise inside the env"
            )
        if self.goal_representation == "learned" and self._obs_normalizer() is not None:
            raise ValueError(
                "goal_representation='learned' reads phi's inputs raw and cannot be combined with a VecNormalize env "
                "that normalises observations (norm_obs=True): use VecNormalize(norm_obs=False) or the raw goals"
            )
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self._convert_train_freq()
        assert isinstance(self.action_space, spaces.Box)

        if getattr(self, "resolved_goal_spec", None) is None:  # a loaded model already has it
            self.resolved_goal_spec = self._resolve_goal_spec()
        obs_dim = int(self._flat_space.shape[0])
        self.representation: goal_representations.GoalRepresentation | None = None
        if self.goal_representation == "learned":  # the goal dims of s are phi(s), in [-1, 1]^d
            self.representation = goal_representations.make_goal_representation(
                self.resolved_goal_spec, obs_dim, self.representation_dim, self.representation_kwargs
            ).to(self.device)
            self.low_input = goal_representations.LearnedGoalInput(self.resolved_goal_spec, obs_dim, self.representation)
            self._goal_half_range = np.ones(self.representation.dim, dtype=np.float32)
            self.goal_action_space = spaces.Box(-self._goal_half_range, self._goal_half_range, dtype=np.float32)
        else:
            self.low_input = LowLevelInput(self.resolved_goal_spec, obs_dim)
            self._goal_half_range = self.resolved_goal_spec.half_range
            self.goal_action_space = self.resolved_goal_spec.goal_space()
        self._goal_dim = len(self._goal_half_range)
        self.low_observation_space = spaces.Box(-np.inf, np.inf, (self.low_input.dim,), dtype=np.float32)

        policy_kwargs = {"net_arch": [300, 300], "optimizer_kwargs": {"fused": True}, **self.policy_kwargs}
        high_policy_kwargs = (
            policy_kwargs
            if self.high_policy_kwargs is None
            else {
                "net_arch": [300, 300],
                "optimizer_kwargs": {"fused": True},
                **self.high_policy_kwargs,
            }
        )
        # the low level reads the flat [state, goal]: an MLP policy also where the high level reads a Dict
        low_policy_class = MlpPolicy if self._dict_layout is not None else self.policy_class
        self.policy = low_policy_class(self.low_observation_space, self.action_space, self.lr_schedule, **policy_kwargs)
        self.policy = self.policy.to(self.device)
        high_lr = self.learning_rate if self.high_learning_rate is None else self.high_learning_rate
        self.high_policy = self.policy_class(
            self.observation_space, self.goal_action_space, FloatSchedule(high_lr), **high_policy_kwargs
        ).to(self.device)

        # the learned representation's learning-rate schedule (both levels' are in their learners, below)
        self._representation_schedule: Schedule | None = None
        if self.representation is not None:
            assert self.representation.optimizer is not None
            self._representation_schedule = FloatSchedule(self.representation.optimizer.param_groups[0]["lr"])

        if self.replay_buffer_class is None and self.representation is not None:
            self.replay_buffer_class = goal_representations.RepresentationReplayBuffer
        if self.replay_buffer_class is None:
            self.replay_buffer_class = variants.GoalRelabelReplayBuffer if self.low_relabel_fraction > 0 else ReplayBuffer
        low_buffer_kwargs = {"handle_timeout_termination": bool(self.handle_timeout_termination), **self.replay_buffer_kwargs}
        if self.representation is not None:
            low_buffer_kwargs = {"input_dim": self.representation.input_dim, **low_buffer_kwargs}
        if issubclass(self.replay_buffer_class, variants.GoalRelabelReplayBuffer):
            low_buffer_kwargs = {
                "goal_half_range": self._goal_half_range,
                "relabel_fraction": self.low_relabel_fraction,
                "intrinsic_reward": self.intrinsic_reward,
                "sparse_reward_radius": self.sparse_reward_radius,
                **low_buffer_kwargs,
            }
        if self.replay_buffer is None:
            self.replay_buffer = self.replay_buffer_class(
                self.buffer_size,
                self.low_observation_space,
                self.action_space,
                device=self.device,
                n_envs=self.n_envs,
                **low_buffer_kwargs,
            )
        self._intrinsic_reward = variants.make_intrinsic_reward(self.intrinsic_reward, self.sparse_reward_radius)
        self._store_goal_dims = isinstance(self.replay_buffer, variants.GoalRelabelReplayBuffer)
        if getattr(self, "high_replay_buffer", None) is None:
            self.high_replay_buffer = HierarchicalReplayBuffer(
                self.high_buffer_size,
                self._flat_space,
                self.goal_action_space,
                device=self.device,
                n_envs=self.n_envs,
                c=self.c,
                handle_timeout_termination=bool(self.handle_timeout_termination),
                low_action_dim=int(np.prod(self.action_space.shape)),
                goal_spec=self.resolved_goal_spec,
                correction=self.correction,
                n_correction_samples=self.n_correction_samples,
                correction_std_scale=self.correction_std_scale,
                correction_dtype=self.correction_dtype,
                goal_half_range=None if self.representation is None else self._goal_half_range,
            )
        self.high_replay_buffer.set_low_level_actor(self.policy.actor)
        if self.representation is not None:
            # the correction applies phi to the sampled windows: a copy synced at each high-level job's launch
            self._frozen_representation = self._frozen_copy(self.representation)
            self.high_replay_buffer.low_input = goal_representations.LearnedGoalInput(
                self.resolved_goal_spec, obs_dim, self._frozen_representation
            )
        mode_dependent = (th.nn.modules.dropout._DropoutNd, th.nn.modules.batchnorm._NormBase)
        self._mode_dependent_policies = [
            policy
            for policy in (self.policy, self.high_policy)
            if any(isinstance(module, mode_dependent) for module in policy.modules())
        ]

        # the background high-level job (overlap_high_level): copies of the actors it reads while
        # the main thread goes on acting and training, and its own random generator
        self._high_job: Future | None = None
        self._high_executor: ThreadPoolExecutor | None = None
        if self.overlap_high_level:
            self._acting_high_actor = self._frozen_copy(self.high_policy.actor)
            self._correction_actor = self._frozen_copy(self.policy.actor)
        else:
            self._acting_high_actor, self._correction_actor = self.high_policy.actor, self.policy.actor
        self._high_generator = th.Generator(device=self.device)
        self._high_generator.manual_seed(int(np.random.randint(2**31)) if self.seed is None else self.seed + 1)

        # the noises, given in each level's own units (env action, goal), in the [-1, 1] units of its actor
        low_half = ((self.action_space.high - self.action_space.low) / 2).astype(np.float32)
        half = {"low": low_half, "high": self._goal_half_range}
        units = {"low": "action", "high": "goal"}
        for name in ("target_policy_noise", "target_noise_clip"):
            if getattr(self, f"high_{name}") is None and np.ndim(getattr(self, name)) != 0:
                raise ValueError(
                    f"`{name}` is given per action dim ({getattr(self, name)!r}), so the high level cannot use it: "
                    f"set `high_{name}` too (a float or {half['high'].shape[0]} values in goal units)"
                )

        def noise(name: str, level: str) -> np.ndarray:
            """The noise argument ``name`` of ``level`` (``high_<name>``: ``None`` is the low level's)."""
            value = getattr(self, name)
            if value is None:
                value = getattr(self, name.removeprefix("high_"))
            return _noise_vector(name, value, half[level].shape[0], units[level])

        # each level's TD3 learner: its updates, learning rates, critic weight decay and exploration noise
        high_lr = self.learning_rate if self.high_learning_rate is None else self.high_learning_rate
        high_actor_lr = self.actor_learning_rate if self.high_actor_learning_rate is None else self.high_actor_learning_rate
        self.low_learner, self.high_learner = (
            TD3Learner(
                policy,
                half[level],
                noise(prefix + "target_policy_noise", level),
                noise(prefix + "target_noise_clip", level),
                noise(prefix + "exploration_noise", level),
                learning_rate=critic_lr,
                actor_learning_rate=FloatSchedule(actor_lr),
                tau=self.tau,
                critic_loss=self.critic_loss,
                critic_weight_decay=float(self.critic_weight_decay),
            )
            for policy, level, prefix, critic_lr, actor_lr in (
                (self.policy, "low", "", self.lr_schedule, self.actor_learning_rate),
                (self.high_policy, "high", "high_", FloatSchedule(high_lr), high_actor_lr),
            )
        )
        self._apply_learning_rates(1.0)
        self._rollout_state: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ VecNormalize
    # Everything HIRO stores and computes (goals, h, the intrinsic reward, the windows) is in raw
    # observation units; only the networks' inputs are normalised, with the statistics of now.
    def _obs_normalizer(self) -> VecNormalize | None:
        """The VecNormalize env whose observation statistics the networks' inputs use, if any."""
        env = self._vec_normalize_env
        return env if env is not None and env.norm_obs else None

    def _network_obs(self, obs: np.ndarray) -> np.ndarray:
        """The high level's input for raw env observations: normalised under VecNormalize."""
        env = self._obs_normalizer()
        return obs if env is None else np.asarray(env.normalize_obs(obs), dtype=np.float32)

    def _network_low_obs(self, low_obs: ArrayT) -> ArrayT:
        """
        The low level's input for raw ``[state, goal]`` rows: under VecNormalize the state part is
        normalised (dims zeroed for the low level stay 0), the goal stays in goal units.
        """
        env = self._obs_normalizer()
        if env is None:
            return low_obs
        indices, state_dim = self.low_input.state_indices, self.low_input.state_dim
        mean = env.obs_rms.mean[indices].astype(np.float32)
        std = np.sqrt(env.obs_rms.var[indices] + env.epsilon).astype(np.float32)
        keep = np.asarray(self.low_input.keep_mask, dtype=np.float32)
        if isinstance(low_obs, th.Tensor):
            mean_t, std_t, keep_t = (th.as_tensor(v, device=low_obs.device) for v in (mean, std, keep))
            state = ((low_obs[..., :state_dim] - mean_t) / std_t).clamp(-env.clip_obs, env.clip_obs) * keep_t
            return th.cat([state, low_obs[..., state_dim:]], dim=-1)  # type: ignore[return-value]
        state = np.clip((low_obs[..., :state_dim] - mean) / std, -env.clip_obs, env.clip_obs) * keep
        return np.concatenate([state, low_obs[..., state_dim:]], axis=-1).astype(np.float32)  # type: ignore[return-value]

    def _check_finite(self, obs: np.ndarray, rewards: np.ndarray | None = None, where: str | None = None) -> None:
        """
        Raise before a NaN or inf in an observation or a reward reaches the buffers or the networks.

        :param obs: observations, shape (n_envs, obs_dim)
        :param rewards: rewards, shape (n_envs,); None: observations only
        :param where: what the error names as the place (default: ``predict`` without rewards, else the collection step)
        """
        bad_obs = ~np.isfinite(obs)
        bad_rewards = (
            np.zeros(len(obs), dtype=bool) if rewards is None else ~np.isfinite(np.asarray(rewards, dtype=np.float64))
        )
        if not (bad_obs.any() or bad_rewards.any()):
            return
        if where is None:
            where = "predict" if rewards is None else f"collection, step {self.num_timesteps} (num_timesteps)"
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

    def _raw_obs(self, obs: np.ndarray) -> np.ndarray:
        """Raw env observations from those a VecNormalize env returns (``predict``'s input)."""
        env = self._obs_normalizer()
        return obs if env is None else np.asarray(env.unnormalize_obs(obs), dtype=np.float32)

    @staticmethod
    def _frozen_copy(module: th.nn.Module) -> th.nn.Module:
        clone = copy.deepcopy(module)
        clone.optimizer = None  # type: ignore[assignment]
        return clone.requires_grad_(False)

    @staticmethod
    def _copy_parameters(source: th.nn.Module, target: th.nn.Module) -> None:
        if source is not target:
            with th.no_grad():
                for src, dst in zip(source.parameters(), target.parameters(), strict=True):
                    dst.copy_(src)

    @property
    def _target_noise(self) -> dict[str, tuple[th.Tensor, th.Tensor]]:
        """Each level's target policy smoothing noise (std, clip) in the [-1, 1] units of its actor."""
        return {"low": self.low_learner.target_noise, "high": self.high_learner.target_noise}

    @property
    def _exploration_std(self) -> dict[str, np.ndarray]:
        """Each level's exploration noise std in the [-1, 1] units of its actor."""
        return {"low": self.low_learner.exploration_std, "high": self.high_learner.exploration_std}

    def _apply_learning_rates(self, progress_remaining: float) -> None:
        self.low_learner.apply_learning_rates(progress_remaining)
        self.high_learner.apply_learning_rates(progress_remaining)
        if self.representation is not None and self._representation_schedule is not None:
            assert self.representation.optimizer is not None
            for group in self.representation.optimizer.param_groups:
                group["lr"] = self._representation_schedule(progress_remaining)

    def _set_training_mode(self, mode: bool) -> None:
        # nn.Module.train() walks every submodule (about 1 ms per env step for both levels): only
        # switch policies whose output depends on the mode (dropout, batch norm), as SB3 would
        for policy in self._mode_dependent_policies:
            if policy.training != mode:
                policy.set_training_mode(mode)

    # ------------------------------------------------------------------ acting
    def _high_input(self, obs: np.ndarray | th.Tensor) -> th.Tensor | dict[str, th.Tensor]:
        """
        The high level's network input for raw flat observations: normalised under VecNormalize, and
        as a dict of tensors for a Dict observation (SB3's MultiInputPolicy).
        """
        tensor = th.as_tensor(self._network_obs(obs) if isinstance(obs, np.ndarray) else obs, device=self.device)
        return tensor if self._dict_layout is None else self._dict_layout.unflatten(tensor)

    def _high_level_goals(self, obs: np.ndarray, explore: bool, high_actor: th.nn.Module) -> np.ndarray:
        """Goals g (goal units) proposed by ``high_actor`` for raw ``obs``, with exploration noise if asked."""
        with th.no_grad():
            scaled = high_actor(self._high_input(obs)).cpu().numpy()
        if explore:
            scaled = self.high_learner.explore(scaled)
        return (scaled * self._goal_half_range).astype(np.float32)

    def _low_level_actions(self, low_obs: np.ndarray, explore: bool) -> np.ndarray:
        """Low-level actions scaled to [-1, 1] for raw ``[state, goal]`` rows, with exploration noise if asked."""
        with th.no_grad():
            scaled = self.policy.actor(th.as_tensor(self._network_low_obs(low_obs), device=self.device)).cpu().numpy()
        if explore:
            scaled = self.low_learner.explore(scaled)
        return scaled.astype(np.float32)

    def _hierarchy_step(
        self,
        obs: np.ndarray,
        subgoals: np.ndarray,
        steps: np.ndarray,
        new_goal: np.ndarray,
        explore: bool,
        warmup: bool = False,
        high_actor: th.nn.Module | None = None,
        pretrain: bool = False,
        explore_low: bool | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        One step of the hierarchy for a batch of envs.

        The goal is kept as the absolute subgoal position ``s_t + g_t`` (on the goal dims), which the
        goal transition h leaves unchanged; the current relative goal is ``subgoal - s``.

        :param obs: env observations, shape (n, obs_dim)
        :param subgoals: absolute subgoal positions, shape (n, goal_dim); updated in place where a new goal is set
        :param steps: steps since each env's last goal, shape (n,); updated in place
        :param new_goal: envs that take a new goal from the high level now, shape (n,) bool
        :param explore: add exploration noise at both levels
        :param warmup: draw uniform random goals and actions (the warm-up)
        :param high_actor: the high-level actor that proposes goals (default: ``high_policy.actor``)
        :param pretrain: draw the goals from the pre-training Gaussian (``low_pretrain_steps``), not the high level
        :param explore_low: exploration noise at the low level, if it differs from ``explore``
        :return: the low-level actions scaled to [-1, 1], the relative goals and the low-level inputs
        """
        state_goal = self.low_input.goal_dims(obs)
        if new_goal.any():
            if warmup:
                goals = np.random.uniform(-1.0, 1.0, size=(int(new_goal.sum()), self._goal_dim))
                goals = (goals * self._goal_half_range).astype(np.float32)
            elif pretrain:
                goals = variants.pretraining_goals(int(new_goal.sum()), self._goal_half_range, self.pretrain_goal_std_scale)
            else:
                goals = self._high_level_goals(obs[new_goal], explore, high_actor or self.high_policy.actor)
            subgoals[new_goal] = state_goal[new_goal] + goals
            steps[new_goal] = 0
        goal = (subgoals - state_goal).astype(np.float32)
        low_obs = self.low_input(obs, goal)
        if warmup:
            scaled_action = np.random.uniform(-1.0, 1.0, size=(len(obs), *self.action_space.shape)).astype(np.float32)
        else:
            scaled_action = self._low_level_actions(low_obs, explore if explore_low is None else explore_low)
        steps += 1
        return scaled_action, goal, low_obs

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Act with the whole hierarchy.

        ``state`` carries, per env, the current goal as its absolute position on the goal dims and the
        steps since it was set: a new goal is drawn from the high level every ``c`` steps and at each
        episode start. Pass the returned state back at the next call (as ``evaluate_policy`` does).

        :param observation: env observation(s)
        :param state: ``(subgoal positions (n, goal_dim), steps since the last goal (n,))`` or None at the start
        :param episode_start: whether each env starts a new episode, shape (n,)
        :param deterministic: act without exploration noise
        :return: the env action(s) and the next state
        """
        if self._dict_layout is not None:
            if not isinstance(observation, Mapping):
                raise ValueError(
                    f"HIRO's predict takes a dict observation with the keys {self._dict_layout.keys} for this Dict "
                    f"observation space, got {type(observation).__name__}"
                )
            vectorized = is_vectorized_observation(observation, self.observation_space)
            obs = self._dict_layout.flatten(observation)
        else:
            obs = np.asarray(observation, dtype=np.float32)
            vectorized = is_vectorized_observation(obs, self.observation_space)
            obs = obs.reshape((-1, *self._flat_space.shape))
        self._check_finite(obs)
        obs = self._raw_obs(obs)
        n = len(obs)
        if state is None:
            subgoals = np.zeros((n, self._goal_dim), dtype=np.float32)
            steps = np.zeros(n, dtype=np.int64)
        else:
            expected = f"(subgoals of shape {(n, self._goal_dim)}, steps of shape {(n,)}), as predict returned it"
            try:
                subgoals, steps = (np.array(state[0], dtype=np.float32), np.array(state[1], dtype=np.int64))
                if len(state) != 2:
                    raise ValueError(f"{len(state)} items")
            except (TypeError, ValueError, IndexError, KeyError) as error:
                raise ValueError(f"HIRO's predict state must be {expected}; got state={state!r} ({error})") from None
            if subgoals.shape != (n, self._goal_dim) or steps.shape != (n,):
                raise ValueError(f"HIRO's predict state must be {expected}; got shapes {subgoals.shape} and {steps.shape}")
        self._join_high_updates()  # e.g. an EvalCallback during learn: act with the latest high level
        new_goal = steps % self.c == 0 if state is not None else np.ones(n, dtype=bool)
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool)
            if starts.size != n:
                raise ValueError(
                    f"episode_start={episode_start!r} must hold one flag per observation ({n}), got {starts.size}"
                )
            new_goal = new_goal | starts.reshape(n)
        scaled_action, _, _ = self._hierarchy_step(obs, subgoals, steps, new_goal, explore=not deterministic)
        action = self.policy.unscale_action(scaled_action)
        if not vectorized:
            action = action.squeeze(axis=0)
        return action, (subgoals, steps)

    # ------------------------------------------------------------------ collecting
    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        last_obs = self._last_obs
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if reset_num_timesteps:
            self._high_update_marker = None  # the high-level update schedule restarts with num_timesteps
        if self._rollout_state is None or self._last_obs is not last_obs:
            self._reset_rollout_state()
        self._join_high_updates()
        self._copy_parameters(self.high_policy.actor, self._acting_high_actor)
        return result

    def _reset_rollout_state(self) -> None:
        n, obs_dim = self.n_envs, int(self._flat_space.shape[0])
        self._rollout_state = {
            "subgoals": np.zeros((n, self._goal_dim), dtype=np.float32),
            "steps": np.zeros(n, dtype=np.int64),
            "new_goal": np.ones(n, dtype=bool),
            "goals": np.zeros((n, self._goal_dim), dtype=np.float32),
            "start_obs": np.zeros((n, obs_dim), dtype=np.float32),
            "window_obs": np.zeros((n, self.c, obs_dim), dtype=np.float32),
            "window_actions": np.zeros((n, self.c, *self.action_space.shape), dtype=np.float32),
            "reward_sum": np.zeros(n, dtype=np.float32),
            "behaviour_log_probs": np.zeros(n, dtype=np.float32),
        }

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """
        Run the hierarchy in the env, storing low-level transitions in ``replay_buffer`` and finished
        c-step windows in ``high_replay_buffer``.

        :param env: the training env
        :param callback: called at each step
        :param train_freq: how much experience to collect
        :param replay_buffer: the low-level buffer
        :param action_noise: unused (see ``exploration_noise``)
        :param learning_starts: warm-up steps with uniform random goals and actions
        :param log_interval: log every ``log_interval`` episodes
        :return: the rollout summary
        """
        self._set_training_mode(False)
        assert self._rollout_state is not None and self._last_obs is not None
        rs = self._rollout_state
        num_collected_steps, num_collected_episodes = 0, 0
        callback.on_rollout_start()
        continue_training = True
        vec_normalize = self._vec_normalize_env
        while should_collect_more_steps(train_freq, num_collected_steps, num_collected_episodes):
            # raw observations (VecNormalize's originals): goals, h, the intrinsic reward and the windows live in them
            obs = self._flat_obs(self._last_obs if vec_normalize is None else self._last_original_obs)
            new_goal = rs["new_goal"]
            warmup = self.num_timesteps < learning_starts
            pretrain = self.num_timesteps < self.low_pretrain_steps
            frozen = self.freeze_low_level and not pretrain
            scaled_action, goal, low_obs = self._hierarchy_step(
                obs,
                rs["subgoals"],
                rs["steps"],
                new_goal,
                explore=True,
                warmup=warmup,
                high_actor=self._acting_high_actor,
                pretrain=pretrain,
                explore_low=not frozen,
            )
            if new_goal.any():
                rs["goals"][new_goal] = goal[new_goal]
                rs["start_obs"][new_goal] = obs[new_goal]
                rs["reward_sum"][new_goal] = 0.0
            if self.correction == "importance":  # the behaviour policy's log-probability of each window
                rs["behaviour_log_probs"][new_goal] = 0.0
                if not warmup:  # the warm-up's uniform actions count 0
                    rs["behaviour_log_probs"] += variants.behaviour_log_probs(
                        self.policy.actor, self._network_low_obs(low_obs), scaled_action
                    )
            # index of this step within each env's window
            k = rs["steps"] - 1
            rs["window_obs"][np.arange(env.num_envs), k] = obs
            rs["window_actions"][np.arange(env.num_envs), k] = scaled_action

            new_obs, rewards, dones, infos = env.step(self.policy.unscale_action(scaled_action))
            self.num_timesteps += env.num_envs
            num_collected_steps += 1

            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, continue_training=False)
            self._update_info_buffer(infos, dones)

            # the true next state (VecEnv auto-resets: the terminal one is in infos), raw
            new_raw_obs = new_obs if vec_normalize is None else vec_normalize.get_original_obs()
            next_obs = self._flat_obs(new_raw_obs).copy()
            for i in np.flatnonzero(dones):
                if infos[i].get("terminal_observation") is not None:
                    terminal = infos[i]["terminal_observation"]
                    terminal = terminal if vec_normalize is None else vec_normalize.unnormalize_obs(terminal)
                    next_obs[i] = self._flat_obs(terminal)[0]

            # the original rewards: the high-level buffer normalises the window's sum when it is sampled, as SB3's do
            original_rewards = rewards if vec_normalize is None else vec_normalize.get_original_reward()
            self._check_finite(next_obs, original_rewards)
            if dones.any():  # the first observations of the episodes that start now
                self._check_finite(
                    self._flat_obs(new_raw_obs) * dones[:, None],  # the others are checked above
                    where=f"collection, the reset after step {self.num_timesteps} (num_timesteps)",
                )

            # low level: intrinsic reward and next goal by the goal transition h
            state_goal, next_state_goal = self.low_input.goal_dims(obs), self.low_input.goal_dims(next_obs)
            r_low = self._intrinsic_reward(state_goal, goal, next_state_goal)
            next_goal = goal_transition(state_goal, goal, next_state_goal)
            # the relabelling ablation also stores the raw goal dims of s and s'; a learned representation, phi's inputs
            goal_dims = (
                {"state_goal_dims": state_goal, "next_state_goal_dims": next_state_goal} if self._store_goal_dims else {}
            )
            if self.representation is not None:
                goal_dims = {
                    "state_goal_dims": self.low_input.representation_input(obs),  # type: ignore[attr-defined]
                    "next_state_goal_dims": self.low_input.representation_input(next_obs),  # type: ignore[attr-defined]
                }
            replay_buffer.add(low_obs, self.low_input(next_obs, next_goal), scaled_action, r_low, dones, infos, **goal_dims)
            self.logger.record_mean("rollout/intrinsic_reward", float(r_low.mean()))

            # high level: finished windows
            rs["reward_sum"] += np.asarray(original_rewards, dtype=np.float32)
            window_end = dones | (rs["steps"] >= self.c)
            if window_end.any() and not pretrain:  # pre-training: the high level does not learn
                timeouts = np.array([infos[i].get("TimeLimit.truncated", False) for i in range(env.num_envs)])
                self.high_replay_buffer.add(
                    obs=rs["start_obs"][window_end],
                    next_obs=next_obs[window_end],
                    goals=rs["goals"][window_end],
                    reward=self.reward_scale * rs["reward_sum"][window_end],
                    done=dones[window_end].astype(np.float32),
                    timeouts=timeouts[window_end].astype(np.float32),
                    window_observations=rs["window_obs"][window_end],
                    window_actions=rs["window_actions"][window_end],
                    window_lengths=rs["steps"][window_end],
                    behaviour_log_probs=rs["behaviour_log_probs"][window_end] if self.correction == "importance" else None,
                )
                # how close the low level got to its subgoal: the distance left, and as a share of the
                # distance at the window's start (the second does not grow with the goals' size)
                final_distance = np.linalg.norm(next_goal[window_end], axis=-1)
                start_distance = np.linalg.norm(rs["goals"][window_end], axis=-1)
                self.logger.record_mean("rollout/subgoal_final_distance", float(final_distance.mean()))
                self.logger.record_mean(
                    "rollout/subgoal_distance_ratio", float((final_distance / np.maximum(start_distance, 1e-8)).mean())
                )
            rs["new_goal"] = window_end

            self._last_obs = new_obs
            if vec_normalize is not None:
                self._last_original_obs = new_raw_obs
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()
            for done in dones:
                if done:
                    num_collected_episodes += 1
                    self._episode_num += 1
                    if log_interval is not None and self._episode_num % log_interval == 0:
                        self.dump_logs()
        callback.on_rollout_end()
        self._last_rollout_steps = num_collected_steps * env.num_envs
        return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, continue_training)

    # ------------------------------------------------------------------ training
    def _td3_update(
        self,
        policy: TD3Policy,
        data: ReplayBufferSamples,
        gamma: float,
        target_noise: tuple[th.Tensor, th.Tensor],
        update_actor: bool,
        generator: th.Generator | None = None,
    ) -> tuple[float, float | None]:
        """
        One TD3 update of ``policy`` with this model's ``tau`` and ``critic_loss``
        (:func:`sb3_hiro.td3_learner.td3_update`; training goes through each level's learner).

        :param policy: the level's TD3 policy
        :param data: a minibatch (actions scaled to [-1, 1])
        :param gamma: the level's discount
        :param target_noise: std and clip of the target policy smoothing noise, per action dim, in [-1, 1] units
        :param update_actor: also update the actor and the target networks
        :param generator: random generator of the target policy noise (default: torch's global one)
        :return: critic loss, actor loss (None if not updated)
        """
        return td3_update(policy, data, gamma, target_noise, update_actor, self.tau, self.critic_loss, generator)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self._set_training_mode(True)
        self._apply_learning_rates(self._current_progress_remaining)

        frozen = self.freeze_low_level and self.num_timesteps > self.low_pretrain_steps
        for _ in range(0 if frozen else gradient_steps):
            self._n_updates += 1
            # the low-level buffer holds raw [state, goal] rows: their state part is normalised here, not by the buffer
            data = self.replay_buffer.sample(batch_size, env=None)
            if self._obs_normalizer() is not None:
                data = data._replace(
                    observations=self._network_low_obs(data.observations),
                    next_observations=self._network_low_obs(data.next_observations),
                )
            if self.representation is not None:
                data = self._train_representation(data)
            critic_loss, actor_loss = self.low_learner.update(data, self.gamma, self._n_updates % self.policy_delay == 0)
            self.logger.record_mean("train/low/critic_loss", critic_loss)
            if actor_loss is not None:
                self.logger.record_mean("train/low/actor_loss", actor_loss)

        # high level: high_gradient_steps updates every high_train_freq env steps, counted from the warm-up's end
        if self._high_update_marker is None or self._high_update_marker < self.learning_starts:
            # counted from the start of the rollout just collected (one step, or a whole episode's burst)
            self._high_update_marker = max(self.learning_starts, self.num_timesteps - self._last_rollout_steps)
        n_high = (self.num_timesteps // self.high_train_freq - self._high_update_marker // self.high_train_freq) * (
            self.high_gradient_steps
        )
        self._high_update_marker = self.num_timesteps
        if self.high_replay_buffer.size() == 0:
            n_high = 0
        if n_high > 0:
            high_gamma = self.gamma if self.high_gamma is None else self.high_gamma
            self._start_high_updates(n_high, self.high_batch_size or batch_size, high_gamma)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/high/n_updates", self._n_high_updates, exclude="tensorboard")

    def _train_representation(self, samples: Any) -> ReplayBufferSamples:
        """
        One step of the learned goal representation's training rule (:func:`sb3_hiro.representation.representation_update`)
        on a low-level batch; returns the batch with its next goals and rewards recomputed through ``phi``.
        """
        assert self.representation is not None
        with th.no_grad():
            std, clip = self._target_noise["low"]
            noise = th.randn(samples.actions.shape, device=samples.actions.device) * std
            noise = th.maximum(th.minimum(noise, clip), -clip)
        data, loss = goal_representations.representation_update(
            self.representation,
            self.policy,
            samples,
            self._intrinsic_reward,
            self.gamma,
            noise,
            CRITIC_LOSSES[self.critic_loss],
        )
        self.logger.record_mean("train/representation_loss", loss)
        return data

    def _start_high_updates(self, n_updates: int, batch_size: int, gamma: float) -> None:
        """
        Sample ``n_updates`` high-level batches now and run their correction and TD3 updates, on the
        background thread if ``overlap_high_level`` (the previous job is finished first).
        """
        self._join_high_updates()
        if self.representation is not None:  # the windows' goal dims: phi as it is now
            self._copy_parameters(self.representation, self._frozen_representation)
        windows = [self.high_replay_buffer.sample_windows(batch_size, env=self._vec_normalize_env) for _ in range(n_updates)]
        first_update = self._n_high_updates
        self._n_high_updates += n_updates
        if not self.overlap_high_level:
            self._record_high_level_stats(self._high_level_updates(windows, first_update, gamma))
            return
        # the state the sequential schedule would see now
        self._copy_parameters(self.high_policy.actor, self._acting_high_actor)
        self._copy_parameters(self.policy.actor, self._correction_actor)
        if self._high_executor is None:
            self._high_executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=HIGH_LEVEL_THREAD)
        self._high_job = self._high_executor.submit(self._high_level_updates, windows, first_update, gamma)

    def _high_level_updates(self, windows: list, first_update: int, gamma: float) -> list[dict[str, float]]:
        """The off-policy correction and TD3 update of each sampled batch of windows; returns their statistics."""
        if threading.current_thread().name.startswith(HIGH_LEVEL_THREAD):  # the setting is per thread
            th.set_flush_denormal(self.flush_denormal)
        stats = []
        for i, batch in enumerate(windows):
            data, correction_stats = self.high_replay_buffer.relabel(batch, self._correction_actor, self._high_generator)
            if self._dict_layout is not None:  # the high level reads the Dict's entries
                data = data._replace(
                    observations=self._dict_layout.unflatten(data.observations),
                    next_observations=self._dict_layout.unflatten(data.next_observations),
                )
            update_actor = (first_update + i + 1) % self.policy_delay == 0
            critic_loss, actor_loss = self.high_learner.update(data, gamma, update_actor, generator=self._high_generator)
            step_stats = {"train/high/critic_loss": critic_loss}
            if actor_loss is not None:
                step_stats["train/high/actor_loss"] = actor_loss
            stats.append(step_stats | {f"correction/{key}": value for key, value in correction_stats.items()})
        return stats

    def _record_high_level_stats(self, stats: list[dict[str, float]]) -> None:
        for step_stats in stats:
            for key, value in step_stats.items():
                self.logger.record_mean(key, value)

    def _join_high_updates(self) -> None:
        """Wait for the background high-level job, if any, and log its statistics."""
        job = getattr(self, "_high_job", None)
        if job is not None:
            self._high_job = None
            self._record_high_level_stats(job.result())

    def learn(
        self: SelfHIRO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "HIRO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfHIRO:
        if not _is_number(total_timesteps) or total_timesteps < 0:
            raise ValueError(f"`total_timesteps` must be a finite number >= 0 (e.g. 1e7), got {total_timesteps!r}")
        single_thread = self.overlap_high_level and self.device.type == "cpu"
        n_threads = th.get_num_threads()
        if single_thread:
            # two threads of batch-100 matrix work on the cores beat intra-op parallelism of each
            th.set_num_threads(1)
        flushing = denormals_flushed()
        if self.flush_denormal:
            th.set_flush_denormal(True)
        try:
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        finally:
            self._join_high_updates()
            if single_thread:
                th.set_num_threads(n_threads)
            th.set_flush_denormal(flushing)

    def save(self, *args: Any, **kwargs: Any) -> None:
        self._join_high_updates()
        super().save(*args, **kwargs)

    save.__doc__ = OffPolicyAlgorithm.save.__doc__

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfHIRO],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfHIRO:
        """
        Load a HIRO model from a zip file (SB3's ``load``), after checking that HIRO saved it.

        :param path: the saved model (``.zip`` may be left out), or a file object
        :param env: the env to run it in (checked against the saved spaces)
        :param device: where to load it
        :param custom_objects: saved values to replace (SB3's meaning)
        :param print_system_info: print the saving and the current system's versions
        :param force_reset: reset the env before the next ``learn``
        :return: the model
        """
        saved_by = _saved_by_other_algorithm(path)
        if saved_by is not None:
            raise ValueError(
                f"{path} is not a HIRO model: it was saved by {saved_by}. Load it with that algorithm's own load(); "
                "HIRO.load() takes the zip files that HIRO.save() writes"
            )
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    # ------------------------------------------------------------------ saving
    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "high_policy",
            "high_replay_buffer",
            "low_input",
            "low_learner",
            "high_learner",
            "_representation_schedule",
            "_rollout_state",
            "_high_job",
            "_high_executor",
            "_acting_high_actor",
            "_correction_actor",
            "_high_generator",
            "_mode_dependent_policies",
            "_intrinsic_reward",
            "_store_goal_dims",
            "_frozen_representation",
            "_goal_half_range",
            "_goal_dim",
            "_dict_layout",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = [
            "policy",
            "policy.actor.optimizer",
            "policy.critic.optimizer",
            "high_policy",
            "high_policy.actor.optimizer",
            "high_policy.critic.optimizer",
        ]
        if self.goal_representation == "learned":
            state_dicts += ["representation", "representation.optimizer"]
        return state_dicts, []

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """
        Save both replay buffers (low-level transitions and high-level windows) in one pickle file.

        :param path: file to write (created with its folders if needed)
        """
        save_to_pkl(path, {"low": self.replay_buffer, "high": self.high_replay_buffer}, self.verbose)

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """
        Load both replay buffers saved by :meth:`save_replay_buffer`.

        :param path: the pickle file
        :param truncate_last_traj: unused (kept for SB3's signature)
        """
        self._join_high_updates()
        buffers = load_from_pkl(path, self.verbose)
        if not (isinstance(buffers, dict) and set(buffers) == {"low", "high"}):
            raise ValueError(
                f"{path} does not hold HIRO replay buffers (expected the dict written by HIRO.save_replay_buffer, "
                f"got {type(buffers).__name__})"
            )
        low, high = buffers["low"], buffers["high"]
        if low.observation_space != self.low_observation_space or low.action_space != self.action_space:
            raise ValueError(
                f"The low-level replay buffer in {path} was saved for observation space {low.observation_space} and "
                f"action space {low.action_space}, but this model has {self.low_observation_space} and {self.action_space}"
            )
        if high.observation_space.shape != self._flat_space.shape or high.c != self.c:
            raise ValueError(
                f"The high-level replay buffer in {path} was saved for observation space {high.observation_space} "
                f"and c={high.c}, but this model has {self.observation_space} and c={self.c}"
            )
        low.device = high.device = self.device
        high.set_low_level_actor(self.policy.actor)
        high.correction = self.correction
        high.correction_dtype = self.correction_dtype
        if self.representation is not None:
            high.low_input.representation = self._frozen_representation
        self.replay_buffer, self.high_replay_buffer = low, high
