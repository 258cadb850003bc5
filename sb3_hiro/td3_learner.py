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

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule
from stable_baselines3.td3.policies import TD3Policy
from torch.nn import functional as F

#: the critic losses: the release's Huber (delta 1) and SB3's TD3 mean squared error
CRITIC_LOSSES: dict[str, Callable[[th.Tensor, th.Tensor], th.Tensor]] = {"huber": F.smooth_l1_loss, "mse": F.mse_loss}


def polyak_update(params: Iterable[th.Tensor], target_params: Iterable[th.Tensor], tau: float) -> None:
    """
    SB3's ``polyak_update`` (``target = (1 - tau) * target + tau * param``, in place) with each of its
    two steps done by one multi-tensor kernel over all the tensors: the same arithmetic, bit for
    bit, without a pair of small kernels per tensor.

    :param params: the parameters to move the targets towards
    :param target_params: the target parameters, updated in place
    :param tau: the soft update coefficient
    """
    params, target_params = list(params), list(target_params)
    if len(params) != len(target_params):
        raise ValueError(f"polyak_update got {len(params)} parameters but {len(target_params)} target parameters")
    with th.no_grad():
        th._foreach_mul_(target_params, 1 - tau)
        th._foreach_add_(target_params, params, alpha=tau)


def _fused_adam_direct(optimizer: th.optim.Optimizer) -> bool:
    """Whether :func:`adam_step` may call the optimiser's fused kernel itself: a plain fused Adam, one group, no hooks."""
    if type(optimizer) is not th.optim.Adam or len(optimizer.param_groups) != 1 or not hasattr(th, "_fused_adam_"):
        return False
    group = optimizer.param_groups[0]
    plain = dict.fromkeys(("amsgrad", "maximize", "capturable", "differentiable", "decoupled_weight_decay"), False)
    if not group.get("fused") or any(group.get(key, value) != value for key, value in plain.items()):
        return False
    if not all(isinstance(group[key], float | int) for key in ("lr", "eps", "weight_decay")):
        return False
    if not all(isinstance(beta, float | int) for beta in group["betas"]):
        return False
    from torch.optim.optimizer import _global_optimizer_post_hooks, _global_optimizer_pre_hooks

    hooks = (optimizer._optimizer_step_pre_hooks, optimizer._optimizer_step_post_hooks)
    return not any(hooks) and not _global_optimizer_pre_hooks and not _global_optimizer_post_hooks


def adam_step(optimizer: th.optim.Optimizer) -> None:
    """
    ``optimizer.step()``, for a fused Adam with one call of its kernel: ``torch.optim``'s step
    gathers the same lists of tensors and calls the same kernel (``torch._fused_adam_``) with the
    same arguments, bit for bit (tested), through about 0.2 ms of Python per step. Any other
    optimiser, a fused Adam with hooks, several groups or AMSGrad, and the first step of a
    parameter (which creates its state) go through ``optimizer.step()`` itself.

    :param optimizer: the optimiser of a level's actor or critic
    """
    if not _fused_adam_direct(optimizer):
        optimizer.step()
        return
    group = optimizer.param_groups[0]
    params = [param for param in group["params"] if param.grad is not None]
    states = [optimizer.state.get(param) for param in params]
    if not params or not all(states) or any(param.grad.is_sparse for param in params):
        optimizer.step()
        return
    first = params[0]
    if any(param.device != first.device or param.dtype != first.dtype for param in params):
        optimizer.step()
        return
    steps = [state["step"] for state in states]  # type: ignore[index]
    th._foreach_add_(steps, 1)
    beta1, beta2 = group["betas"]
    th._fused_adam_(
        params,
        [param.grad for param in params],
        [state["exp_avg"] for state in states],  # type: ignore[index]
        [state["exp_avg_sq"] for state in states],  # type: ignore[index]
        [],
        steps,
        amsgrad=False,
        lr=group["lr"],
        beta1=beta1,
        beta2=beta2,
        weight_decay=group["weight_decay"],
        eps=group["eps"],
        maximize=False,
        grad_scale=None,
        found_inf=None,
    )


def clear_grads(optimizer: th.optim.Optimizer) -> None:
    """``optimizer.zero_grad(set_to_none=True)`` without its profiling wrapper: every parameter's ``grad`` set to ``None``."""
    for group in optimizer.param_groups:
        for param in group["params"]:
            param.grad = None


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


def td3_update(
    policy: TD3Policy,
    data: ReplayBufferSamples,
    gamma: float,
    target_noise: tuple[th.Tensor, th.Tensor],
    update_actor: bool,
    tau: float,
    critic_loss: str = "huber",
    generator: th.Generator | None = None,
) -> tuple[float, float | None]:
    """
    One TD3 update of a policy: twin critics, clipped target policy smoothing, delayed actor and
    target updates.

    :param policy: the level's TD3 policy
    :param data: a minibatch (actions scaled to [-1, 1])
    :param gamma: the discount
    :param target_noise: std and clip of the target policy smoothing noise, per action dim, in [-1, 1] units
    :param update_actor: also update the actor and the target networks (every ``policy_delay`` critic updates)
    :param tau: the soft update coefficient of the target networks
    :param critic_loss: ``"huber"`` or ``"mse"``
    :param generator: random generator of the target policy noise (default: torch's global one)
    :return: critic loss, actor loss (None if not updated)
    """
    with th.no_grad():
        noise = th.randn(data.actions.shape, generator=generator, device=data.actions.device)
        std, clip = target_noise
        noise = th.maximum(th.minimum(noise * std, clip), -clip)
        next_actions = (policy.actor_target(data.next_observations) + noise).clamp(-1, 1)
        next_q = th.cat(policy.critic_target(data.next_observations, next_actions), dim=1)
        next_q, _ = th.min(next_q, dim=1, keepdim=True)
        target_q = data.rewards + (1 - data.dones) * gamma * next_q
    current_q = policy.critic(data.observations, data.actions)
    loss_fn = CRITIC_LOSSES[critic_loss]
    loss = sum(loss_fn(q, target_q) for q in current_q)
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
