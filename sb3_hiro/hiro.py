"""
HIRO: data-efficient hierarchical reinforcement learning (Nachum et al., 2018) on Stable-Baselines3.

The hierarchy: set-up from small factories, ``predict``, collection (act -> record the window -> store
the low transition -> close the window -> store the high transition), training and saving. The other
concerns: :mod:`sb3_hiro.arguments`, :mod:`sb3_hiro.observations`, :mod:`sb3_hiro.windows`,
:mod:`sb3_hiro.high_level`, :mod:`sb3_hiro.td3_learner`, :mod:`sb3_hiro.representation`, :mod:`sb3_hiro.buffers`.
"""

from __future__ import annotations

import io
import pathlib
import sys
from collections.abc import Mapping, Sequence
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
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq
from stable_baselines3.common.utils import FloatSchedule, should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.td3.policies import TD3Policy

from sb3_hiro import arguments, variants
from sb3_hiro.buffers import CompactBuffer, HierarchicalReplayBuffer
from sb3_hiro.dict_obs import SuccessInfo
from sb3_hiro.goals import GoalSpec, goal_transition
from sb3_hiro.high_level import (
    HIGH_LEVEL_THREAD,
    HighLevelJob,
    Stats,
    copy_parameters,
    denormals_flushed,
    frozen_copy,
    high_update_count,
    training_threads,
)
from sb3_hiro.observations import ObservationForms, Step
from sb3_hiro.policies import MlpPolicy, MultiInputPolicy
from sb3_hiro.representation import LearnedGoals, RawGoals, make_goal_representation
from sb3_hiro.td3_learner import CRITIC_LOSSES, TD3Learner
from sb3_hiro.windows import Acted, GoalState, Phase, Windows

SelfHIRO = TypeVar("SelfHIRO", bound="HIRO")

#: what ``_setup_model`` builds again from the saved settings: not saved
_NOT_SAVED = ("high_policy", "high_replay_buffer", "low_input", "low_learner", "high_learner", "_forms", "_goals", "_windows")
_NOT_SAVED += ("_high_job", "_acting_high_actor", "_correction_actor", "_high_generator", "_mode_dependent_policies")
_NOT_SAVED += ("_intrinsic_reward", "_store_goal_dims")

__all__ = ["HIGH_LEVEL_THREAD", "HIRO", "denormals_flushed"]

