"""Policies of HIRO: each level is an SB3 TD3 policy (actor and twin critics)."""

from stable_baselines3.td3.policies import MultiInputPolicy as TD3MultiInputPolicy
from stable_baselines3.td3.policies import TD3Policy

#: Both levels use SB3's TD3 MLP policy; the low level's input is ``[state, goal]``.
MlpPolicy = TD3Policy
#: For Dict observations: the high level reads the whole dict with SB3's TD3 ``MultiInputPolicy``
#: (``CombinedExtractor``); the low level keeps the MLP policy on ``[state, goal]``.
MultiInputPolicy = TD3MultiInputPolicy

__all__ = ["MlpPolicy", "MultiInputPolicy"]
