"""
sb3-hiro: HIRO (Nachum et al., 2018, "Data-Efficient Hierarchical Reinforcement Learning")
for Stable-Baselines3.

Importing this package also registers the paper's environments (``sb3_hiro_envs``).
"""

import sb3_hiro_envs  # noqa: F401  (registers AntMaze-v0, ... on import)
from sb3_hiro.buffers import HierarchicalReplayBuffer
from sb3_hiro.correction import candidate_log_probs, correction_candidates, off_policy_correction
from sb3_hiro.goals import GoalSpec, LowLevelInput, goal_transition, intrinsic_reward
from sb3_hiro.hiro import HIRO
from sb3_hiro.policies import MlpPolicy, MultiInputPolicy
from sb3_hiro.version import __version__

__all__ = [
    "HIRO",
    "GoalSpec",
    "HierarchicalReplayBuffer",
    "LowLevelInput",
    "MlpPolicy",
    "MultiInputPolicy",
    "__version__",
    "candidate_log_probs",
    "correction_candidates",
    "goal_transition",
    "intrinsic_reward",
    "off_policy_correction",
]
