"""
The per-level TD3 learner: its update is SB3's TD3 update, bit for bit, with the actor step's unused
critic gradients skipped, and by hand (no autograd graph) where the networks are SB3's default MLPs.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, FlattenExtractor
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.td3.policies import MultiInputPolicy, TD3Policy
from torch.nn import functional as F

from sb3_hiro.td3_kernels import hand_written_networks, mlp_backward, mlp_forward, mlp_layers
from sb3_hiro.td3_learner import td3_update


class _LinearExtractor(BaseFeaturesExtractor):
    """A features extractor with weights of its own (SB3's flatten extractors have none)."""

    def __init__(self, observation_space: gym.Space) -> None:
        super().__init__(observation_space, features_dim=4)
        self.flatten = CombinedExtractor(observation_space) if isinstance(observation_space, gym.spaces.Dict) else None
        in_dim = self.flatten.features_dim if self.flatten is not None else int(np.prod(observation_space.shape))
        self.linear = th.nn.Linear(in_dim, 4)

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        flat = self.flatten(observations) if self.flatten is not None else observations
        return th.tanh(self.linear(flat))


def _reference_update(
    policy: TD3Policy, data: ReplayBufferSamples, gamma: float, target_noise, tau: float, loss_fn=F.smooth_l1_loss
) -> None:
    """SB3's TD3 update as written in ``TD3.train`` (Huber loss by default); the actor loss back-propagates into the critic."""
    with th.no_grad():
        std, clip = target_noise
        noise = th.maximum(th.minimum(th.randn(data.actions.shape) * std, clip), -clip)
        next_actions = (policy.actor_target(data.next_observations) + noise).clamp(-1, 1)
        next_q, _ = th.min(th.cat(policy.critic_target(data.next_observations, next_actions), dim=1), dim=1, keepdim=True)
        target_q = data.rewards + (1 - data.dones) * gamma * next_q
    loss = sum(loss_fn(q, target_q) for q in policy.critic(data.observations, data.actions))
    policy.critic.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    policy.critic.optimizer.step()
    actor_loss = -policy.critic.q1_forward(data.observations, policy.actor(data.observations)).mean()
    policy.actor.optimizer.zero_grad()
    actor_loss.backward()
    policy.actor.optimizer.step()
    polyak_update(policy.critic.parameters(), policy.critic_target.parameters(), tau)
    polyak_update(policy.actor.parameters(), policy.actor_target.parameters(), tau)


@pytest.mark.parametrize("share_features_extractor", [False, True])
@pytest.mark.parametrize("dict_obs", [False, True])
def test_update_matches_sb3s_td3_update(share_features_extractor: bool, dict_obs: bool) -> None:
    obs_space: gym.Space
    if dict_obs:
        obs_space = gym.spaces.Dict({"a": gym.spaces.Box(-1, 1, (3,)), "b": gym.spaces.Box(-1, 1, (2,))})
        policy_class = MultiInputPolicy
    else:
        obs_space = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
        policy_class = TD3Policy
    action_space = gym.spaces.Box(-1, 1, (2,), np.float32)
    th.manual_seed(0)
    ours = policy_class(
        obs_space,
        action_space,
        lambda _: 1e-3,
        net_arch=[16, 16],
        features_extractor_class=_LinearExtractor,
        share_features_extractor=share_features_extractor,
    )
    reference = copy.deepcopy(ours)
    batch = 8

    def obs() -> th.Tensor | dict[str, th.Tensor]:
        if dict_obs:
            return {"a": th.randn(batch, 3), "b": th.randn(batch, 2)}
        return th.randn(batch, 5)

    data = ReplayBufferSamples(obs(), th.rand(batch, 2) * 2 - 1, obs(), th.zeros(batch, 1), th.randn(batch, 1))  # type: ignore[arg-type]
    target_noise = (th.full((2,), 0.2), th.full((2,), 0.5))
    for step in range(5):
        th.manual_seed(step)
        td3_update(ours, data, 0.99, target_noise, update_actor=True, tau=0.005)
        th.manual_seed(step)
        _reference_update(reference, data, 0.99, target_noise, tau=0.005)
    for (name, ours_value), reference_value in zip(ours.state_dict().items(), reference.state_dict().values(), strict=True):
        assert th.equal(ours_value, reference_value), name
    # the critic learns again after the actor step
    assert all(param.requires_grad for param in ours.critic.parameters())


def _policy_and_data(dict_obs: bool = False, batch: int = 8, **kwargs) -> tuple[TD3Policy, ReplayBufferSamples]:
    obs_space: gym.Space
    if dict_obs:
        obs_space = gym.spaces.Dict({"a": gym.spaces.Box(-1, 1, (3,)), "b": gym.spaces.Box(-1, 1, (2,))})
    else:
        obs_space = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
    th.manual_seed(0)
    policy_class = MultiInputPolicy if dict_obs else TD3Policy
    policy = policy_class(
        obs_space, gym.spaces.Box(-1, 1, (2,), np.float32), lambda _: 1e-3, **{"net_arch": [16, 16], **kwargs}
    )

    def obs() -> th.Tensor | dict[str, th.Tensor]:
        return {"a": th.randn(batch, 3), "b": th.randn(batch, 2)} if dict_obs else th.randn(batch, 5)

    rewards, dones = th.randn(batch, 1), (th.rand(batch, 1) < 0.3).float()
    return policy, ReplayBufferSamples(obs(), th.rand(batch, 2) * 2 - 1, obs(), dones, rewards)  # type: ignore[arg-type]


def _same_policies(first: TD3Policy, second: TD3Policy) -> bool:
    optimizer_states = [
        (a, b)
        for name in ("actor", "critic")
        for state_a, state_b in zip(
            getattr(first, name).optimizer.state.values(), getattr(second, name).optimizer.state.values(), strict=True
        )
        for a, b in zip(state_a.values(), state_b.values(), strict=True)
    ]
    tensors = [*zip(first.state_dict().values(), second.state_dict().values(), strict=True), *optimizer_states]
    return all(th.equal(a, b) for a, b in tensors)


@pytest.mark.parametrize(
    "critic_loss, kwargs, dict_obs, batch",
    [
        ("huber", {}, False, 8),
        ("mse", {}, False, 8),
        ("huber", {"n_critics": 1}, False, 8),
        ("huber", {"n_critics": 3, "net_arch": [16, 8, 4]}, False, 8),
        ("huber", {"net_arch": []}, False, 8),
        ("mse", {"net_arch": {"pi": [8], "qf": [16, 16]}}, False, 1),
        ("huber", {}, True, 8),
    ],
)
def test_the_hand_written_backward_is_sb3s_td3_update(critic_loss: str, kwargs: dict, dict_obs: bool, batch: int) -> None:
    """SB3's default networks take the hand-written path, and it updates as SB3's TD3 does, bit for bit."""
    ours, data = _policy_and_data(dict_obs, batch, **kwargs)
    assert hand_written_networks(ours) is not None
    reference = copy.deepcopy(ours)
    target_noise = (th.full((2,), 0.2), th.full((2,), 0.5))
    loss_fn = {"huber": F.smooth_l1_loss, "mse": F.mse_loss}[critic_loss]
    for step in range(4):  # SB3's TD3 update, the actor's step in each
        th.manual_seed(step)
        td3_update(ours, data, 0.99, target_noise, True, 0.005, critic_loss)
        th.manual_seed(step)
        _reference_update(reference, data, 0.99, target_noise, 0.005, loss_fn)
        assert _same_policies(ours, reference), step
    autograd = copy.deepcopy(ours)
    for step in range(5):  # a policy delay of 2, against autograd's path
        th.manual_seed(step)
        losses = td3_update(ours, data, 0.99, target_noise, step % 2 == 1, 0.005, critic_loss)
        th.manual_seed(step)
        assert losses == td3_update(autograd, data, 0.99, target_noise, step % 2 == 1, 0.005, critic_loss, autograd=True)
    assert _same_policies(ours, autograd)


def test_the_hand_written_backward_is_autograds_for_column_major_inputs() -> None:
    th.manual_seed(0)
    net = th.nn.Sequential(th.nn.Linear(6, 5), th.nn.ReLU(), th.nn.Linear(5, 3), th.nn.Tanh())
    layers = mlp_layers(net, "tanh")
    assert layers is not None
    x = th.randn(6, 4).t()  # column-major, as an input's transpose
    grad = th.randn(4, 3)
    leaf = x.detach().requires_grad_(True)
    net(leaf).backward(grad)
    expected = [leaf.grad, *[param.grad for param in net.parameters()]]
    net.zero_grad(set_to_none=True)
    with th.no_grad():
        inputs, output = mlp_forward(layers, x)
        input_grad = mlp_backward(layers, inputs, output, grad, input_grad=True)
    ours = [input_grad, *[param.grad for param in net.parameters()]]
    assert all(th.equal(a, b) for a, b in zip(expected, ours, strict=True))


def _subclassed_actor(policy: TD3Policy) -> None:
    class _Actor(type(policy.actor)):  # type: ignore[misc]
        def forward(self, obs: th.Tensor) -> th.Tensor:
            return super().forward(obs)

    policy.actor.__class__ = _Actor


@pytest.mark.parametrize(
    "change",
    [
        "tanh activation",
        "extractor with weights",
        "shared extractor",
        "forward hook",
        "global hook",
        "parameter hook",
        "frozen weight",
        "anomaly detection",
        "own actor forward",
        "forward set on the critic",
        "transposed weight",
    ],
)
def test_the_update_goes_through_autograd_where_the_hand_written_one_does_not_apply(change: str) -> None:
    kwargs: dict = {}
    if change == "tanh activation":
        kwargs["activation_fn"] = th.nn.Tanh
    if change in ("extractor with weights", "shared extractor"):
        kwargs["features_extractor_class"] = _LinearExtractor
        kwargs["share_features_extractor"] = change == "shared extractor"
    ours, data = _policy_and_data(**kwargs)
    reference = copy.deepcopy(ours)
    undo = []
    if change == "forward hook":
        undo.append(ours.critic.q_networks[1][0].register_forward_hook(lambda *_: None))
    if change == "global hook":
        undo.append(th.nn.modules.module.register_module_forward_hook(lambda *_: None))
    if change == "parameter hook":
        undo.append(ours.actor.mu[0].weight.register_hook(lambda grad: grad))
    if change == "frozen weight":
        ours.critic.q_networks[0][0].bias.requires_grad_(False)
        reference.critic.q_networks[0][0].bias.requires_grad_(False)
    if change == "own actor forward":
        _subclassed_actor(ours)
    if change == "transposed weight":
        for policy in (ours, reference):
            layer = policy.critic.q_networks[0][2]
            layer.weight.data = layer.weight.data.t().contiguous().t()
    if change == "forward set on the critic":
        critic = ours.critic
        critic.forward = lambda obs, actions: type(critic).forward(critic, obs, actions)  # type: ignore[method-assign]
    anomaly = th.autograd.set_detect_anomaly(change == "anomaly detection")
    try:
        assert hand_written_networks(ours) is None
        target_noise = (th.full((2,), 0.2), th.full((2,), 0.5))
        for step in range(4):
            for policy, autograd in ((ours, False), (reference, True)):
                th.manual_seed(step)
                td3_update(policy, data, 0.99, target_noise, step % 2 == 1, 0.005, autograd=autograd)
        assert _same_policies(ours, reference)
    finally:
        anomaly.__exit__(None, None, None)
        for handle in undo:
            handle.remove()


def test_the_hand_written_backward_reads_replaced_weights() -> None:
    """A weight replaced by a new parameter after an update is the one the next update learns and tracks."""
    ours, data = _policy_and_data()
    target_noise = (th.full((2,), 0.2), th.full((2,), 0.5))
    td3_update(ours, data, 0.99, target_noise, True, 0.005)
    reference = copy.deepcopy(ours)
    for policy in (ours, reference):
        layer = policy.critic_target.q_networks[0][0]
        layer.weight = th.nn.Parameter(layer.weight.detach() * 0.5)
    assert hand_written_networks(ours) is not None
    for step in range(3):
        for policy, autograd in ((ours, False), (reference, True)):
            th.manual_seed(step)
            td3_update(policy, data, 0.99, target_noise, True, 0.005, autograd=autograd)
    assert _same_policies(ours, reference)


class _ScaledFlatten(FlattenExtractor):
    """SB3's flatten extractor times a learnt scale: the same features' size, a weight of its own."""

    def __init__(self, observation_space: gym.Space) -> None:
        super().__init__(observation_space)
        self.scale = th.nn.Parameter(th.ones(1))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return super().forward(observations) * self.scale


@pytest.mark.parametrize("change", ["activation", "linear layer", "extractor with weights"])
def test_the_hand_written_backward_sees_modules_replaced_after_an_update(change: str) -> None:
    """A module replaced inside a network after an update (its container kept) is what the next update runs."""
    ours, data = _policy_and_data()
    target_noise = (th.full((2,), 0.2), th.full((2,), 0.5))
    td3_update(ours, data, 0.99, target_noise, True, 0.005)
    assert hand_written_networks(ours) is not None
    reference = copy.deepcopy(ours)
    for policy in (ours, reference):
        if change == "activation":
            policy.actor.mu[1] = th.nn.Tanh()
        elif change == "linear layer":
            old = policy.critic.q_networks[1][2]
            new = th.nn.Linear(old.in_features, old.out_features)
            new.load_state_dict(old.state_dict())
            policy.critic.q_networks[1][2] = new
            policy.critic.optimizer = th.optim.Adam(policy.critic.parameters(), lr=1e-3)
        else:
            policy.critic.features_extractor = _ScaledFlatten(policy.observation_space)
            policy.critic_target.features_extractor = _ScaledFlatten(policy.observation_space)
            policy.critic.optimizer = th.optim.Adam(policy.critic.parameters(), lr=1e-3)
    assert (hand_written_networks(ours) is None) == (change != "linear layer")
    for step in range(3):
        for policy, autograd in ((ours, False), (reference, True)):
            th.manual_seed(step)
            td3_update(policy, data, 0.99, target_noise, True, 0.005, autograd=autograd)
    assert _same_policies(ours, reference)


def test_polyak_update_is_sb3s_bit_for_bit() -> None:
    from sb3_hiro.td3_kernels import polyak_update as foreach_polyak

    generator = th.Generator().manual_seed(0)
    shapes = [(30, 7), (30,), (1, 30), (1,)]
    params = [th.nn.Parameter(th.randn(shape, generator=generator)) for shape in shapes]
    ours = [th.nn.Parameter(th.randn(shape, generator=generator)) for shape in shapes]
    sb3s = [copy.deepcopy(target) for target in ours]
    for tau in (0.005, 0.5, 1.0):
        foreach_polyak(params, ours, tau)
        polyak_update(params, sb3s, tau)
        assert all(th.equal(a, b) for a, b in zip(ours, sb3s, strict=True))
    with pytest.raises(ValueError, match="2 parameters but 4 target"):
        foreach_polyak(params[:2], ours, 0.005)


def _adam_pair(**kwargs) -> tuple[list[th.nn.Parameter], list[th.nn.Parameter], th.optim.Adam, th.optim.Adam]:
    generator = th.Generator().manual_seed(0)
    ours = [th.nn.Parameter(th.randn(shape, generator=generator)) for shape in [(30, 7), (30,), (1, 30), (1,)]]
    reference = [th.nn.Parameter(param.detach().clone()) for param in ours]
    return ours, reference, th.optim.Adam(ours, **kwargs), th.optim.Adam(reference, **kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"lr": 1e-3, "fused": True},
        {"lr": 3e-4, "fused": True, "weight_decay": 1e-4, "betas": (0.8, 0.99), "eps": 1e-6},
        {"lr": 1e-3},  # not fused: torch.optim's own step
        {"lr": 1e-3, "fused": True, "amsgrad": True},  # AMSGrad: torch.optim's own step
    ],
)
def test_adam_step_is_torch_optims_step_bit_for_bit(kwargs: dict) -> None:
    from sb3_hiro.td3_kernels import _fused_adam_direct, adam_step, clear_grads

    ours, reference, ours_optimizer, reference_optimizer = _adam_pair(**kwargs)
    direct = kwargs.get("fused", False) and not kwargs.get("amsgrad", False)
    assert _fused_adam_direct(ours_optimizer) == direct
    generator = th.Generator().manual_seed(1)
    for step in range(6):
        grads = [th.randn(param.shape, generator=generator) for param in ours]
        if step == 3:  # a parameter without a gradient is skipped, as by torch.optim
            grads[1] = None
        if step == 4:  # a learning-rate schedule's change
            for optimizer in (ours_optimizer, reference_optimizer):
                optimizer.param_groups[0]["lr"] = 5e-4
        clear_grads(ours_optimizer)
        reference_optimizer.zero_grad(set_to_none=True)
        for params in (ours, reference):
            for param, grad in zip(params, grads, strict=True):
                param.grad = None if grad is None else grad.clone()
        adam_step(ours_optimizer)
        reference_optimizer.step()
        assert all(th.equal(a, b) for a, b in zip(ours, reference, strict=True)), step
    for a, b in zip(ours, reference, strict=True):
        for key in ("step", "exp_avg", "exp_avg_sq"):
            assert th.equal(ours_optimizer.state[a][key], reference_optimizer.state[b][key]), key
    assert all(param.grad is not None for param in ours)
    clear_grads(ours_optimizer)
    assert all(param.grad is None for param in ours)