#: the networks of both levels when ``policy_kwargs`` does not set them: the release's, with fused Adam
POLICY_DEFAULTS: dict[str, Any] = {"net_arch": [300, 300], "optimizer_kwargs": {"fused": True}}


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
        the low-level actor under bfloat16 autocast (its pass is almost all of the correction's work, and
        faster in bfloat16 on a CPU with AVX-512 bf16 and wide networks), and the close calls are decided
        in float32. How often it picks float32's candidate and what it saves are in the results
        (``benchmarks/speed/correction_dtype.py`` measures both)
    :param intrinsic_reward: the low level's reward: ``"l2"`` (the paper's ``-||s + g - s'||``),
        ``"cosine"`` (FuN's ``cos(s' - s, g)``) or ``"sparse"`` (0 within ``sparse_reward_radius`` of
        the subgoal ``s + g``, else -1)
    :param sparse_reward_radius: the radius of the ``"sparse"`` reward (goal units)
    :param intrinsic_reward_scale: the factor of the low level's reward (1: the paper's reward as it
        is); its critic's targets scale with it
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
        near 0 decay through the denormal range (below 1.2e-38) for thousands of steps, and a CPU
        computes on denormals many times more slowly (``benchmarks/speed/denormals.py`` measures it).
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
        intrinsic_reward_scale: float = 1.0,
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
        super().__init__(
            policy,
            _made(env),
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
        self.goal_spec, self.goal_space, self.goal_half_range, self.c = goal_spec, goal_space, goal_half_range, c
        self.actor_learning_rate, self.high_learning_rate = actor_learning_rate, high_learning_rate
        self.high_actor_learning_rate, self.high_buffer_size = high_actor_learning_rate, high_buffer_size
        self.high_batch_size, self.high_gamma, self.high_train_freq = high_batch_size, high_gamma, high_train_freq
        self.high_gradient_steps, self.policy_delay = high_gradient_steps, policy_delay
        self.target_policy_noise, self.target_noise_clip = target_policy_noise, target_noise_clip
        self.high_target_policy_noise, self.high_target_noise_clip = high_target_policy_noise, high_target_noise_clip
        self.exploration_noise, self.high_exploration_noise = exploration_noise, high_exploration_noise
        self.reward_scale, self.correction, self.n_correction_samples = reward_scale, correction, n_correction_samples
        self.correction_std_scale, self.correction_dtype = correction_std_scale, correction_dtype
        self.intrinsic_reward, self.sparse_reward_radius = intrinsic_reward, sparse_reward_radius
        self.intrinsic_reward_scale = intrinsic_reward_scale
        self.low_relabel_fraction, self.low_pretrain_steps = low_relabel_fraction, low_pretrain_steps
        self.pretrain_goal_std_scale, self.freeze_low_level = pretrain_goal_std_scale, freeze_low_level
        self.goal_representation, self.representation_dim = goal_representation, representation_dim
        self.representation_kwargs, self.critic_loss = representation_kwargs, critic_loss
        self.critic_weight_decay, self.handle_timeout_termination = critic_weight_decay, handle_timeout_termination
        self.overlap_high_level, self.flush_denormal = overlap_high_level, flush_denormal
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

    def _setup_model(self) -> None:
        arguments.check_policy_class(self.policy_class, self.policy_aliases)
        self.train_freq = arguments.checked_train_freq(self.train_freq)
        arguments.check_spaces(self.observation_space, self.action_space, self.policy_class)
        arguments.check_numbers(self)
        arguments.check_choices(self)
        self._forms = ObservationForms(self.observation_space, self.get_vec_normalize_env, self.device)
        arguments.check_normalizer(self._forms.layout, self.goal_representation, self._forms.normalizer is not None)
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self._convert_train_freq()
        if getattr(self, "resolved_goal_spec", None) is None:  # a loaded model already has it
            self.resolved_goal_spec = arguments.resolve_goal_spec(self, self._forms.flat_space, self._forms.layout)
        self._goals = self._make_goals()
        self.representation = self._goals.representation
        self.low_input = self._forms.low_input = self._goals.low_input
        self.goal_action_space = self._goals.action_space
        self.low_observation_space = spaces.Box(-np.inf, np.inf, (self.low_input.dim,), dtype=np.float32)
        self.policy, self.high_policy = self._make_policies()
        self._make_buffers()
        self._mode_dependent_policies = [policy for policy in (self.policy, self.high_policy) if _mode_dependent(policy)]
        self._make_high_level()
        self.low_learner, self.high_learner = self._make_learners()
        self._apply_learning_rates(1.0)
        self._windows: Windows | None = None

    def _make_goals(self) -> RawGoals:
        """The goal space: the goal dims of the state (the paper), or a learned ``phi(s)`` in [-1, 1]^d."""
        obs_dim = int(self._forms.flat_space.shape[0])
        if self.goal_representation != "learned":
            return RawGoals(self.resolved_goal_spec, obs_dim)
        representation = make_goal_representation(
            self.resolved_goal_spec, obs_dim, self.representation_dim, self.representation_kwargs
        ).to(self.device)
        return LearnedGoals(self.resolved_goal_spec, obs_dim, representation, frozen_copy(representation))

    def _make_policies(self) -> tuple[TD3Policy, TD3Policy]:
        """Both levels' TD3 policies: the low level reads ``[state, goal]`` (an MLP also where the high level reads a Dict)."""
        policy_kwargs = {**POLICY_DEFAULTS, **self.policy_kwargs}
        high_policy_kwargs = (
            policy_kwargs if self.high_policy_kwargs is None else {**POLICY_DEFAULTS, **self.high_policy_kwargs}
        )
        low_policy_class = MlpPolicy if self._forms.layout is not None else self.policy_class
        low = low_policy_class(self.low_observation_space, self.action_space, self.lr_schedule, **policy_kwargs)
        high_lr = self.learning_rate if self.high_learning_rate is None else self.high_learning_rate
        high = self.policy_class(self.observation_space, self.goal_action_space, FloatSchedule(high_lr), **high_policy_kwargs)
        return low.to(self.device), high.to(self.device)

    def _make_buffers(self) -> None:
        """The low level's buffer of transitions (a variant's class where one is on) and the high level's of windows."""
        if self.replay_buffer_class is None:
            self.replay_buffer_class = self._goals.default_buffer_class(self.low_relabel_fraction > 0)
        low_kwargs = {"handle_timeout_termination": bool(self.handle_timeout_termination), **self.replay_buffer_kwargs}
        if issubclass(self.replay_buffer_class, variants.GoalRelabelReplayBuffer):
            relabelling = {
                "goal_half_range": self._goals.half_range,
                "relabel_fraction": self.low_relabel_fraction,
                "intrinsic_reward": self.intrinsic_reward,
                "sparse_reward_radius": self.sparse_reward_radius,
                "intrinsic_reward_scale": self.intrinsic_reward_scale,
            }
            low_kwargs = {**relabelling, **self._goals.buffer_kwargs(), **low_kwargs}
        if self.replay_buffer is None:
            self.replay_buffer = self.replay_buffer_class(
                self.buffer_size,
                self.low_observation_space,
                self.action_space,
                device=self.device,
                n_envs=self.n_envs,
                **low_kwargs,
            )
        reward = (self.intrinsic_reward, self.sparse_reward_radius, self.intrinsic_reward_scale)
        self._intrinsic_reward = variants.make_intrinsic_reward(*reward)
        self._store_goal_dims = isinstance(self.replay_buffer, variants.GoalRelabelReplayBuffer)
        if getattr(self, "high_replay_buffer", None) is None:
            self.high_replay_buffer = HierarchicalReplayBuffer(
                self.high_buffer_size,
                self._forms.flat_space,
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
                goal_half_range=None if self.representation is None else self._goals.half_range,
            )
        self.high_replay_buffer.set_low_level_actor(self.policy.actor)
        self.high_replay_buffer.configure_correction(self.correction, self.correction_dtype, self._goals.correction_input)

    def _make_high_level(self) -> None:
        """The high level's job, and the copies of the actors it reads while the main thread acts and trains on."""
        self._high_job = HighLevelJob(self.overlap_high_level, self.flush_denormal)
        if self.overlap_high_level:
            self._acting_high_actor = frozen_copy(self.high_policy.actor)
            self._correction_actor = frozen_copy(self.policy.actor)
        else:
            self._acting_high_actor, self._correction_actor = self.high_policy.actor, self.policy.actor
        self._high_generator = th.Generator(device=self.device)
        self._high_generator.manual_seed(int(np.random.randint(2**31)) if self.seed is None else self.seed + 1)

    def _make_learners(self) -> tuple[TD3Learner, TD3Learner]:
        """Each level's TD3 learner, with its noises in its own units (env action, goal) and its learning rates."""
        low_half = ((self.action_space.high - self.action_space.low) / 2).astype(np.float32)
        low_noise, high_noise = arguments.level_noises(self, low_half.shape[0], self._goals.half_range.shape[0])
        high_lr = self.learning_rate if self.high_learning_rate is None else self.high_learning_rate
        high_actor_lr = self.actor_learning_rate if self.high_actor_learning_rate is None else self.high_actor_learning_rate
        settings = {"tau": self.tau, "critic_loss": self.critic_loss, "critic_weight_decay": float(self.critic_weight_decay)}
        low = TD3Learner(
            self.policy, low_half, *low_noise, self.lr_schedule, FloatSchedule(self.actor_learning_rate), **settings
        )
        high = TD3Learner(
            self.high_policy,
            self._goals.half_range,
            *high_noise,
            FloatSchedule(high_lr),
            FloatSchedule(high_actor_lr),
            **settings,
        )
        return low, high

    def _apply_learning_rates(self, progress_remaining: float) -> None:
        self.low_learner.apply_learning_rates(progress_remaining)
        self.high_learner.apply_learning_rates(progress_remaining)
        self._goals.apply_learning_rate(progress_remaining)

    def _set_training_mode(self, mode: bool) -> None:
        # nn.Module.train() walks every submodule at every env step: only switch policies whose output
        # depends on the mode (dropout, batch norm), as SB3 would
        for policy in self._mode_dependent_policies:
            if policy.training != mode:
                policy.set_training_mode(mode)

    # ------------------------------------------------------------------ public accessors
    @property
    def resolved_goal_half_range(self) -> np.ndarray:
        """The half-range of each goal dim (goal units): the high level proposes goals in ``[-it, it]``."""
        return self._goals.half_range

    def flat_observations(self, obs: Any) -> np.ndarray:
        """Env observations (in the env's form) as the flat float32 rows, shape (n, obs_dim), that the accessors read."""
        return self._forms.flat(obs)

    def high_level_input(self, obs: np.ndarray) -> th.Tensor | dict[str, th.Tensor]:
        """
        The high level's network input for raw flat observations (normalised under VecNormalize; a dict of
        tensors for a Dict observation).

        :param obs: raw flat observations, shape (n, obs_dim)
        """
        return self._forms.high_input(self._forms.normalised(np.asarray(obs, dtype=np.float32)))

    def high_level_goals(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """
        The goals (goal units) the high level proposes for raw flat observations.

        :param obs: raw flat observations, shape (n, obs_dim)
        :param deterministic: without exploration noise
        :return: the goals, shape (n, goal_dim)
        """
        obs = np.asarray(obs, dtype=np.float32)
        return self._high_level_goals(self._forms.normalised(obs), not deterministic, self.high_policy.actor)

    def low_level_actions(self, low_obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """
        The low level's actions, scaled to [-1, 1], for raw ``[state, goal]`` rows (``model.low_input(obs, goal)``).

        :param low_obs: the rows, shape (n, low_input.dim)
        :param deterministic: without exploration noise
        """
        with th.no_grad():
            inputs = th.as_tensor(self._forms.low_network_input(low_obs), device=self.device)
            scaled = self.policy.actor(inputs).cpu().numpy()
        if not deterministic:
            scaled = self.low_learner.explore(scaled)
        return scaled.astype(np.float32)

    # ------------------------------------------------------------------ acting
    def _high_level_goals(self, network_obs: np.ndarray, explore: bool, high_actor: th.nn.Module) -> np.ndarray:
        """Goals g (goal units) proposed by ``high_actor`` for normalised flat rows, with exploration noise if asked."""
        with th.no_grad():
            scaled = high_actor(self._forms.high_input(network_obs)).cpu().numpy()
        if explore:
            scaled = self.high_learner.explore(scaled)
        return (scaled * self._goals.half_range).astype(np.float32)

    def _hierarchy_step(
        self,
        obs: np.ndarray,
        network_obs: np.ndarray,
        goals: GoalState,
        new_goal: np.ndarray,
        phase: Phase,
        high_actor: th.nn.Module,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        One step of the hierarchy for a batch of envs: a new goal where ``new_goal``, then the low level's action.

        :param obs: raw flat observations, shape (n, obs_dim)
        :param network_obs: the same, normalised (the high level's input)
        :param goals: each env's goal; updated in place
        :param new_goal: envs that take a new goal now, shape (n,) bool
        :param phase: the warm-up's uniform goals and actions, the pre-training's Gaussian goals, each level's exploration
        :param high_actor: the high-level actor that proposes goals
        :return: the low-level actions scaled to [-1, 1], the relative goals and the low-level inputs
        """
        state_goal = self.low_input.goal_dims(obs)
        if new_goal.any():
            n, half_range = int(new_goal.sum()), self._goals.half_range
            if phase.warmup:
                new_goals = variants.uniform_goals(n, half_range)
            elif phase.pretrain:
                new_goals = variants.pretraining_goals(n, half_range, self.pretrain_goal_std_scale)
            else:
                new_goals = self._high_level_goals(network_obs[new_goal], phase.explore_high, high_actor)
            goals.set_goals(new_goal, state_goal, new_goals)
        goal = goals.relative_goals(state_goal)
        low_obs = self.low_input(obs, goal)
        if phase.warmup:
            scaled_action = np.random.uniform(-1.0, 1.0, size=(len(obs), *self.action_space.shape)).astype(np.float32)
        else:
            scaled_action = self.low_level_actions(low_obs, deterministic=not phase.explore_low)
        goals.steps += 1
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
        obs, network_obs, vectorized = self._forms.predict_input(observation)
        n, goal_dim = len(obs), len(self._goals.half_range)
        goals = GoalState.empty(n, goal_dim) if state is None else GoalState.from_predict_state(state, n, goal_dim)
        self._join_high_level()  # e.g. an EvalCallback during learn: act with the latest high level
        new_goal = goals.due(self.c, state is None, episode_start)
        explore = not deterministic
        phase = Phase(explore_high=explore, explore_low=explore)
        scaled_action, _, _ = self._hierarchy_step(obs, network_obs, goals, new_goal, phase, self.high_policy.actor)
        action = self.policy.unscale_action(scaled_action)
        if not vectorized:
            action = action.squeeze(axis=0)
        return action, goals.as_predict_state()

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
        if self._windows is None or self._last_obs is not last_obs:
            obs_dim, goal_dim = int(self._forms.flat_space.shape[0]), len(self._goals.half_range)
            self._windows = Windows.fresh(self.n_envs, goal_dim, obs_dim, self.c, self.action_space.shape)
        self._join_high_level()
        copy_parameters(self.high_policy.actor, self._acting_high_actor)
        return result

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
        Run the hierarchy in the env: at each step act, record the step in each env's c-step window,
        store the low-level transition in ``replay_buffer``, and store each window that closes in
        ``high_replay_buffer``.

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
        assert self._windows is not None and self._last_obs is not None
        num_collected_steps, num_collected_episodes = 0, 0
        callback.on_rollout_start()
        while should_collect_more_steps(train_freq, num_collected_steps, num_collected_episodes):
            pretrain = self.num_timesteps < self.low_pretrain_steps
            phase = Phase(self.num_timesteps < learning_starts, pretrain, True, not (self.freeze_low_level and not pretrain))
            acted = self._act(phase)
            new_obs, rewards, dones, infos = env.step(self.policy.unscale_action(acted.scaled_action))
            self.num_timesteps += env.num_envs
            num_collected_steps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, continue_training=False)
            self._update_info_buffer(infos, dones)
            step = self._forms.step_outcome(new_obs, rewards, dones, infos, self.num_timesteps)
            next_goal = self._store_low_transition(replay_buffer, acted, step)
            self._close_windows(step, next_goal, store=not pretrain)
            self._last_obs = new_obs
            if self._vec_normalize_env is not None:
                self._last_original_obs = step.new_raw_obs
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()
            num_collected_episodes += self._count_episodes(dones, log_interval)
        callback.on_rollout_end()
        self._last_rollout_steps = num_collected_steps * env.num_envs
        return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, True)

    def _act(self, phase: Phase) -> Acted:
        """The hierarchy's step from the last observations, recorded in the windows; returns what it stores."""
        windows = self._windows
        assert windows is not None
        # raw observations (VecNormalize's originals): goals, h, the intrinsic reward and the windows live in them
        obs = self._forms.flat(self._last_obs if self._vec_normalize_env is None else self._last_original_obs)
        new_goal = windows.new_goal
        scaled_action, goal, low_obs = self._hierarchy_step(
            obs, self._forms.normalised(obs), windows, new_goal, phase, self._acting_high_actor
        )
        windows.open(goal, obs)
        if self.correction == "importance":  # the behaviour policy's log-probability of each window
            windows.behaviour_log_probs[new_goal] = 0.0
            if not phase.warmup:  # the warm-up's uniform actions count 0
                network_low_obs = self._forms.low_network_input(low_obs)
                windows.behaviour_log_probs += variants.behaviour_log_probs(self.policy.actor, network_low_obs, scaled_action)
        windows.record(obs, scaled_action)
        return Acted(obs, scaled_action, goal, low_obs)

    def _store_low_transition(self, replay_buffer: ReplayBuffer, acted: Acted, step: Step) -> np.ndarray:
        """Store the low level's transition: its intrinsic reward, and its next goal by the goal transition h (returned)."""
        obs, goal, next_obs = acted.obs, acted.goal, step.next_obs
        state_goal, next_state_goal = self.low_input.goal_dims(obs), self.low_input.goal_dims(next_obs)
        r_low = self._intrinsic_reward(state_goal, goal, next_state_goal)
        next_goal = goal_transition(state_goal, goal, next_state_goal)
        # a relabelling buffer also stores what it needs of s and s' (their goal dims, or phi's inputs)
        stored: dict[str, np.ndarray] = {}
        if self._store_goal_dims:
            stored["state_goal_dims"], stored["next_state_goal_dims"] = self._goals.buffer_inputs(obs, next_obs)
        next_low_obs = self.low_input(next_obs, next_goal)
        replay_buffer.add(acted.low_obs, next_low_obs, acted.scaled_action, r_low, step.dones, step.infos, **stored)
        self.logger.record_mean("rollout/intrinsic_reward", float(r_low.mean()))
        return next_goal

    def _close_windows(self, step: Step, next_goal: np.ndarray, store: bool) -> None:
        """Add the step's env rewards to the windows and store those that close now in the high-level buffer (if ``store``)."""
        windows = self._windows
        assert windows is not None
        window_end = windows.close(step.rewards, step.dones, self.c)
        if not (window_end.any() and store):  # pre-training: the high level does not learn
            return
        timeouts = np.array([info.get("TimeLimit.truncated", False) for info in step.infos])
        self.high_replay_buffer.add(
            next_obs=step.next_obs[window_end],
            reward=self.reward_scale * windows.reward_sum[window_end],
            done=step.dones[window_end].astype(np.float32),
            timeouts=timeouts[window_end].astype(np.float32),
            **windows.closed(window_end, self.correction == "importance"),
        )
        # how close the low level got to its subgoal: the distance left, and as a share of the distance
        # at the window's start (the second does not grow with the goals' size)
        final_distance = np.linalg.norm(next_goal[window_end], axis=-1)
        start_distance = np.linalg.norm(windows.goals[window_end], axis=-1)
        self.logger.record_mean("rollout/subgoal_final_distance", float(final_distance.mean()))
        ratio = float((final_distance / np.maximum(start_distance, 1e-8)).mean())
        self.logger.record_mean("rollout/subgoal_distance_ratio", ratio)

    def _count_episodes(self, dones: np.ndarray, log_interval: int | None) -> int:
        """Count the episodes that end now, and dump the logs every ``log_interval`` of them."""
        for done in dones:
            if done:
                self._episode_num += 1
                if log_interval is not None and self._episode_num % log_interval == 0:
                    self.dump_logs()
        return int(np.sum(dones))

    # ------------------------------------------------------------------ training
    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self._set_training_mode(True)
        self._apply_learning_rates(self._current_progress_remaining)
        frozen = self.freeze_low_level and self.num_timesteps > self.low_pretrain_steps
        loss_fn = CRITIC_LOSSES[self.critic_loss]
        for _ in range(0 if frozen else gradient_steps):
            self._n_updates += 1
            # the low-level buffer holds raw [state, goal] rows: the networks' form is made here, not by the buffer
            data = self._forms.low_samples(self.replay_buffer.sample(batch_size, env=None))
            target_noise = self.low_learner.target_noise
            data, representation_loss = self._goals.train(
                data, self.policy, self._intrinsic_reward, self.gamma, target_noise, loss_fn
            )
            if representation_loss is not None:
                self.logger.record_mean("train/representation_loss", representation_loss)
            critic_loss, actor_loss = self.low_learner.update(data, self.gamma, self._n_updates % self.policy_delay == 0)
            self.logger.record_mean("train/low/critic_loss", critic_loss)
            if actor_loss is not None:
                self.logger.record_mean("train/low/actor_loss", actor_loss)

        schedule = (self._last_rollout_steps, self.learning_starts, self.high_train_freq, self.high_gradient_steps)
        n_high, self._high_update_marker = high_update_count(self._high_update_marker, self.num_timesteps, *schedule)
        if n_high > 0 and self.high_replay_buffer.size() > 0:
            high_gamma = self.gamma if self.high_gamma is None else self.high_gamma
            self._start_high_updates(n_high, self.high_batch_size or batch_size, high_gamma)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/high/n_updates", self._n_high_updates, exclude="tensorboard")

    def _start_high_updates(self, n_updates: int, batch_size: int, gamma: float) -> None:
        """
        Sample ``n_updates`` high-level batches now and run their correction and TD3 updates, on the
        background thread if ``overlap_high_level`` (the previous job is finished first).
        """
        self._join_high_level()
        self._goals.sync()  # the windows' goal dims: a learned phi as it is now
        windows = [self.high_replay_buffer.sample_windows(batch_size, env=self._vec_normalize_env) for _ in range(n_updates)]
        first_update = self._n_high_updates
        self._n_high_updates += n_updates
        # the state the sequential schedule would see now (the same modules without overlap: nothing to copy)
        copy_parameters(self.high_policy.actor, self._acting_high_actor)
        copy_parameters(self.policy.actor, self._correction_actor)
        stats = self._high_job.start(self._high_level_updates, windows, first_update, gamma)
        if stats is not None:
            self._record_high_level_stats(stats)

    def _high_level_updates(self, windows: list, first_update: int, gamma: float) -> Stats:
        """The off-policy correction and TD3 update of each sampled batch of windows; returns their statistics."""
        stats = []
        for i, batch in enumerate(windows):
            data, correction_stats = self.high_replay_buffer.relabel(batch, self._correction_actor, self._high_generator)
            update_actor = (first_update + i + 1) % self.policy_delay == 0
            critic_loss, actor_loss = self.high_learner.update(
                self._forms.high_samples(data), gamma, update_actor, generator=self._high_generator
            )
            step_stats = {"train/high/critic_loss": critic_loss}
            if actor_loss is not None:
                step_stats["train/high/actor_loss"] = actor_loss
            stats.append(step_stats | {f"correction/{key}": value for key, value in correction_stats.items()})
        return stats

    def _record_high_level_stats(self, stats: Stats) -> None:
        for step_stats in stats:
            for key, value in step_stats.items():
                self.logger.record_mean(key, value)

    def _join_high_level(self) -> None:
        """Wait for the background high-level job, if any, and log its statistics."""
        job = getattr(self, "_high_job", None)
        if job is not None:
            self._record_high_level_stats(job.join())

    def learn(
        self: SelfHIRO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "HIRO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfHIRO:
        if not arguments.is_number(total_timesteps) or total_timesteps < 0:
            raise ValueError(f"`total_timesteps` must be a finite number >= 0 (e.g. 1e7), got {total_timesteps!r}")
        with training_threads(self.overlap_high_level and self.device.type == "cpu", self.flush_denormal):
            try:
                return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
            finally:
                # the background thread ends with learn, whether it returns, raises or is interrupted
                self._record_high_level_stats(self._high_job.close(quiet=sys.exc_info()[0] is not None))

    def save(self, *args: Any, **kwargs: Any) -> None:
        self._join_high_level()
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
        :param kwargs: attributes to set on the model (SB3's meaning)
        :return: the model
        """
        saved_by = arguments.saved_by_other_algorithm(path)
        if saved_by is not None:
            raise ValueError(
                f"{path} is not a HIRO model: it was saved by {saved_by}. Load it with that algorithm's own load(); "
                "HIRO.load() takes the zip files that HIRO.save() writes"
            )
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    # ------------------------------------------------------------------ saving
    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *_NOT_SAVED]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "policy.actor.optimizer", "policy.critic.optimizer"]
        state_dicts += ["high_policy", "high_policy.actor.optimizer", "high_policy.critic.optimizer"]
        if self.goal_representation == "learned":
            state_dicts += ["representation", "representation.optimizer"]
        return state_dicts, []

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """
        Save both replay buffers (low-level transitions, high-level windows) in one pickle, unfilled rows left out.

        :param path: file to write (created with its folders if needed)
        """
        low, high = CompactBuffer(self.replay_buffer), CompactBuffer(self.high_replay_buffer)
        save_to_pkl(path, {"low": low, "high": high}, self.verbose)

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """
        Load both replay buffers saved by :meth:`save_replay_buffer`.

        :param path: the pickle file
        :param truncate_last_traj: unused (kept for SB3's signature)
        """
        self._join_high_level()
        low, high = arguments.checked_buffers(load_from_pkl(path, self.verbose), path, self)
        low.device = high.device = self.device
        high.set_low_level_actor(self.policy.actor)
        high.configure_correction(self.correction, self.correction_dtype, self._goals.correction_input)
        self.replay_buffer, self.high_replay_buffer = low, high


def _made(env: GymEnv | str) -> GymEnv:
    """The env, made if it is an ID: a goal-conditioned Dict env (Gymnasium-Robotics) also reports its
    ``info["success"]`` as the ``info["is_success"]`` that SB3's evaluation reads."""
    if not isinstance(env, str):
        return env
    made = gym.make(env)
    return SuccessInfo(made) if isinstance(made.observation_space, spaces.Dict) else made


def _mode_dependent(policy: th.nn.Module) -> bool:
    """Whether the policy's output depends on its training mode (dropout, batch norm)."""
    mode_dependent = (th.nn.modules.dropout._DropoutNd, th.nn.modules.batchnorm._NormBase)
    return any(isinstance(module, mode_dependent) for module in policy.modules())
