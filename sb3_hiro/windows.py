"""
The c-step windows of HIRO's collection, and ``predict``'s state.

The goal is kept per env as its absolute subgoal position ``s_t + g_t`` on the goal dims, which the
goal transition h leaves unchanged: the current relative goal is ``subgoal - s``. A window opens when
the high level sets a goal (every c steps, and at each episode start), records the states and the
low-level actions of its steps and the env rewards, and closes after c steps or at the episode's
end, when it is stored in the high-level buffer as one transition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np


class Phase(NamedTuple):
    """How the hierarchy acts at a step: the warm-up, the low level's pre-training, and the exploration of each level."""

    warmup: bool = False
    pretrain: bool = False
    explore_high: bool = True
    explore_low: bool = True


class Acted(NamedTuple):
    """What the hierarchy did at a collection step, for the buffers."""

    obs: np.ndarray  # the raw flat states s_t, (n_envs, obs_dim)
    scaled_action: np.ndarray  # the low level's actions in [-1, 1], (n_envs, A)
    goal: np.ndarray  # the relative goals g_t, goal units, (n_envs, G)
    low_obs: np.ndarray  # the low level's inputs [state, g_t], raw


@dataclass
class GoalState:
    """
    Each env's current goal: its absolute subgoal position and the steps since it was set (``predict``'s state).

    :param subgoals: the subgoal positions on the goal dims, shape (n, G)
    :param steps: steps since each env's last goal, shape (n,)
    """

    subgoals: np.ndarray
    steps: np.ndarray

    @classmethod
    def empty(cls, n: int, goal_dim: int) -> GoalState:
        """No goal yet for ``n`` envs."""
        return cls(np.zeros((n, goal_dim), dtype=np.float32), np.zeros(n, dtype=np.int64))

    @classmethod
    def from_predict_state(cls, state: Any, n: int, goal_dim: int) -> GoalState:
        """
        The state ``predict`` returned, checked: ``(subgoals (n, G), steps (n,))``.

        :param state: what ``predict`` returned as its state
        :param n: the number of observations
        :param goal_dim: the goal's size
        """
        expected = f"(subgoals of shape {(n, goal_dim)}, steps of shape {(n,)}), as predict returned it"
        try:
            subgoals, steps = (np.array(state[0], dtype=np.float32), np.array(state[1], dtype=np.int64))
            if len(state) != 2:
                raise ValueError(f"{len(state)} items")
        except (TypeError, ValueError, IndexError, KeyError) as error:
            raise ValueError(f"HIRO's predict state must be {expected}; got state={state!r} ({error})") from None
        if subgoals.shape != (n, goal_dim) or steps.shape != (n,):
            raise ValueError(f"HIRO's predict state must be {expected}; got shapes {subgoals.shape} and {steps.shape}")
        return cls(subgoals, steps)

    def due(self, c: int, fresh: bool, episode_start: Any = None) -> np.ndarray:
        """
        Which envs take a new goal now: every ``c`` steps, at each episode start, and all of them if ``fresh``.

        :param c: the steps between two goals
        :param fresh: no state was given (the first call)
        :param episode_start: whether each env starts a new episode, shape (n,), or ``None``
        """
        n = len(self.steps)
        new_goal = np.ones(n, dtype=bool) if fresh else self.steps % c == 0
        if episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool)
            if starts.size != n:
                raise ValueError(
                    f"episode_start={episode_start!r} must hold one flag per observation ({n}), got {starts.size}"
                )
            new_goal = new_goal | starts.reshape(n)
        return new_goal

    def as_predict_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The state as ``predict`` returns it."""
        return self.subgoals, self.steps

    def set_goals(self, new_goal: np.ndarray, state_goal: np.ndarray, goals: np.ndarray) -> None:
        """Set the relative ``goals`` (goal units) of the envs in ``new_goal`` from their goal dims ``state_goal``."""
        self.subgoals[new_goal] = state_goal[new_goal] + goals
        self.steps[new_goal] = 0

    def relative_goals(self, state_goal: np.ndarray) -> np.ndarray:
        """The current relative goals ``subgoal - s`` at the goal dims ``state_goal``."""
        return (self.subgoals - state_goal).astype(np.float32)


@dataclass
class Windows(GoalState):
    """
    Each env's open c-step window during collection, beside its current goal.

    :param subgoals: the subgoal positions on the goal dims, shape (n, G)
    :param steps: steps since each env's last goal, shape (n,)
    :param new_goal: which envs take a new goal (open a window) at their next step, shape (n,)
    :param goals: the goal ``g_t`` the window opened with, goal units, shape (n, G)
    :param start_obs: the window's first state ``s_t``, shape (n, obs_dim)
    :param observations: the window's states ``s_t .. s_{t+c-1}``, shape (n, c, obs_dim)
    :param actions: its low-level actions scaled to [-1, 1], shape (n, c, A)
    :param reward_sum: the sum of its env rewards, shape (n,)
    :param behaviour_log_probs: the behaviour policy's log-probability of its actions, shape (n,)
        (``correction="importance"``)
    """

    new_goal: np.ndarray
    goals: np.ndarray
    start_obs: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    reward_sum: np.ndarray
    behaviour_log_probs: np.ndarray

    @classmethod
    def fresh(cls, n: int, goal_dim: int, obs_dim: int, c: int, action_shape: tuple[int, ...]) -> Windows:
        """No window yet for ``n`` envs: each takes a goal at its first step."""
        return cls(
            subgoals=np.zeros((n, goal_dim), dtype=np.float32),
            steps=np.zeros(n, dtype=np.int64),
            new_goal=np.ones(n, dtype=bool),
            goals=np.zeros((n, goal_dim), dtype=np.float32),
            start_obs=np.zeros((n, obs_dim), dtype=np.float32),
            observations=np.zeros((n, c, obs_dim), dtype=np.float32),
            actions=np.zeros((n, c, *action_shape), dtype=np.float32),
            reward_sum=np.zeros(n, dtype=np.float32),
            behaviour_log_probs=np.zeros(n, dtype=np.float32),
        )

    def open(self, goal: np.ndarray, obs: np.ndarray) -> None:
        """Open the windows of the envs in ``new_goal`` with their goal and first state."""
        new_goal = self.new_goal
        if new_goal.any():
            self.goals[new_goal] = goal[new_goal]
            self.start_obs[new_goal] = obs[new_goal]
            self.reward_sum[new_goal] = 0.0

    def record(self, obs: np.ndarray, scaled_action: np.ndarray) -> None:
        """Record each env's state and action at its window's current step (the step just taken by the hierarchy)."""
        rows = np.arange(len(obs))
        self.observations[rows, self.steps - 1] = obs
        self.actions[rows, self.steps - 1] = scaled_action

    def close(self, rewards: np.ndarray, dones: np.ndarray, c: int) -> np.ndarray:
        """Add the step's env rewards; which windows end now (c steps, or the episode's end): they take a new goal next."""
        self.reward_sum += np.asarray(rewards, dtype=np.float32)
        self.new_goal = dones | (self.steps >= c)
        return self.new_goal

    def closed(self, window_end: np.ndarray, behaviour_log_probs: bool) -> dict[str, np.ndarray | None]:
        """
        The windows that close now as :meth:`sb3_hiro.buffers.HierarchicalReplayBuffer.add` takes them (their start, goal,
        states, actions and length; the behaviour log-probabilities if asked).
        """
        return {
            "obs": self.start_obs[window_end],
            "goals": self.goals[window_end],
            "window_observations": self.observations[window_end],
            "window_actions": self.actions[window_end],
            "window_lengths": self.steps[window_end],
            "behaviour_log_probs": self.behaviour_log_probs[window_end] if behaviour_log_probs else None,
        }
