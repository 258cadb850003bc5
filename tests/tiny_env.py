"""A tiny, fast 2-D point env for HIRO's unit tests (the real tasks live in sb3_hiro_envs)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class TinyPointEnv(gym.Env):
    """
    A point in a 10 x 10 box moving by its action each step; the target is appended to the observation.

    Observation: ``[x, y, target_x, target_y]``. Action: ``(dx, dy)`` in [-1, 1]. Reward: ``-||xy - target||``.

    :param max_steps: episode length (truncation)
    :param terminate_at_target: terminate when within 0.5 of the target
    """

    metadata = {"render_modes": []}

    def __init__(self, max_steps: int = 25, terminate_at_target: bool = False) -> None:
        self.observation_space = spaces.Box(-10.0, 10.0, (4,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.max_steps = max_steps
        self.terminate_at_target = terminate_at_target
        self._pos = np.zeros(2, dtype=np.float32)
        self._target = np.zeros(2, dtype=np.float32)
        self._t = 0

    @property
    def hiro_goal_spec(self) -> dict[str, Any]:
        return {
            "goal_indices": (0, 1),
            "goal_half_range": (3.0, 3.0),
            "hidden_indices": (2, 3),
            "zeroed_indices": (),
            "presets": {
                "xy": {"goal_indices": (0, 1), "goal_half_range": (3.0, 3.0)},
                "x": {"goal_indices": (0,), "goal_half_range": (3.0,)},
            },
            "default_preset": "xy",
        }

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._pos, self._target]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        self._target = self.np_random.uniform(-5, 5, 2).astype(np.float32)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._pos = np.clip(self._pos + np.clip(action, -1, 1), -10, 10).astype(np.float32)
        self._t += 1
        distance = float(np.linalg.norm(self._pos - self._target))
        terminated = self.terminate_at_target and distance < 0.5
        truncated = self._t >= self.max_steps
        return self._obs(), -distance, terminated, truncated, {"is_success": distance < 0.5, "distance": distance}


class TinyGoalEnv(gym.Env):
    """
    :class:`TinyPointEnv` as a goal-conditioned Dict env (Gymnasium-Robotics' convention): ``observation``
    ``[x, y, vx, vy]``, ``achieved_goal`` ``[x, y]``, ``desired_goal`` the target; ``info["success"]``.

    :param max_steps: episode length (truncation)
    """

    metadata = {"render_modes": []}

    def __init__(self, max_steps: int = 25) -> None:
        box2 = spaces.Box(-10.0, 10.0, (2,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {"observation": spaces.Box(-10.0, 10.0, (4,), dtype=np.float64), "achieved_goal": box2, "desired_goal": box2}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.max_steps = max_steps
        self._pos = np.zeros(2)
        self._vel = np.zeros(2)
        self._target = np.zeros(2)
        self._t = 0

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "observation": np.concatenate([self._pos, self._vel]),
            "achieved_goal": self._pos.copy(),
            "desired_goal": self._target.copy(),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-1, 1, 2)
        self._vel = np.zeros(2)
        self._target = self.np_random.uniform(-5, 5, 2)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._vel = np.clip(np.asarray(action, dtype=np.float64), -1, 1)
        self._pos = np.clip(self._pos + self._vel, -10, 10)
        self._t += 1
        distance = float(np.linalg.norm(self._pos - self._target))
        return self._obs(), -distance, False, self._t >= self.max_steps, {"success": distance < 0.5}
