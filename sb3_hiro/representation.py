"""
The learned goal representation of the paper's FuN ablation (Table 1 "FuN representation"; appendix
"Benchmark Details, FuN": "a two-hidden-layer feed-forward neural network for embedding the
observations [...]. The higher-level policy specifies high-level actions and rewards low-level
behavior with respect to this representation"): ``HIRO(goal_representation="learned")``.

With it, the goal dims of a state are ``phi(s)`` instead of ``s[goal_indices]``: the high level's goals
are desired changes of ``phi``, the goal transition is ``h = phi(s) + g - phi(s')`` and the low level's
reward is ``r(phi(s), g, phi(s'))``. ``phi`` ends in a tanh, so ``phi(s)`` lies in [-1, 1]^d and the
goals get the half-range 1 on every dim.

- input of ``phi``: the observation without the hidden dims (the task target: the low level, whose
  reward ``phi`` defines, does not see it), *not* zeroed (the release zeroes x, y only in the low
  level's input; a goal space blind to x, y could not ask for a move)
- training rule (the appendix does not give one): the low level's critic loss, its TD target computed
  with the reward and the next goal recomputed through ``phi`` on every sampled batch,
  ``L(phi) = sum_j loss(Q_j(s, g, a), r(phi(s), g, phi(s')) + gamma (1 - d) min_j Q'_j(s', h_phi, a'))``
  with ``h_phi = phi(s) + g - phi(s')`` and ``a'`` the target actor's smoothed action at ``(s', h_phi)``.
  The gradient reaches ``phi`` through the target only (``Q_j(s, g, a)`` does not depend on it: the
  stored goal ``g`` is the goal the low level was given); only ``phi``'s parameters are updated by it,
  the critic's own update stays TD3's (target detached). Like FuN, whose goal space learns from the
  losses of the levels that use it, and unlike HIRO's raw goals, nothing anchors ``phi`` to the
  environment: a constant ``phi`` is a fixed point (every goal is then unreachable and the reward
  ``-||g||`` is predictable), which is the weakness the paper reports (section 5: learned
  representations give the low level no early reward signal).

Because ``phi`` changes as it trains, the low-level buffer (:class:`RepresentationReplayBuffer`) stores
the raw inputs of ``phi`` for s and s' and the next goal and reward are recomputed at sample time;
the high level's correction applies ``phi`` to the stored windows each time they are sampled.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import FloatSchedule
from stable_baselines3.common.vec_env import VecNormalize

from sb3_hiro.goals import ArrayT, GoalSpec, LowLevelInput, goal_transition
from sb3_hiro.td3_learner import smoothing_noise
from sb3_hiro.variants import GoalRelabelReplayBuffer, uniform_goals

#: the goal representations of :class:`sb3_hiro.HIRO` (``goal_representation=...``)
GOAL_REPRESENTATIONS = ("raw", "learned")

#: defaults of ``representation_kwargs``: two hidden layers, as the paper's appendix
REPRESENTATION_DEFAULTS: dict[str, Any] = {
    "net_arch": [300, 300],
    "activation_fn": th.nn.ReLU,
    "learning_rate": 1e-4,
    "optimizer_kwargs": {"fused": True},
}


class GoalRepresentation(th.nn.Module):
    """
    ``phi``: an MLP from the observation's visible dims to ``[-1, 1]^dim`` (tanh output), with its Adam
    optimiser as ``.optimizer`` (like SB3's actors and critics).

    :param input_dim: number of input dims (the observation without the hidden dims)
    :param dim: the representation's size, the goal dim
    :param net_arch: hidden layer sizes (the paper: two hidden layers)
    :param activation_fn: activation of the hidden layers
    :param learning_rate: Adam's learning rate
    :param optimizer_kwargs: further Adam keyword arguments
    """

    optimizer: th.optim.Optimizer | None

    def __init__(
        self,
        input_dim: int,
        dim: int,
        net_arch: Sequence[int] = (300, 300),
        activation_fn: type[th.nn.Module] = th.nn.ReLU,
        learning_rate: float = 1e-4,
        optimizer_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__()
        layers: list[th.nn.Module] = []
        sizes = [input_dim, *net_arch]
        for n_in, n_out in itertools.pairwise(sizes):
            layers += [th.nn.Linear(n_in, n_out), activation_fn()]
        layers += [th.nn.Linear(sizes[-1], dim), th.nn.Tanh()]
        self.net = th.nn.Sequential(*layers)
        self.input_dim, self.dim = input_dim, dim
        self.optimizer = th.optim.Adam(self.parameters(), lr=learning_rate, **dict(optimizer_kwargs or {}))

    def forward(self, state: th.Tensor) -> th.Tensor:
        return self.net(state)


def make_goal_representation(
    goal_spec: GoalSpec, obs_dim: int, dim: int | None, kwargs: Mapping[str, Any] | None
) -> GoalRepresentation:
    """
    Build ``phi`` for ``HIRO(goal_representation="learned", representation_dim=dim, representation_kwargs=kwargs)``.

    :param goal_spec: the resolved goal spec (its hidden dims are not ``phi``'s input)
    :param obs_dim: the observation's size
    :param dim: the representation's size (``None``: as many as the raw goal dims)
    :param kwargs: overrides of :data:`REPRESENTATION_DEFAULTS`
    """
    unknown = set(kwargs or {}) - set(REPRESENTATION_DEFAULTS)
    if unknown:
        raise ValueError(
            f"Unknown key(s) {sorted(unknown)} in representation_kwargs; allowed keys are {sorted(REPRESENTATION_DEFAULTS)}"
        )
    dim = goal_spec.goal_dim if dim is None else dim
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim <= 0:
        raise ValueError(f"`representation_dim` must be a positive integer or None, got {dim!r}")
    options = {**REPRESENTATION_DEFAULTS, **(kwargs or {})}
    return GoalRepresentation(len(goal_spec.low_level_state_indices(obs_dim)), int(dim), **options)


class LearnedGoalInput(LowLevelInput):
    """
    :class:`sb3_hiro.goals.LowLevelInput` whose goal dims are ``phi(s)``: the hook through which
    collection, ``predict`` and the correction's windows see the learned representation.

    ``phi`` is held by reference (no gradient: it is trained on sampled batches only) and dropped
    when pickled, like the high-level buffer's actor; set it again with :attr:`representation`.

    :param goal_spec: the resolved goal spec
    :param obs_dim: the environment's observation size
    :param representation: ``phi``
    """

    def __init__(self, goal_spec: GoalSpec, obs_dim: int, representation: GoalRepresentation | None) -> None:
        super().__init__(goal_spec, obs_dim)
        self.representation = representation
        if representation is not None:
            self.dim = self.state_dim + representation.dim

    def representation_input(self, obs: ArrayT) -> ArrayT:
        """The input of ``phi``: the observation without its hidden dims (not zeroed)."""
        if isinstance(obs, th.Tensor):
            return obs.index_select(-1, self._torch(obs.device)[0])
        return obs[..., self.state_indices]

    def goal_dims(self, obs: ArrayT) -> ArrayT:
        """``phi(s)``, shape (..., dim)."""
        if self.representation is None:
            raise RuntimeError("LearnedGoalInput has no representation: set .representation first")
        with th.no_grad():
            if isinstance(obs, th.Tensor):
                return self.representation(self.representation_input(obs))
            device = next(self.representation.parameters()).device
            state = th.as_tensor(self.representation_input(obs), dtype=th.float32, device=device)
            return self.representation(state).cpu().numpy()

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        state["representation"] = None
        return state


class RepresentationSamples(NamedTuple):
    """Low-level samples for a learned representation: SB3's fields plus ``phi``'s raw inputs of s and s'."""

    observations: th.Tensor  # [state, g], (B, S + d)
    actions: th.Tensor
    next_observations: th.Tensor  # [state', stored next goal]: the goal part is recomputed through phi
    dones: th.Tensor
    rewards: th.Tensor  # stored at collection: recomputed through phi
    states: th.Tensor  # phi's input of s, (B, I)
    next_states: th.Tensor  # phi's input of s', (B, I)


class RepresentationReplayBuffer(GoalRelabelReplayBuffer):
    """
    The low level's buffer with a learned goal representation: it stores ``phi``'s raw inputs of s and s'
    (in ``state_goal_dims`` / ``next_state_goal_dims``, ``input_dim`` wide) and samples
    :class:`RepresentationSamples`, from which :func:`representation_update` recomputes the next goal
    and the reward through the current ``phi``. With ``relabel_fraction`` > 0, the relabelled goals are
    drawn uniformly from [-1, 1]^d, the learned goal range.

    :param args: :class:`sb3_hiro.variants.GoalRelabelReplayBuffer`'s arguments
    :param input_dim: size of ``phi``'s input
    :param kwargs: :class:`sb3_hiro.variants.GoalRelabelReplayBuffer`'s keyword arguments
    """

    def __init__(self, *args: Any, input_dim: int = 1, **kwargs: Any):
        super().__init__(*args, stored_dims=input_dim, **kwargs)
        self.input_dim = input_dim

    def _relabel(
        self, rows: np.ndarray, envs: np.ndarray, obs: np.ndarray, next_obs: np.ndarray, rewards: np.ndarray
    ) -> np.ndarray:
        """Relabel the goals only: the next goal and the reward are recomputed through ``phi`` after sampling."""
        relabel = np.random.random(len(rows)) < self.relabel_fraction
        if relabel.any():
            obs[relabel, -self.goal_dim :] = uniform_goals(int(relabel.sum()), self.goal_half_range)
        return relabel

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> RepresentationSamples:  # type: ignore[override]
        env_indices, data = self._relabelled_rows(batch_inds, env)
        inputs = (self.state_goal_dims[batch_inds, env_indices], self.next_state_goal_dims[batch_inds, env_indices])
        return RepresentationSamples(*tuple(map(self.to_torch, (*data, *inputs))))


def recompute_through_representation(
    representation: GoalRepresentation, samples: RepresentationSamples, reward_fn: Callable[..., th.Tensor]
) -> tuple[th.Tensor, th.Tensor]:
    """
    The next low-level input ``[state', h(phi(s), g, phi(s'))]`` and the reward ``r(phi(s), g, phi(s'))``
    of sampled transitions, through the current ``phi`` (differentiable in ``phi``).

    :return: next observations (B, S + d) and rewards (B, 1)
    """
    phi_s, phi_next = representation(samples.states), representation(samples.next_states)
    goal_dim = phi_s.shape[-1]
    goal = samples.observations[:, -goal_dim:]
    next_goal = goal_transition(phi_s, goal, phi_next)
    next_observations = th.cat([samples.next_observations[:, :-goal_dim], next_goal], dim=-1)
    return next_observations, reward_fn(phi_s, goal, phi_next).reshape(-1, 1)


def representation_update(
    representation: GoalRepresentation,
    policy: Any,
    samples: RepresentationSamples,
    reward_fn: Callable[..., th.Tensor],
    gamma: float,
    target_noise: th.Tensor,
    loss_fn: Callable[[th.Tensor, th.Tensor], th.Tensor],
) -> tuple[ReplayBufferSamples, float]:
    """
    One step of ``phi``'s training rule (module docstring): the low level's critic loss, with the TD target
    recomputed through ``phi``, minimised over ``phi``'s parameters only.

    :param representation: ``phi`` (with its ``.optimizer``)
    :param policy: the low level's TD3 policy (critic, critic_target, actor_target)
    :param samples: a low-level batch from :class:`RepresentationReplayBuffer`
    :param reward_fn: the intrinsic reward ``r(phi(s), g, phi(s'))``
    :param gamma: the low level's discount
    :param target_noise: the target policy smoothing noise, clipped, in [-1, 1] action units, (B, A)
    :param loss_fn: the critic loss (huber or mse)
    :return: the batch with the next goals and rewards of ``phi`` before this step (detached), for the
        low level's TD3 update, and ``phi``'s loss
    """
    next_observations, rewards = recompute_through_representation(representation, samples, reward_fn)
    next_actions = (policy.actor_target(next_observations) + target_noise).clamp(-1, 1)
    next_q = th.cat(policy.critic_target(next_observations, next_actions), dim=1).min(dim=1, keepdim=True).values
    target_q = rewards + (1 - samples.dones) * gamma * next_q
    with th.no_grad():
        current_q = policy.critic(samples.observations, samples.actions)
    loss = sum(loss_fn(q, target_q) for q in current_q)
    assert isinstance(loss, th.Tensor) and representation.optimizer is not None
    params = list(representation.parameters())
    grads = th.autograd.grad(loss, params)
    for param, grad in zip(params, grads, strict=True):
        param.grad = grad
    representation.optimizer.step()
    data = ReplayBufferSamples(
        samples.observations, samples.actions, next_observations.detach(), samples.dones, rewards.detach()
    )
    return data, loss.item()


class RawGoals:
    """
    The paper's goals: the goal dims of the state, ``s[goal_indices]``, with the goal spec's ranges.

    The goal space of a HIRO model is one of this or :class:`LearnedGoals`, which share these members;
    the model asks it, not the goal representation's name, what to store and what to train.

    :param goal_spec: the resolved goal spec
    :param obs_dim: the flat observation's size
    """

    representation: GoalRepresentation | None = None

    def __init__(self, goal_spec: GoalSpec, obs_dim: int) -> None:
        self.low_input = LowLevelInput(goal_spec, obs_dim)
        self.half_range = goal_spec.half_range
        self.action_space = goal_spec.goal_space()

    @property
    def correction_input(self) -> LowLevelInput | None:
        """The low level's view that the correction applies to the stored windows (``None``: the buffer's own)."""
        return None

    def buffer_inputs(self, obs: np.ndarray, next_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What a relabelling low-level buffer stores of s and s': their goal dims."""
        return self.low_input.goal_dims(obs), self.low_input.goal_dims(next_obs)

    def default_buffer_class(self, relabel: bool) -> type[ReplayBuffer]:
        """The low level's buffer class where none is given: HER-style relabelling if ``relabel``, else SB3's."""
        return GoalRelabelReplayBuffer if relabel else ReplayBuffer

    def buffer_kwargs(self) -> dict[str, Any]:
        """The low-level buffer's keyword arguments this goal space needs."""
        return {}

    def train(
        self, samples: Any, policy: Any, reward_fn: Callable[..., Any], gamma: float, target_noise: Any, loss_fn: Callable
    ) -> tuple[ReplayBufferSamples, float | None]:
        """
        A low-level batch as the level's TD3 update reads it (raw goals: as sampled), after training the
        goal representation on it, if any.

        :param samples: the sampled batch
        :param policy: the low level's TD3 policy
        :param reward_fn: the intrinsic reward
        :param gamma: the low level's discount
        :param target_noise: the low level's target policy smoothing noise (std, clip) in [-1, 1] units
        :param loss_fn: the critic loss
        :return: the batch, and the representation's loss (``None``: none trained)
        """
        return samples, None

    def sync(self) -> None:
        """Bring the correction's copy up to date before the high level's job starts (raw goals: nothing to do)."""

    def apply_learning_rate(self, progress_remaining: float) -> None:
        """Set the representation's learning rate from its schedule (raw goals: none)."""


class LearnedGoals(RawGoals):
    """
    FuN's learned goals: ``phi(s)``, in ``[-1, 1]^d``, trained with the low level (:func:`representation_update`).

    The correction reads a frozen copy of ``phi``, synced when each high-level job starts (:meth:`sync`).

    :param goal_spec: the resolved goal spec
    :param obs_dim: the flat observation's size
    :param representation: ``phi``
    :param frozen: the correction's copy of ``phi``
    """

    def __init__(self, goal_spec: GoalSpec, obs_dim: int, representation: GoalRepresentation, frozen: th.nn.Module) -> None:
        self.representation = representation
        self.frozen = frozen
        self.low_input = LearnedGoalInput(goal_spec, obs_dim, representation)
        self._correction_input = LearnedGoalInput(goal_spec, obs_dim, frozen)  # type: ignore[arg-type]
        self.half_range = np.ones(representation.dim, dtype=np.float32)
        self.action_space = spaces.Box(-self.half_range, self.half_range, dtype=np.float32)
        assert representation.optimizer is not None
        self.schedule = FloatSchedule(representation.optimizer.param_groups[0]["lr"])

    @property
    def correction_input(self) -> LowLevelInput:
        """The low level's view that the correction applies to the stored windows: through the frozen ``phi``."""
        return self._correction_input

    def buffer_inputs(self, obs: np.ndarray, next_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the low-level buffer stores of s and s': ``phi``'s inputs."""
        assert isinstance(self.low_input, LearnedGoalInput)
        return self.low_input.representation_input(obs), self.low_input.representation_input(next_obs)

    def default_buffer_class(self, relabel: bool) -> type[ReplayBuffer]:
        """The low level's buffer class where none is given: one that stores ``phi``'s inputs."""
        return RepresentationReplayBuffer

    def buffer_kwargs(self) -> dict[str, Any]:
        """The width of ``phi``'s inputs, which the low-level buffer stores."""
        return {"input_dim": self.representation.input_dim}

    def train(
        self, samples: Any, policy: Any, reward_fn: Callable[..., Any], gamma: float, target_noise: Any, loss_fn: Callable
    ) -> tuple[ReplayBufferSamples, float | None]:
        """One step of ``phi``'s training rule on a low-level batch; the batch with its goals and rewards through ``phi``."""
        noise = smoothing_noise(samples.actions.shape, target_noise, samples.actions.device)
        return representation_update(self.representation, policy, samples, reward_fn, gamma, noise, loss_fn)

    def sync(self) -> None:
        """Copy ``phi`` into the correction's frozen copy."""
        with th.no_grad():
            for src, dst in zip(self.representation.parameters(), self.frozen.parameters(), strict=True):
                dst.copy_(src)

    def apply_learning_rate(self, progress_remaining: float) -> None:
        """Set ``phi``'s learning rate from its schedule (SB3's ``progress_remaining``: 1 to 0)."""
        assert self.representation.optimizer is not None
        for group in self.representation.optimizer.param_groups:
            group["lr"] = self.schedule(progress_remaining)
