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
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_hiro.goals import ArrayT, GoalSpec, LowLevelInput, goal_transition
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
    :class:`RepresentationSamples`, from which :func:`representation_td_target` recomputes the next goal
    and the reward through the current ``phi``. With ``relabel_fraction`` > 0, the relabelled goals are
    drawn uniformly from [-1, 1]^d, the learned goal range.

    :param input_dim: size of ``phi``'s input
    (the other parameters: :class:`sb3_hiro.variants.GoalRelabelReplayBuffer`'s)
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
        goal_half_range: Sequence[float] | np.ndarray = (1.0,),
        relabel_fraction: float = 0.0,
        intrinsic_reward: str = "l2",
        sparse_reward_radius: float = 1.0,
        input_dim: int = 1,
    ):
        super().__init__(buffer_size, observation_space, action_space, device, n_envs, optimize_memory_usage,
                         handle_timeout_termination, goal_half_range, relabel_fraction, intrinsic_reward,
                         sparse_reward_radius)  # fmt: skip
        self.input_dim = input_dim
        self.state_goal_dims = np.zeros((self.buffer_size, self.n_envs, input_dim), dtype=np.float32)
        self.next_state_goal_dims = np.zeros_like(self.state_goal_dims)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> RepresentationSamples:  # type: ignore[override]
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs = self.observations[batch_inds, env_indices, :].copy()
        relabel = np.random.random(len(batch_inds)) < self.relabel_fraction
        if relabel.any():
            obs[relabel, -self.goal_dim :] = uniform_goals(int(relabel.sum()), self.goal_half_range)
        self.last_relabelled = relabel
        data = (
            self._normalize_obs(obs, env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[batch_inds, env_indices, :], env),
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
            self.state_goal_dims[batch_inds, env_indices],
            self.next_state_goal_dims[batch_inds, env_indices],
        )
        return RepresentationSamples(*tuple(map(self.to_torch, data)))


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
