"""The navigation tasks of HIRO: target distributions, reward and success, as in the authors' release.

Numbers are given for the ant (cell size 8). For an agent with another cell size (the point: 4) every
target, target range and the success distance are scaled by ``cell_size / 8`` with :meth:`NavigationTask.scaled`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class NavigationTask:
    """Reach a target position.

    :param name: Task name (that of its layout).
    :param eval_target: The target at evaluation (``evaluate=True``).
    :param train_low: Lower corner of the uniform training-target box (the paper's distribution).
    :param train_high: Upper corner of that box; equal to ``train_low`` for a fixed training target.
    :param multi_low: Lower corner of the release's alternative ("multi") uniform training box.
    :param multi_high: Upper corner of that box.
    :param success_distance: Success when the final-step distance to the target is below this.
    """

    name: str
    eval_target: tuple[float, ...]
    train_low: tuple[float, ...]
    train_high: tuple[float, ...]
    multi_low: tuple[float, ...]
    multi_high: tuple[float, ...]
    success_distance: float = 5.0

    @property
    def target_dim(self) -> int:
        """2 (x, y) or 3 (x, y, z; Fall)."""
        return len(self.eval_target)

    def scaled(self, scale: float) -> NavigationTask:
        """The same task in a world ``scale`` times the ant's (the point: 0.5).

        :param scale: ``cell_size / 8``.
        """

        def mul(values: tuple[float, ...]) -> tuple[float, ...]:
            return tuple(scale * v for v in values)

        return replace(
            self,
            eval_target=mul(self.eval_target),
            train_low=mul(self.train_low),
            train_high=mul(self.train_high),
            multi_low=mul(self.multi_low),
            multi_high=mul(self.multi_high),
            success_distance=scale * self.success_distance,
        )

    def sample_target(self, np_random: np.random.Generator, evaluate: bool = False, multi_target: bool = False) -> np.ndarray:
        """Draw the target of an episode.

        :param np_random: The env's random generator.
        :param evaluate: Return the evaluation target.
        :param multi_target: Draw from the release's "multi" box instead of the paper's training distribution.
        """
        if evaluate:
            return np.array(self.eval_target, dtype=np.float64)
        low, high = (self.multi_low, self.multi_high) if multi_target else (self.train_low, self.train_high)
        if low == high:
            return np.array(low, dtype=np.float64)
        return np_random.uniform(low=low, high=high)


def target_distance(position: tuple[float, ...], target: np.ndarray) -> float:
    """L2 distance between the agent and the target, over the target's dims (x, y; Fall: x, y, z).

    :param position: (x, y, z) of the agent.
    :param target: The target, 2 or 3 values.
    """
    dx = position[0] - target[0]
    dy = position[1] - target[1]
    if len(target) == 2:
        return math.sqrt(dx * dx + dy * dy)
    dz = position[2] - target[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def navigation_reward(distance: float) -> float:
    """The paper's env reward: the negative L2 distance to the target.

    :param distance: :func:`target_distance`.
    """
    return -distance


MAZE_TASK = NavigationTask(
    "maze",
    eval_target=(0.0, 16.0),
    train_low=(-4.0, -4.0),
    train_high=(20.0, 20.0),
    multi_low=(-4.0, -4.0),
    multi_high=(20.0, 20.0),
)
PUSH_TASK = NavigationTask(
    "push",
    eval_target=(0.0, 19.0),
    train_low=(0.0, 19.0),
    train_high=(0.0, 19.0),
    multi_low=(-16.0, -4.0),
    multi_high=(16.0, 20.0),
)
FALL_TASK = NavigationTask(
    "fall",
    eval_target=(0.0, 27.0, 4.5),
    train_low=(0.0, 27.0, 4.5),
    train_high=(0.0, 27.0, 4.5),
    multi_low=(-4.0, -4.0, 0.0),
    multi_high=(12.0, 28.0, 5.0),
)

#: The navigation task of each layout.
TASKS: dict[str, NavigationTask] = {task.name: task for task in (MAZE_TASK, PUSH_TASK, FALL_TASK)}
