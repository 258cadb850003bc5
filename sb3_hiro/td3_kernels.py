"""
The hand-written backward of the TD3 update, for SB3's default MLP networks, and the direct optimiser steps.

:func:`sb3_hiro.td3_learner.td3_update` is TD3's update on autograd. Where a policy's networks are
SB3's default ``create_mlp`` MLPs (:func:`hand_written_networks`), it runs :func:`td3_update_by_hand`
instead: the forward passes through the ops the modules run, and the gradients with the ops and
operands autograd's backward runs for them (:func:`mlp_backward`), without building autograd's graph:
the same update, bit for bit (``tests/test_td3_learner.py``). This module is the one that reads
torch's and SB3's internals (a module's ``_modules`` and ``_parameters``, the optimiser and module hook
registries, ``torch._fused_adam_``, ``torch._foreach_*``): each use is guarded, and anything it does
not recognise (a hook, another network, a forward set on an instance) sends the update back to
autograd's path.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Iterable
from typing import NamedTuple

import torch as th
from stable_baselines3.common.policies import BaseModel, ContinuousCritic
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.td3.policies import Actor, TD3Policy
from torch import nn
from torch.nn import functional as F

#: the critic losses: the release's Huber (delta 1) and SB3's TD3 mean squared error
CRITIC_LOSSES: dict[str, Callable[[th.Tensor, th.Tensor], th.Tensor]] = {"huber": F.smooth_l1_loss, "mse": F.mse_loss}

_MEAN = 1  # at::Reduction::Mean
#: each critic loss's gradient with respect to the values, the op autograd runs (``grad``: the loss's own gradient)
CRITIC_LOSS_BACKWARDS: dict[str, Callable[[th.Tensor, th.Tensor, th.Tensor], th.Tensor]] = {
    "huber": lambda grad, values, target: th.ops.aten.smooth_l1_loss_backward(grad, values, target, _MEAN, 1.0),
    "mse": lambda grad, values, target: th.ops.aten.mse_loss_backward(grad, values, target, _MEAN),
}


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
    same arguments, bit for bit (tested), through a layer of Python per step. Any other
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


class MLPLayers(NamedTuple):
    """An SB3 ``create_mlp`` network as its ``Linear`` layers and the activation after each (None, "relu" or "tanh")."""

    linears: list[nn.Linear]
    activations: list[str | None]


def mlp_layers(net: nn.Module, last: str | None) -> MLPLayers | None:
    """
    ``net``'s layers if it is an ``nn.Sequential`` of ``Linear`` layers with biases, a ``ReLU`` (not in
    place) after each but the last and ``last`` (None or ``"tanh"``) after the last: what SB3's
    ``create_mlp`` builds for TD3 with its default activation. None for any other network.
    """
    if type(net) is not nn.Sequential:
        return None
    linears: list[nn.Linear] = []
    activations: list[str | None] = []
    for module in net:
        if type(module) is nn.Linear and module.bias is not None:
            linears.append(module)
            activations.append(None)
        elif type(module) is nn.ReLU and not module.inplace and activations and activations[-1] is None:
            activations[-1] = "relu"
        elif type(module) is nn.Tanh and activations and activations[-1] is None:
            activations[-1] = "tanh"
        else:
            return None
    if not linears or any(act != "relu" for act in activations[:-1]) or activations[-1] != last:
        return None
    return MLPLayers(linears, activations)


def mlp_forward(layers: MLPLayers, x: th.Tensor) -> tuple[list[th.Tensor], th.Tensor]:
    """
    The network's output for ``x`` through the ops its modules run (``F.linear``, ``relu``, ``tanh``),
    with each layer's input kept for :func:`mlp_backward`. Run it under ``torch.no_grad()``.

    :return: the input of each layer, and the output
    """
    inputs = []
    for linear, activation in zip(layers.linears, layers.activations, strict=True):
        inputs.append(x)
        x = F.linear(x, linear.weight, linear.bias)
        if activation == "relu":
            x = th.relu(x)
        elif activation == "tanh":
            x = th.tanh(x)
    return inputs, x


def mlp_backward(
    layers: MLPLayers,
    inputs: list[th.Tensor],
    output: th.Tensor,
    grad: th.Tensor,
    weight_grads: bool = True,
    input_grad: bool = False,
) -> th.Tensor | None:
    """
    Back-propagate ``grad`` (the loss's gradient with respect to ``output``) through the network of
    :func:`mlp_forward` with the ops and operands torch's autograd runs for it, so every gradient is
    autograd's bit for bit (tested): ``threshold_backward`` and ``tanh_backward`` for the
    activations; for ``y = x W^T + b`` (``addmm``'s backward with SB3's layouts) ``dW = g^T x``,
    ``db = sum_rows(g)``, ``dx = g W``.

    :param weight_grads: set each layer's ``weight.grad`` and ``bias.grad`` (their former values are replaced)
    :param input_grad: return the gradient with respect to the network's input
    :return: that gradient, or None
    """
    n_layers = len(layers.linears)
    for i in reversed(range(n_layers)):
        linear, activation = layers.linears[i], layers.activations[i]
        result = output if i == n_layers - 1 else inputs[i + 1]
        if activation == "relu":
            grad = th.ops.aten.threshold_backward(grad, result, 0)
        elif activation == "tanh":
            grad = th.ops.aten.tanh_backward(grad, result)
        x = inputs[i]
        next_grad = None
        if i > 0 or input_grad:
            # autograd's mm_mat1_backward: a column-major input gets its gradient in column-major order
            column_major = x.dim() == 2 and x.stride(0) == 1 and x.stride(1) == x.size(0)
            next_grad = linear.weight.t().mm(grad.t()).t() if column_major else grad.mm(linear.weight)
        if weight_grads:
            linear.weight.grad = grad.t().mm(x)
            linear.bias.grad = grad.sum([0], keepdim=True).view(linear.bias.shape)
        if next_grad is not None:
            grad = next_grad
    return grad if input_grad else None


class _Networks(NamedTuple):
    """The layers of a TD3 policy's four networks, for :func:`td3_update`'s hand-written backward."""

    actor: MLPLayers
    actor_target: MLPLayers
    critics: list[MLPLayers]
    critic_targets: list[MLPLayers]
    #: each network's weights and biases, layer by layer (read from the layers at each update)
    actor_parameters: list[th.Tensor]
    critic_parameters: list[th.Tensor]
    actor_target_parameters: list[th.Tensor]
    critic_target_parameters: list[th.Tensor]


def _layer_parameters(*networks: MLPLayers) -> list[th.Tensor]:
    # a layer's ``_parameters`` (what ``linear.weight`` reads, without ``Module.__getattr__``'s lookup)
    return [linear._parameters[name] for layers in networks for linear in layers.linears for name in ("weight", "bias")]  # type: ignore[misc]


#: per policy: the modules its networks were read from, and the networks (None: not by hand)
_NETWORKS_LOCK = threading.Lock()
_NETWORKS: weakref.WeakKeyDictionary[TD3Policy, tuple[tuple[nn.Module, ...], _Networks | None]] = weakref.WeakKeyDictionary()


def _policy_modules(policy: TD3Policy) -> list[nn.Module]:
    """Every module of the policy's four networks, depth first (``Module.modules()``'s, by a cheaper walk)."""
    modules: list[nn.Module] = []
    stack: list[nn.Module] = [policy.critic_target, policy.actor_target, policy.critic, policy.actor]
    while stack:
        module = stack.pop()
        modules.append(module)
        stack.extend(child for child in reversed(module._modules.values()) if child is not None)
    return modules


def _read_networks(policy: TD3Policy) -> _Networks | None:
    actor, critic, actor_target, critic_target = policy.actor, policy.critic, policy.actor_target, policy.critic_target
    # SB3's own forward passes, which the hand-written path runs the ops of
    for module in (actor, actor_target):
        if type(module).forward is not Actor.forward or type(module).extract_features is not BaseModel.extract_features:
            return None
    for module in (critic, critic_target):
        methods = ("forward", "q1_forward", "extract_features")
        if any(getattr(type(module), name) is not getattr(ContinuousCritic, name) for name in methods):
            return None
    if critic.share_features_extractor or len(critic.q_networks) != len(critic_target.q_networks):
        return None
    extractors = [
        actor.features_extractor,
        critic.features_extractor,
        actor_target.features_extractor,
        critic_target.features_extractor,
    ]
    if any(next(extractor.parameters(), None) is not None for extractor in extractors):
        return None  # an extractor with weights learns through autograd
    actor_layers, actor_target_layers = mlp_layers(actor.mu, "tanh"), mlp_layers(actor_target.mu, "tanh")
    critics = [mlp_layers(net, None) for net in critic.q_networks]
    critic_targets = [mlp_layers(net, None) for net in critic_target.q_networks]
    if actor_layers is None or actor_target_layers is None or None in critics or None in critic_targets:
        return None
    roots = (actor, critic, actor_target, critic_target)
    parameters = [param for root in roots for param in root.parameters()]
    layer_parameters = {id(param) for param in _layer_parameters(actor_layers, actor_target_layers, *critics, *critic_targets)}  # type: ignore[arg-type]
    if len(parameters) != len(layer_parameters) or any(id(param) not in layer_parameters for param in parameters):
        return None  # weights outside the networks' layers
    return _Networks(actor_layers, actor_target_layers, critics, critic_targets, [], [], [], [])  # type: ignore[arg-type]


def hand_written_networks(policy: TD3Policy) -> _Networks | None:
    """
    The layers of ``policy``'s networks if :func:`td3_update` may back-propagate by hand through
    them: SB3's ``Actor`` and ``ContinuousCritic`` with their own forward passes, ``create_mlp``
    networks with ReLU (the actor's ending in tanh), features extractors without weights (SB3's
    flatten extractors) not shared between actor and critic, and nothing that autograd's path would
    run and this one would not: no module or parameter hooks, no forward set on an instance, every
    weight trainable and contiguous, anomaly detection off. None otherwise (the update then goes
    through autograd). The policy's modules are walked at every call, so one replaced inside a
    network since the last update is seen.
    """
    modules = _policy_modules(policy)  # read again at each update: any module replaced since is seen
    cached = _NETWORKS.get(policy)
    if cached is None or len(cached[0]) != len(modules) or any(a is not b for a, b in zip(cached[0], modules, strict=False)):
        cached = (tuple(modules), _read_networks(policy))
        with _NETWORKS_LOCK:  # both levels update, each on its own thread
            _NETWORKS[policy] = cached
    networks = cached[1]
    if networks is None or th.is_anomaly_enabled() or _global_module_hooks():
        return None
    for module in modules:
        if module._forward_hooks or module._forward_pre_hooks or module._backward_hooks or module._backward_pre_hooks:
            return None
        if "forward" in module.__dict__ or "q1_forward" in module.__dict__:  # a forward set on the instance
            return None
    networks = networks._replace(
        actor_parameters=_layer_parameters(networks.actor),
        critic_parameters=_layer_parameters(*networks.critics),
        actor_target_parameters=_layer_parameters(networks.actor_target),
        critic_target_parameters=_layer_parameters(*networks.critic_targets),
    )
    for param in (*networks.actor_parameters, *networks.critic_parameters):
        if not param.requires_grad or param._backward_hooks or getattr(param, "_post_accumulate_grad_hooks", None):
            return None
        if not param.is_contiguous():  # autograd's weight gradient takes another order for other layouts
            return None
    return networks


def _global_module_hooks() -> bool:
    from torch.nn.modules import module

    names = ("_global_forward_hooks", "_global_forward_pre_hooks", "_global_backward_hooks", "_global_backward_pre_hooks")
    return any(getattr(module, name, None) for name in names)


def actor_loss_by_hand(policy: TD3Policy, networks: _Networks, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
    """
    The actor's loss ``-mean(Q1(s, mu(s)))`` and its gradient, set as the actor's weights' ``grad``
    (back-propagated through the critic to its input actions only, with :func:`mlp_backward`).

    :param networks: the policy's :func:`hand_written_networks`
    :param observations: a batch of observations
    :return: the loss
    """
    actor, critic = policy.actor, policy.critic
    with th.no_grad():
        actor_inputs, actions = mlp_forward(networks.actor, actor.extract_features(observations, actor.features_extractor))
        features = critic.extract_features(observations, critic.features_extractor)
        q_inputs, q_values = mlp_forward(networks.critics[0], th.cat([features, actions], dim=1))
        actor_loss = -q_values.mean()
        # the gradient of -mean(Q1) as autograd's: backward() starts from 1, negates, spreads the mean
        grad = th.ones_like(actor_loss).neg().expand(q_values.shape) / q_values.numel()
        input_grad = mlp_backward(networks.critics[0], q_inputs, q_values, grad, weight_grads=False, input_grad=True)
        assert input_grad is not None
        clear_grads(actor.optimizer)
        mlp_backward(networks.actor, actor_inputs, actions, input_grad.narrow(1, features.shape[1], actions.shape[1]))
    return actor_loss


def td3_update_by_hand(
    policy: TD3Policy,
    networks: _Networks,
    data: ReplayBufferSamples,
    gamma: float,
    noise: th.Tensor,
    update_actor: bool,
    tau: float,
    critic_loss: str,
) -> tuple[float, float | None]:
    """
    :func:`sb3_hiro.td3_learner.td3_update` with the backward passes written out (:func:`mlp_backward`):
    autograd's ops, no graph.

    :param networks: the policy's :func:`hand_written_networks`
    :param noise: the target policy smoothing noise, drawn and clipped, in [-1, 1] units, shape of the actions
    :return: critic loss, actor loss (None if not updated)
    """
    critic, actor = policy.critic, policy.actor
    with th.no_grad():
        # the target: clipped double Q with target policy smoothing
        next_features = policy.actor_target.extract_features(data.next_observations, policy.actor_target.features_extractor)
        next_actions = (mlp_forward(networks.actor_target, next_features)[1] + noise).clamp(-1, 1)
        critic_target = policy.critic_target
        next_input = th.cat(
            [critic_target.extract_features(data.next_observations, critic_target.features_extractor), next_actions], dim=1
        )
        next_q = th.cat([mlp_forward(layers, next_input)[1] for layers in networks.critic_targets], dim=1)
        next_q, _ = th.min(next_q, dim=1, keepdim=True)
        target_q = data.rewards + (1 - data.dones) * gamma * next_q
        # the critics' loss and its gradients
        critic_input = th.cat([critic.extract_features(data.observations, critic.features_extractor), data.actions], dim=1)
        runs = [mlp_forward(layers, critic_input) for layers in networks.critics]
        loss_fn, loss_backward = CRITIC_LOSSES[critic_loss], CRITIC_LOSS_BACKWARDS[critic_loss]
        loss = sum(loss_fn(values, target_q) for _, values in runs)
        assert isinstance(loss, th.Tensor)
        one = th.ones_like(loss)  # what backward() starts from
        clear_grads(critic.optimizer)
        for layers, (inputs, values) in zip(networks.critics, runs, strict=True):
            mlp_backward(layers, inputs, values, loss_backward(one, values, target_q))
    adam_step(critic.optimizer)
    actor_loss_value = None
    if update_actor:
        actor_loss = actor_loss_by_hand(policy, networks, data.observations)
        adam_step(actor.optimizer)
        polyak_update(networks.critic_parameters, networks.critic_target_parameters, tau)
        polyak_update(networks.actor_parameters, networks.actor_target_parameters, tau)
        actor_loss_value = actor_loss.item()
    return loss.item(), actor_loss_value
