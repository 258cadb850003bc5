"""
The TD3 learner of one level of the hierarchy (Fujimoto et al., 2018), used by both levels of HIRO.

It holds what makes an SB3 ``TD3Policy`` learn: the update (twin critics, clipped target policy
smoothing, delayed actor and target updates), the optimisers' learning-rate schedules and weight
decay, and the Gaussian exploration noise, with every noise given in the level's own units (env
action units for the low level, goal units for the high level) and applied in the ``[-1, 1]``
units of its actor. The policy itself stays SB3's: ``model.policy`` and ``model.high_policy`` are
``TD3Policy`` instances, saved and loaded as any SB3 policy.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule
from stable_baselines3.td3.policies import TD3Policy

from sb3_hiro.td3_kernels import (
    CRITIC_LOSSES,
    adam_step,
    clear_grads,
    hand_written_networks,
    polyak_update,
    td3_update_by_hand,
)

__all__ = ["CRITIC_LOSSES", "TD3Learner", "critic_weights_frozen", "smoothing_noise", "td3_target", "td3_update"]


@contextmanager
def critic_weights_frozen(policy: TD3Policy) -> Iterator[None]:
    """
    Within the block, the critic's own trainable weights take no gradients, so that a loss
    back-propagates through the critic only to its inputs (the actor's actions). A features
    extractor shared with the actor keeps its gradients: it is the actor's too.
    """
    actor_parameters = {id(param) for param in policy.actor.parameters()}
    frozen = [param for param in policy.critic.parameters() if param.requires_grad and id(param) not in actor_parameters]
    for param in frozen:
        param.requires_grad_(False)
    try:
        yield
    finally:
        for param in frozen:
            param.requires_grad_(True)


def smoothing_noise(
    shape: th.Size, target_noise: tuple[th.Tensor, th.Tensor], device: th.device, generator: th.Generator | None = None
) -> th.Tensor:
    """
    TD3's target policy smoothing noise: ``clip(N(0, std^2), -clip, clip)`` per action dim, in [-1, 1] units.

    :param shape: the actions' shape
    :param target_noise: std and clip, per action dim
    :param device: where to draw it
    :param generator: random generator (default: torch's global one)
    """
    noise = th.randn(shape, generator=generator, device=device)
    std, clip = target_noise
    return th.maximum(th.minimum(noise * std, clip), -clip)


def td3_target(policy: TD3Policy, data: ReplayBufferSamples, gamma: float, noise: th.Tensor) -> th.Tensor:
    """
    TD3's critic target through the policy's target networks: clipped double Q with target policy
    smoothing, ``r + (1 - done) * gamma * min_i Q'_i(s', clip(mu'(s') + noise))``.

    :param noise: the smoothing noise (:func:`smoothing_noise`)
    """
    with th.no_grad():
        next_actions = (policy.actor_target(data.next_observations) + noise).clamp(-1, 1)
        next_q = th.cat(policy.critic_target(data.next_observations, next_actions), dim=1)
        next_q, _ = th.min(next_q, dim=1, keepdim=True)
        return data.rewards + (1 - data.dones) * gamma * next_q


def td3_update(
    policy: TD3Policy,
    data: ReplayBufferSamples,
    gamma: float,
    target_noise: tuple[th.Tensor, th.Tensor],
    update_actor: bool,
    tau: float,
    critic_loss: str = "huber",
    generator: th.Generator | None = None,
    autograd: bool = False,
) -> tuple[float, float | None]:
    """
    One TD3 update of a policy: twin critics, clipped target policy smoothing, delayed actor and
    target updates.

    Where the policy's networks allow it (:func:`sb3_hiro.td3_kernels.hand_written_networks`: SB3's
    default MLPs), the gradients are computed by hand with the ops autograd would run
    (:func:`sb3_hiro.td3_kernels.td3_update_by_hand`), without building its graph: the same update bit
    for bit. Otherwise, or with ``autograd=True``, it goes through ``loss.backward()``, as below.

    :param policy: the level's TD3 policy
    :param data: a minibatch (actions scaled to [-1, 1])
    :param gamma: the discount
    :param target_noise: std and clip of the target policy smoothing noise, per action dim, in [-1, 1] units
    :param update_actor: also update the actor and the target networks (every ``policy_delay`` critic updates)
    :param tau: the soft update coefficient of the target networks
    :param critic_loss: ``"huber"`` or ``"mse"``
    :param generator: random generator of the target policy noise (default: torch's global one)
    :param autograd: take autograd's path even where the hand-written backward applies
    :return: critic loss, actor loss (None if not updated)
    """
    if critic_loss not in CRITIC_LOSSES:
        raise ValueError(f"Unknown critic_loss={critic_loss!r}; allowed values are {list(CRITIC_LOSSES)}")
    noise = smoothing_noise(data.actions.shape, target_noise, data.actions.device, generator)
    networks = None if autograd else hand_written_networks(policy)
    if networks is not None:
        return td3_update_by_hand(policy, networks, data, gamma, noise, update_actor, tau, critic_loss)
    target_q = td3_target(policy, data, gamma, noise)
    current_q = policy.critic(data.observations, data.actions)
    loss = sum(CRITIC_LOSSES[critic_loss](q, target_q) for q in current_q)
    assert isinstance(loss, th.Tensor)
    clear_grads(policy.critic.optimizer)
    loss.backward()
    adam_step(policy.critic.optimizer)
    actor_loss_value = None
    if update_actor:
        # the critic's weight gradients of the actor's loss, which SB3's TD3 computes here and then
        # discards (the critic's optimiser zeroes them), are not computed
        with critic_weights_frozen(policy):
            actor_loss = -policy.critic.q1_forward(data.observations, policy.actor(data.observations)).mean()
            clear_grads(policy.actor.optimizer)
            actor_loss.backward()
        adam_step(policy.actor.optimizer)
        polyak_update(policy.critic.parameters(), policy.critic_target.parameters(), tau)
        polyak_update(policy.actor.parameters(), policy.actor_target.parameters(), tau)
        actor_loss_value = actor_loss.item()
    return loss.item(), actor_loss_value


class TD3Learner:
    """
    One level's TD3: its policy's update, learning-rate schedules, critic weight decay and
    exploration noise.

    :param policy: the level's SB3 ``TD3Policy`` (its actor ends in a tanh: actions in [-1, 1])
    :param half_range: the half-range of the level's actions in its own units (env action units,
        or goal units), one value per action dim
    :param target_policy_noise: std of the target policy smoothing noise, in the level's units, per dim
    :param target_noise_clip: its clip, in the level's units, per dim
    :param exploration_noise: std of the Gaussian exploration noise, in the level's units, per dim
    :param learning_rate: the critic's learning-rate schedule
    :param actor_learning_rate: the actor's learning-rate schedule
    :param tau: the soft update coefficient of the target networks
    :param critic_loss: ``"huber"`` (the release, delta 1) or ``"mse"``
    :param critic_weight_decay: L2 weight decay of the critic's optimiser (the actor has none)
    """

    def __init__(
        self,
        policy: TD3Policy,
        half_range: np.ndarray,
        target_policy_noise: np.ndarray,
        target_noise_clip: np.ndarray,
        exploration_noise: np.ndarray,
        learning_rate: Schedule,
        actor_learning_rate: Schedule,
        tau: float,
        critic_loss: str = "huber",
        critic_weight_decay: float = 0.0,
    ) -> None:
        if critic_loss not in CRITIC_LOSSES:
            raise ValueError(f"Unknown critic_loss={critic_loss!r}; allowed values are {list(CRITIC_LOSSES)}")
        self.policy = policy
        self.half_range = np.asarray(half_range, dtype=np.float32)
        device = policy.device
        #: the target policy smoothing noise's std and clip, in the actor's [-1, 1] units
        self.target_noise = (
            th.as_tensor(np.asarray(target_policy_noise, dtype=np.float32) / self.half_range, device=device),
            th.as_tensor(np.asarray(target_noise_clip, dtype=np.float32) / self.half_range, device=device),
        )
        #: the exploration noise's std, in the actor's [-1, 1] units
        self.exploration_std = np.asarray(exploration_noise, dtype=np.float32) / self.half_range
        self.tau = tau
        self.critic_loss = critic_loss
        self.schedules = [(policy.critic.optimizer, learning_rate), (policy.actor.optimizer, actor_learning_rate)]
        for group in policy.critic.optimizer.param_groups:
            group["weight_decay"] = float(critic_weight_decay)
        self.apply_learning_rates(1.0)

    def apply_learning_rates(self, progress_remaining: float) -> None:
        """Set both optimisers' learning rates from their schedules (SB3's ``progress_remaining``: 1 to 0)."""
        for optimizer, schedule in self.schedules:
            for group in optimizer.param_groups:
                group["lr"] = schedule(progress_remaining)

    def explore(self, scaled_actions: np.ndarray) -> np.ndarray:
        """Actions in [-1, 1] with the Gaussian exploration noise added (numpy's global generator), clipped."""
        noise = np.random.normal(size=scaled_actions.shape) * self.exploration_std
        return np.clip(scaled_actions + noise, -1.0, 1.0)

    def update(
        self, data: ReplayBufferSamples, gamma: float, update_actor: bool, generator: th.Generator | None = None
    ) -> tuple[float, float | None]:
        """
        One TD3 update of the level's policy (:func:`td3_update`).

        :param data: a minibatch (actions scaled to [-1, 1])
        :param gamma: the level's discount
        :param update_actor: also update the actor and the target networks
        :param generator: random generator of the target policy noise (default: torch's global one)
        :return: critic loss, actor loss (None if not updated)
        """
        return td3_update(self.policy, data, gamma, self.target_noise, update_actor, self.tau, self.critic_loss, generator)