def test_adam_step_keeps_the_optimisers_hooks() -> None:
    from sb3_hiro.td3_kernels import _fused_adam_direct, adam_step

    ours, _, optimizer, _ = _adam_pair(lr=1e-3, fused=True)
    calls = []
    handle = optimizer.register_step_post_hook(lambda *_: calls.append(1))
    assert not _fused_adam_direct(optimizer)
    for param in ours:
        param.grad = th.ones_like(param)
    adam_step(optimizer)
    assert calls == [1]
    handle.remove()
    assert _fused_adam_direct(optimizer)


def test_hiro_levels_take_the_direct_adam_step() -> None:
    from sb3_hiro import HIRO
    from sb3_hiro.td3_kernels import _fused_adam_direct

    model = HIRO("MlpPolicy", "PointMaze-v0", buffer_size=100, high_buffer_size=100)
    for policy in (model.policy, model.high_policy):
        assert _fused_adam_direct(policy.critic.optimizer) and _fused_adam_direct(policy.actor.optimizer)


def test_hiro_levels_take_the_hand_written_backward() -> None:
    from sb3_hiro import HIRO

    model = HIRO("MlpPolicy", "PointMaze-v0", buffer_size=100, high_buffer_size=100)
    assert hand_written_networks(model.policy) is not None and hand_written_networks(model.high_policy) is not None
