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
