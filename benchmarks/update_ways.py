"""
The low-level TD3 update against the time of its matmuls alone, and the ways to a faster update
that keep its arithmetic: both critics as one batched network (``sb3_hiro``'s update) and
``torch.compile``.

The update's share of the core's fp32 matmul rate (the throughput section's target is 70 %) is
bounded by the share its matmuls reach on their own: this script records every matmul of one
update cycle (``policy_delay`` updates, the actor in the last), replays each alone with the same
shapes and strides, and prints the rate of the matmuls alone beside the rate of the whole update.
Then it times, interleaved on the same sampled batches:

- ``sb3_hiro``'s update (``td3_learner.td3_update``), SB3's twin critics run one after the other,
  its gradients computed by hand with autograd's ops where the networks are SB3's default MLPs;
- the same update through autograd (``loss.backward()``, ``td3_update(..., autograd=True)``);
- the same update with ``torch.optim``'s ``Adam.step`` and ``zero_grad`` in place of
  ``td3_learner.adam_step`` and ``clear_grads`` (the same kernel, through ``torch.optim``'s Python);
- the same update with the twin critics' hidden layers as one ``baddbmm`` per layer for both
  critics (:func:`batched_twin_forward`), on their weights laid side by side in memory so that the
  stacked weights are a view, not a copy, and the parameters stay SB3's (the same state dict and
  optimiser state). Its values and gradients are checked equal to SB3's bit for bit on the batches.
  The update runs through autograd then (the critic's forward is replaced);
- the autograd update with its two losses compiled by ``torch.compile`` (the critic's, with the
  target computation, and the actor's), the optimisers and target updates unchanged;
- the autograd update on two threads (:func:`td3_update_two_threads`): the target computation,
  the second critic's loss and backward, and the critic's target update on a worker thread beside
  the main thread's work; the same operations on the same tensors, so the same result bit for bit
  (checked on the batches).

Usage::

    python benchmarks/update_ways.py --env AntMaze-v0 --updates 300 --repeats 3 --out results/update_ways

It writes ``update_ways.csv`` there (one row per way and repeat, milliseconds per update) and
prints the table.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn
from torch.nn import functional as F
from torch.utils._python_dispatch import TorchDispatchMode

import sb3_hiro  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO, td3_learner
from sb3_hiro.td3_learner import CRITIC_LOSSES, adam_step, clear_grads, critic_weights_frozen, polyak_update

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from throughput import git_commit, matmul_peak_gflops

MATMULS = {th.ops.aten.mm.default, th.ops.aten.addmm.default, th.ops.aten.bmm.default, th.ops.aten.baddbmm.default}


class MatmulRecorder(TorchDispatchMode):
    """Records the op, shapes and strides of every matmul run inside it."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[Any, list[tuple[tuple[int, ...], tuple[int, ...]]]]] = []

    def __torch_dispatch__(self, func: Any, types: Any, args: tuple = (), kwargs: dict | None = None) -> Any:
        if func in MATMULS:
            self.calls.append((func, [(tuple(a.shape), tuple(a.stride())) for a in args if isinstance(a, th.Tensor)]))
        return func(*args, **(kwargs or {}))


def matmul_flops(func: Any, shapes: list[tuple[tuple[int, ...], tuple[int, ...]]]) -> int:
    """2 m k n (times the batch for bmm) of one recorded matmul."""
    a, b = shapes[-2][0], shapes[-1][0]
    batch = a[0] if len(a) == 3 else 1
    return 2 * batch * a[-2] * a[-1] * b[-1]


def replay_matmuls(calls: list, repeats: int) -> float:
    """Seconds of the recorded matmuls run alone, each ``repeats`` times on fresh tensors of its shapes and strides."""
    total = 0.0
    for func, shapes in calls:
        tensors = [
            th.randn(1 + sum((n - 1) * st for n, st in zip(shape, stride, strict=True))).as_strided(shape, stride)
            for shape, stride in shapes
        ]
        func(*tensors)
        start = time.perf_counter()
        for _ in range(repeats):
            func(*tensors)
        total += (time.perf_counter() - start) / repeats
    return total


