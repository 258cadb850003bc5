"""The per-level TD3 learner: its update is SB3's TD3 update, with the actor step's unused critic gradients skipped."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.td3.policies import MultiInputPolicy, TD3Policy
from torch.nn import functional as F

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


def _reference_update(policy: TD3Policy, data: ReplayBufferSamples, gamma: float, target_noise, tau: float) -> None:
    """SB3's TD3 update as written in ``TD3.train`` (Huber loss): the actor loss back-propagates into the critic too."""
    with th.no_grad():
        std, clip = target_noise
        noise = th.maximum(th.minimum(th.randn(data.actions.shape) * std, clip), -clip)
        next_actions = (policy.actor_target(data.next_observations) + noise).clamp(-1, 1)
        next_q, _ = th.min(th.cat(policy.critic_target(data.next_observations, next_actions), dim=1), dim=1, keepdim=True)
        target_q = data.rewards + (1 - data.dones) * gamma * next_q
    loss = sum(F.smooth_l1_loss(q, target_q) for q in policy.critic(data.observations, data.actions))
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


def test_polyak_update_is_sb3s_bit_for_bit() -> None:
    from sb3_hiro.td3_learner import polyak_update as foreach_polyak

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
    from sb3_hiro.td3_learner import _fused_adam_direct, adam_step, clear_grads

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
    from sb3_hiro.td3_learner import _fused_adam_direct, adam_step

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
    from sb3_hiro.td3_learner import _fused_adam_direct

    model = HIRO("MlpPolicy", "PointMaze-v0", buffer_size=100, high_buffer_size=100)
    for policy in (model.policy, model.high_policy):
        assert _fused_adam_direct(policy.critic.optimizer) and _fused_adam_direct(policy.actor.optimizer)