class _Stacked(th.autograd.Function):
    """Tensors that lie side by side in memory as one stacked view, without a copy; each one's gradient is its slice."""

    @staticmethod
    def forward(ctx: Any, *tensors: th.Tensor) -> th.Tensor:  # type: ignore[override]
        first = tensors[0]
        return first.as_strided((len(tensors), *first.shape), (first.numel(), *first.stride()), first.storage_offset())

    @staticmethod
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor, ...]:  # type: ignore[override]
        return grad.unbind(0)


def batched_twin_forward(critic: Any) -> Callable[[th.Tensor, th.Tensor], tuple[th.Tensor, ...]]:
    """
    A ``forward`` for an SB3 ``ContinuousCritic`` of MLPs (``Linear`` and ``ReLU`` layers): each
    layer's weights and biases of its networks are moved side by side into one buffer (the same
    parameters, only their storage moves), and the hidden layers run as one ``baddbmm`` for all
    networks on a view of it; the output layers stay one ``linear`` each.
    """
    nets = list(critic.q_networks)
    linears = [[m for m in net if isinstance(m, nn.Linear)] for net in nets]
    with th.no_grad():
        for i in range(len(linears[0])):
            for name in ("weight", "bias"):
                params = [getattr(layers[i], name) for layers in linears]
                buffer = th.stack([param.detach() for param in params])
                for k, param in enumerate(params):
                    param.data = buffer[k]

    def forward(obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        with th.set_grad_enabled(not critic.share_features_extractor):  # as ContinuousCritic.forward
            features = critic.extract_features(obs, critic.features_extractor)
        x = th.cat([features, actions], dim=1)
        hidden = x.expand(len(nets), *x.shape)
        for i in range(len(linears[0]) - 1):
            weight = _Stacked.apply(*[layers[i].weight for layers in linears])
            bias = _Stacked.apply(*[layers[i].bias for layers in linears])
            hidden = th.relu(th.baddbmm(bias.unsqueeze(1), hidden, weight.transpose(1, 2)))
        return tuple(F.linear(hidden[k], layers[-1].weight, layers[-1].bias) for k, layers in enumerate(linears))

    return forward


def same_as_sb3s(
    critic: Any, forward: Callable, batches: list[ReplayBufferSamples], loss: Callable, exact: bool = True
) -> bool:
    """Whether ``forward`` gives the critic's own values and weight gradients, bit for bit, on the batches.

    :param exact: bit for bit (as on the Intel AVX-512 VM); ``False``: equal to float32 rounding (``torch.allclose``
        with rtol 1e-5, atol 1e-6), for CPUs whose batched and separate matmul kernels round differently
    """
    same = th.equal if exact else lambda a, b: th.allclose(a, b, rtol=1e-5, atol=1e-6)
    for data in batches:
        grads = []
        for fn in (critic.forward, forward):
            critic.zero_grad(set_to_none=True)
            values = fn(data.observations, data.actions)
            sum(loss(q, data.rewards) for q in values).backward()
            grads.append((values, [param.grad.clone() for param in critic.parameters()]))
        critic.zero_grad(set_to_none=True)
        (values_a, grads_a), (values_b, grads_b) = grads
        if not all(same(a, b) for a, b in zip([*values_a, *grads_a], [*values_b, *grads_b], strict=True)):
            return False
    return True


def td3_update_two_threads(
    pool: ThreadPoolExecutor,
    policy: Any,
    data: ReplayBufferSamples,
    gamma: float,
    target_noise: tuple[th.Tensor, th.Tensor],
    update_actor: bool,
    tau: float,
    critic_loss: str = "huber",
) -> tuple[float, float | None]:
    """
    ``td3_learner.td3_update`` with work that does not depend on the main thread's moved to
    ``pool``'s worker: the target computation (beside the critic's input), the loss and backward of
    every critic but the first (beside the first's) and the critic's target update (beside the
    actor's step). The same operations on the same tensors, one thread each: the same result, bit
    for bit. The target noise comes from torch's global generator, as in ``td3_update``.
    """
    critic = policy.critic

    target_job = pool.submit(td3_learner.td3_target, policy, data, gamma, target_noise)
    with th.set_grad_enabled(not critic.share_features_extractor):  # as ContinuousCritic.forward
        features = critic.extract_features(data.observations, critic.features_extractor)
    critic_input = th.cat([features, data.actions], dim=1)
    loss_fn = CRITIC_LOSSES[critic_loss]
    clear_grads(critic.optimizer)
    target_q = target_job.result()

    def critic_loss_and_backward(q_net: nn.Module) -> th.Tensor:
        loss = loss_fn(q_net(critic_input), target_q)
        loss.backward()
        return loss

    others = [pool.submit(critic_loss_and_backward, q_net) for q_net in critic.q_networks[1:]]
    losses = [critic_loss_and_backward(critic.q_networks[0])] + [job.result() for job in others]
    loss = sum(losses)
    assert isinstance(loss, th.Tensor)
    adam_step(critic.optimizer)
    actor_loss_value = None
    if update_actor:
        critic_targets = pool.submit(polyak_update, critic.parameters(), policy.critic_target.parameters(), tau)
        with critic_weights_frozen(policy):
            actor_loss = -critic.q1_forward(data.observations, policy.actor(data.observations)).mean()
            clear_grads(policy.actor.optimizer)
            actor_loss.backward()
        adam_step(policy.actor.optimizer)
        critic_targets.result()
        polyak_update(policy.actor.parameters(), policy.actor_target.parameters(), tau)
        actor_loss_value = actor_loss.item()
    return loss.item(), actor_loss_value


def same_update(policy: Any, update: Callable, other: Callable, batches: list[ReplayBufferSamples], delay: int) -> bool:
    """
    Whether two update functions (``(policy, data, update_actor)``) return the same losses and leave
    copies of ``policy`` and of its optimisers' states equal, bit for bit.
    """
    import copy

    copies = [copy.deepcopy(policy) for _ in range(2)]
    results = []
    for fn, policy_copy in zip((update, other), copies, strict=True):
        th.manual_seed(1)
        results.append([fn(policy_copy, batches[i % len(batches)], (i + 1) % delay == 0) for i in range(2 * delay + 1)])
    first, second = copies
    states = [
        (a, b)
        for optimizer_a, optimizer_b in (
            (first.critic.optimizer, second.critic.optimizer),
            (first.actor.optimizer, second.actor.optimizer),
        )
        for state_a, state_b in zip(optimizer_a.state.values(), optimizer_b.state.values(), strict=True)
        for a, b in zip(state_a.values(), state_b.values(), strict=True)
    ]
    tensors = [*zip(first.state_dict().values(), second.state_dict().values(), strict=True), *states]
    return results[0] == results[1] and all(th.equal(a, b) for a, b in tensors)


def td3_update_compiled(
    policy: Any, gamma: float, target_noise: tuple[th.Tensor, th.Tensor], tau: float, critic_loss: str
) -> Callable[[ReplayBufferSamples, bool, th.Generator | None], float]:
    """``td3_update`` with its two losses compiled by ``torch.compile`` (the rest as in ``td3_update``)."""
    std, clip = target_noise
    loss_fn = CRITIC_LOSSES[critic_loss]

    def critic_loss_of(
        obs: th.Tensor, actions: th.Tensor, next_obs: th.Tensor, rewards: th.Tensor, dones: th.Tensor, noise: th.Tensor
    ) -> th.Tensor:
        with th.no_grad():
            noise = th.maximum(th.minimum(noise * std, clip), -clip)
            next_actions = (policy.actor_target(next_obs) + noise).clamp(-1, 1)
            next_q, _ = th.min(th.cat(policy.critic_target(next_obs, next_actions), dim=1), dim=1, keepdim=True)
            target_q = rewards + (1 - dones) * gamma * next_q
        current_q = policy.critic(obs, actions)
        return loss_fn(current_q[0], target_q) + loss_fn(current_q[1], target_q)

    def actor_loss_of(obs: th.Tensor) -> th.Tensor:
        return -policy.critic.q1_forward(obs, policy.actor(obs)).mean()

    critic_loss_compiled = th.compile(critic_loss_of, dynamic=False)
    actor_loss_compiled = th.compile(actor_loss_of, dynamic=False)

    def update(data: ReplayBufferSamples, update_actor: bool, generator: th.Generator | None = None) -> float:
        noise = th.randn(data.actions.shape, generator=generator, device=data.actions.device)
        loss = critic_loss_compiled(data.observations, data.actions, data.next_observations, data.rewards, data.dones, noise)
        policy.critic.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        policy.critic.optimizer.step()
        if update_actor:
            with critic_weights_frozen(policy):
                actor_loss = actor_loss_compiled(data.observations)
                policy.actor.optimizer.zero_grad(set_to_none=True)
                actor_loss.backward()
            policy.actor.optimizer.step()
            polyak_update(policy.critic.parameters(), policy.critic_target.parameters(), tau)
            polyak_update(policy.actor.parameters(), policy.actor_target.parameters(), tau)
            actor_loss.item()
        return loss.item()

    return update


#: the layers whose matmuls the bfloat16 way runs in bfloat16: both sides at least this wide
WIDE = 128


def _low(weight: th.Tensor, bfloat16: bool) -> bool:
    """Whether a layer of this weight runs its matmuls on bfloat16 copies (``bfloat16`` asked, both sides wide)."""
    return bfloat16 and min(weight.shape) >= WIDE


def _pure_forward(
    params: list[th.Tensor], activations: tuple, x: th.Tensor, bfloat16: bool = False
) -> tuple[list[th.Tensor], th.Tensor]:
    """
    An MLP's forward pass on its weights and biases as tensors (``[w0, b0, w1, b1, ...]``), each
    layer's input kept; with ``bfloat16``, each wide layer's matmul on bfloat16 copies (a float32 result).
    """
    inputs = []
    for k, activation in enumerate(activations):
        inputs.append(x)
        weight, bias = params[2 * k], params[2 * k + 1]
        if _low(weight, bfloat16):
            x = th.mm(x.to(th.bfloat16), weight.to(th.bfloat16).t()).float().add_(bias)
        else:
            x = F.linear(x, weight, bias)
        if activation == "relu":
            x = th.relu(x)
        elif activation == "tanh":
            x = th.tanh(x)
    return inputs, x


def _pure_backward(
    params: list[th.Tensor],
    activations: tuple,
    inputs: list[th.Tensor],
    output: th.Tensor,
    grad: th.Tensor,
    weight_grads: bool = True,
    input_grad: bool = False,
    bfloat16: bool = False,
) -> tuple[list[th.Tensor], th.Tensor | None]:
    """
    The backward pass of :func:`_pure_forward`: the weights' and biases' gradients, and the input's
    if asked; with ``bfloat16``, each wide layer's two matmuls (``g^T x``, ``g W``) on bfloat16 copies.
    """
    grads: list[th.Tensor] = []
    for k in reversed(range(len(activations))):
        result = output if k == len(activations) - 1 else inputs[k + 1]
        if activations[k] == "relu":
            grad = th.ops.aten.threshold_backward(grad, result, 0)
        elif activations[k] == "tanh":
            grad = th.ops.aten.tanh_backward(grad, result)
        weight, x = params[2 * k], inputs[k]
        low = _low(weight, bfloat16)
        g = grad.to(th.bfloat16) if low else grad
        next_grad = None
        if k > 0 or input_grad:
            next_grad = th.mm(g, weight.to(th.bfloat16)).float() if low else grad.mm(weight)
        if weight_grads:
            weight_grad = th.mm(g.t(), x.to(th.bfloat16)).float() if low else grad.t().mm(x)
            grads = [weight_grad, grad.sum(0), *grads]
        if next_grad is not None:
            grad = next_grad
    return grads, (grad if input_grad else None)


def _layer_params(layers: td3_learner.MLPLayers) -> list[th.Tensor]:
    return [param for linear in layers.linears for param in (linear.weight, linear.bias)]


def bf16_mlp_forward(layers: td3_learner.MLPLayers, x: th.Tensor) -> tuple[list[th.Tensor], th.Tensor]:
    """``td3_learner.mlp_forward`` with each wide layer's matmul on bfloat16 copies of its operands (a float32 result)."""
    return _pure_forward(_layer_params(layers), tuple(layers.activations), x, bfloat16=True)


def bf16_mlp_backward(
    layers: td3_learner.MLPLayers,
    inputs: list[th.Tensor],
    output: th.Tensor,
    grad: th.Tensor,
    weight_grads: bool = True,
    input_grad: bool = False,
) -> th.Tensor | None:
    """``td3_learner.mlp_backward`` with each wide layer's two matmuls (``g^T x``, ``g W``) on bfloat16 copies."""
    params = _layer_params(layers)
    grads, result = _pure_backward(
        params, tuple(layers.activations), inputs, output, grad, weight_grads, input_grad, bfloat16=True
    )
    if weight_grads:
        for param, param_grad in zip(params, grads, strict=True):
            param.grad = param_grad
    return result


def td3_update_by_hand_compiled(
    policy: Any,
    gamma: float,
    target_noise: tuple[th.Tensor, th.Tensor],
    tau: float,
    critic_loss: str,
    compile: bool = True,
) -> Callable[[ReplayBufferSamples, bool, th.Generator | None], float]:
    """
    ``td3_update``'s hand-written path as two pure functions of tensors, compiled by ``torch.compile``:
    the critics' step (the target, both losses, their gradients) and the actor's (its loss and
    gradients). The features, the noise, the Adam steps and the target updates stay eager. Inductor
    fuses the element-wise ops and reorders sums, so the result is close to, not equal to,
    ``td3_update``'s. ``compile=False`` runs the same functions eagerly (for a test).
    """
    networks = td3_learner.hand_written_networks(policy)
    if networks is None:
        raise ValueError("td3_update_by_hand_compiled needs SB3's default MLPs (td3_learner.hand_written_networks)")
    actor, critic, actor_target, critic_target = policy.actor, policy.critic, policy.actor_target, policy.critic_target
    actor_acts = tuple(networks.actor.activations)
    critic_acts = [tuple(layers.activations) for layers in networks.critics]
    per_critic = 2 * len(networks.critics[0].linears)
    n_critics = len(networks.critics)
    std, clip = target_noise
    loss_fn, loss_backward = CRITIC_LOSSES[critic_loss], td3_learner.CRITIC_LOSS_BACKWARDS[critic_loss]

    def critic_step(
        features: th.Tensor,
        actions: th.Tensor,
        next_actor_features: th.Tensor,
        next_critic_features: th.Tensor,
        rewards: th.Tensor,
        dones: th.Tensor,
        noise: th.Tensor,
        actor_target_params: list[th.Tensor],
        critic_target_params: list[th.Tensor],
        critic_params: list[th.Tensor],
    ) -> tuple[th.Tensor, list[th.Tensor]]:
        noise = th.maximum(th.minimum(noise * std, clip), -clip)
        next_actions = (_pure_forward(actor_target_params, actor_acts, next_actor_features)[1] + noise).clamp(-1, 1)
        next_input = th.cat([next_critic_features, next_actions], dim=1)
        next_q = th.cat(
            [
                _pure_forward(critic_target_params[i * per_critic : (i + 1) * per_critic], critic_acts[i], next_input)[1]
                for i in range(n_critics)
            ],
            dim=1,
        )
        target_q = rewards + (1 - dones) * gamma * th.min(next_q, dim=1, keepdim=True)[0]
        x = th.cat([features, actions], dim=1)
        runs = [
            _pure_forward(critic_params[i * per_critic : (i + 1) * per_critic], critic_acts[i], x) for i in range(n_critics)
        ]
        loss = sum(loss_fn(values, target_q) for _, values in runs)
        one = th.ones_like(loss)
        grads: list[th.Tensor] = []
        for i, (inputs, values) in enumerate(runs):
            params = critic_params[i * per_critic : (i + 1) * per_critic]
            grads += _pure_backward(params, critic_acts[i], inputs, values, loss_backward(one, values, target_q))[0]
        return loss, grads

    def actor_step(
        actor_features: th.Tensor, critic_features: th.Tensor, actor_params: list[th.Tensor], critic_params: list[th.Tensor]
    ) -> tuple[th.Tensor, list[th.Tensor]]:
        actor_inputs, actions = _pure_forward(actor_params, actor_acts, actor_features)
        q_params = critic_params[:per_critic]
        q_inputs, q_values = _pure_forward(q_params, critic_acts[0], th.cat([critic_features, actions], dim=1))
        grad = th.full_like(q_values, -1.0 / q_values.numel())
        input_grad = _pure_backward(q_params, critic_acts[0], q_inputs, q_values, grad, weight_grads=False, input_grad=True)[1]
        assert input_grad is not None
        grads = _pure_backward(actor_params, actor_acts, actor_inputs, actions, input_grad[:, critic_features.shape[1] :])[0]
        return -q_values.mean(), grads

    critic_fn = th.compile(critic_step, dynamic=False) if compile else critic_step
    actor_fn = th.compile(actor_step, dynamic=False) if compile else actor_step
    actor_params, critic_params = networks.actor_parameters, networks.critic_parameters
    actor_target_params, critic_target_params = networks.actor_target_parameters, networks.critic_target_parameters

    def update(data: ReplayBufferSamples, update_actor: bool, generator: th.Generator | None = None) -> float:
        noise = th.randn(data.actions.shape, generator=generator, device=data.actions.device)
        with th.no_grad():
            loss, grads = critic_fn(
                critic.extract_features(data.observations, critic.features_extractor),
                data.actions,
                actor_target.extract_features(data.next_observations, actor_target.features_extractor),
                critic_target.extract_features(data.next_observations, critic_target.features_extractor),
                data.rewards,
                data.dones,
                noise,
                actor_target_params,
                critic_target_params,
                critic_params,
            )
            for param, grad in zip(critic_params, grads, strict=True):
                param.grad = grad
        adam_step(critic.optimizer)
        if update_actor:
            with th.no_grad():
                _, grads = actor_fn(
                    actor.extract_features(data.observations, actor.features_extractor),
                    critic.extract_features(data.observations, critic.features_extractor),
                    actor_params,
                    critic_params,
                )
                for param, grad in zip(actor_params, grads, strict=True):
                    param.grad = grad
            adam_step(actor.optimizer)
            polyak_update(critic_params, critic_target_params, tau)
            polyak_update(actor_params, actor_target_params, tau)
        return loss.item()

    return update


def largest_difference(
    policy: Any, update: Callable, other: Callable, batches: list[ReplayBufferSamples], delay: int
) -> float:
    """The largest difference of any parameter of two copies of ``policy`` after the same updates by ``update``, ``other``."""
    import copy

    copies = [copy.deepcopy(policy) for _ in range(2)]
    for fn, policy_copy in zip((update, other), copies, strict=True):
        th.manual_seed(1)
        for i in range(2 * delay + 1):
            fn(policy_copy, batches[i % len(batches)], (i + 1) % delay == 0)
    pairs = zip(copies[0].state_dict().values(), copies[1].state_dict().values(), strict=True)
    return max((a - b).abs().max().item() for a, b in pairs)


def ways_that_change_the_arithmetic(
    model: HIRO, batches: list[ReplayBufferSamples], sequential_update: Callable
) -> dict[str, Callable[[int], None]]:
    """
    The bfloat16 and compiled ways of the hand-written update for ``model``'s low level, each after
    a print of how far its parameters end from ``sequential_update``'s (``sb3_hiro``'s) on the batches.
    """
    policy, learner, delay = model.policy, model.low_learner, model.policy_delay

    def bf16_update(policy_: Any, data: ReplayBufferSamples, update_actor: bool) -> tuple[float, float | None]:
        plain = td3_learner.mlp_forward, td3_learner.mlp_backward
        td3_learner.mlp_forward, td3_learner.mlp_backward = bf16_mlp_forward, bf16_mlp_backward
        try:
            return sequential_update(policy_, data, update_actor)
        finally:
            td3_learner.mlp_forward, td3_learner.mlp_backward = plain

    difference = largest_difference(policy, sequential_update, bf16_update, batches, delay)
    print(f"bfloat16 matmuls of wide layers: parameters within {difference:.1e} of sb3_hiro's after {2 * delay + 1} updates")

    compiled: dict[Any, Callable] = {}

    def compiled_update(policy_: Any, data: ReplayBufferSamples, update_actor: bool) -> float:
        if policy_ not in compiled:
            compiled[policy_] = td3_update_by_hand_compiled(
                policy_, model.gamma, learner.target_noise, learner.tau, learner.critic_loss
            )
        return compiled[policy_](data, update_actor)

    start = time.perf_counter()
    difference = largest_difference(policy, sequential_update, compiled_update, batches, delay)
    print(
        f"the by-hand update compiled: parameters within {difference:.1e} of sb3_hiro's after {2 * delay + 1} updates; "
        f"{time.perf_counter() - start:.1f} s with compiling"
    )
    return {
        "update by hand, bfloat16 matmuls of wide layers": lambda i: bf16_update(
            policy, batches[i % len(batches)], (i + 1) % delay == 0
        ),
        "update by hand, torch.compile": lambda i: compiled_update(policy, batches[i % len(batches)], (i + 1) % delay == 0),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="AntMaze-v0", help="env ID")
    parser.add_argument("--warmup", type=int, default=1000, help="random env steps collected before the timings")
    parser.add_argument("--updates", type=int, default=300, help="updates per timed block")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved timed blocks of each way")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--out", default="results/update_ways", help="output folder")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    th.manual_seed(0)

    model = HIRO("MlpPolicy", args.env, learning_starts=args.warmup, seed=0, device="cpu")
    model.learn(args.warmup)  # random steps only: no update runs before learning_starts
    policy, learner = model.policy, model.low_learner
    batches = [model.replay_buffer.sample(model.batch_size) for _ in range(8)]
    delay = model.policy_delay

    def eager(i: int) -> None:
        learner.update(batches[i % len(batches)], model.gamma, update_actor=(i + 1) % delay == 0)

    recorder = MatmulRecorder()
    with recorder:
        for i in range(delay):
            eager(i)
    flops = sum(matmul_flops(func, shapes) for func, shapes in recorder.calls) / delay
    print(f"{len(recorder.calls)} matmuls per {delay} updates; {flops / 1e6:.0f} MFLOP per update")

    compiled_update = td3_update_compiled(policy, model.gamma, learner.target_noise, learner.tau, learner.critic_loss)
    start = time.perf_counter()
    for i in range(2 * delay):
        compiled_update(batches[i % len(batches)], (i + 1) % delay == 0)
    print(f"torch.compile: {time.perf_counter() - start:.1f} s to compile")

    def compiled(i: int) -> None:
        compiled_update(batches[i % len(batches)], (i + 1) % delay == 0)

    critics = (policy.critic, policy.critic_target)
    batched_forwards = [batched_twin_forward(critic) for critic in critics]
    same = same_as_sb3s(policy.critic, batched_forwards[0], batches, CRITIC_LOSSES[learner.critic_loss])
    print(f"the batched twin critics' values and gradients are SB3's, bit for bit: {same}")

    def batched(i: int) -> None:
        for critic, forward in zip(critics, batched_forwards, strict=True):
            critic.forward = forward  # the instance's own forward, for this update only
        try:
            eager(i)
        finally:
            for critic in critics:
                del critic.forward

    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="update_ways")
    pool.submit(th.set_num_threads, args.threads).result()

    def sequential_update(policy_: Any, data: ReplayBufferSamples, update_actor: bool) -> tuple[float, float | None]:
        return td3_learner.td3_update(
            policy_, data, model.gamma, learner.target_noise, update_actor, learner.tau, learner.critic_loss
        )

    def two_threads_update(policy_: Any, data: ReplayBufferSamples, update_actor: bool) -> tuple[float, float | None]:
        return td3_update_two_threads(
            pool, policy_, data, model.gamma, learner.target_noise, update_actor, learner.tau, learner.critic_loss
        )

    same = same_update(policy, sequential_update, two_threads_update, batches, delay)
    print(f"the update on two threads is sb3_hiro's, bit for bit: {same}")

    def two_threads(i: int) -> None:
        two_threads_update(policy, batches[i % len(batches)], (i + 1) % delay == 0)

    def through_autograd(i: int) -> None:
        data = batches[i % len(batches)]
        td3_learner.td3_update(
            policy,
            data,
            model.gamma,
            learner.target_noise,
            (i + 1) % delay == 0,
            learner.tau,
            learner.critic_loss,
            autograd=True,
        )

    def torch_optim(i: int) -> None:
        direct = td3_learner.adam_step, td3_learner.clear_grads
        td3_learner.adam_step = lambda optimizer: optimizer.step()
        td3_learner.clear_grads = lambda optimizer: optimizer.zero_grad(set_to_none=True)
        try:
            eager(i)
        finally:
            td3_learner.adam_step, td3_learner.clear_grads = direct

    ways: dict[str, Callable[[int], None]] = {
        "update (sb3_hiro)": eager,
        "update through autograd": through_autograd,
        "update, torch.optim's Adam step and zero_grad": torch_optim,
        "update, twin critics batched": batched,
        "update, torch.compile": compiled,
        "update, two threads": two_threads,
        **ways_that_change_the_arithmetic(model, batches, sequential_update),
    }

    rows = []
    for repeat in range(args.repeats):
        peak = matmul_peak_gflops()
        alone = replay_matmuls(recorder.calls, repeats=max(1, args.updates // 10)) / delay
        rows.append({"repeat": repeat, "way": "the update's matmuls alone", "ms": 1000 * alone, "peak_gflops": peak})
        for name, way in ways.items():
            for i in range(5):
                way(i)
            start = time.perf_counter()
            for i in range(args.updates):
                way(i)
            rows.append(
                {"repeat": repeat, "way": name, "ms": 1000 * (time.perf_counter() - start) / args.updates, "peak_gflops": peak}
            )

    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "update_ways.csv"), "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["commit", "env", "repeat", "way", "ms", "peak_gflops"])
        writer.writeheader()
        for row in rows:
            writer.writerow({"commit": git_commit(), "env": args.env, **row})

    print(f"\n{'way':52s} {'ms (mean of repeats)':>22s} {'GFLOP/s':>9s} {'of 1024^2 rate':>15s}")
    peak = sum(row["peak_gflops"] for row in rows if row["way"] == "the update's matmuls alone") / args.repeats
    for name in ["the update's matmuls alone", *ways]:
        ms = sum(row["ms"] for row in rows if row["way"] == name) / args.repeats
        rate = flops / (ms / 1000) / 1e9
        print(f"{name:52s} {ms:22.2f} {rate:9.1f} {100 * rate / peak:14.0f}%")
    print(f"1024^2 matmul rate: {peak:.1f} GFLOP/s")


if __name__ == "__main__":
    main()
