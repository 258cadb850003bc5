"""
The paper's evaluation protocol: deterministic actions, the task's evaluation target (``evaluate=True``),
success = ``is_success`` at the final step of the episode.

``benchmarks/learning.py`` evaluates its runs with it, and the analyses of saved models
(``benchmarks/analysis/``) re-evaluate them the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_hiro.dict_obs import step_success


def make_env(env_id: str, evaluation: bool = False, env_kwargs: dict[str, Any] | None = None) -> Any:
    """
    The task's env: for evaluation on its evaluation target (``evaluate=True``) where it takes one; a
    goal-conditioned Dict env (Gymnasium-Robotics) reports its ``info["success"]`` as ``is_success``.

    :param env_id: the Gymnasium ID
    :param evaluation: the evaluation's env (its target), not the training one
    :param env_kwargs: keyword arguments of the env (``gym.make``'s), for training and evaluation alike,
        e.g. ``{"multi_target": True}``: the release's uniform training targets of Push; ``evaluate=True``
        still sets the evaluation's target
    """
    import gymnasium as gym
    from gymnasium import spaces

    from sb3_hiro.defaults import accepts_evaluate
    from sb3_hiro.dict_obs import SuccessInfo

    kwargs = dict(env_kwargs or {})
    if "evaluate" in kwargs:
        raise ValueError(f"env_kwargs={kwargs!r}: evaluate is set by the protocol (True for evaluation only); leave it out")
    if evaluation and accepts_evaluate(env_id):
        kwargs["evaluate"] = True
    env = gym.make(env_id, **kwargs)
    return SuccessInfo(env) if isinstance(env.observation_space, spaces.Dict) else env


def episode_seed(seed: int, episode: int = 0) -> int:
    """
    The reset seed of evaluation episode ``episode`` of a run seeded ``seed``: far from the training
    env's seeds, and apart for each run and episode, so that every tool replays the same episodes.
    """
    return 10_000 * (seed + 1) + episode


def evaluate(
    model: Any, env_id: str, n_episodes: int, seed: int, first_episode: int = 0, env_kwargs: dict[str, Any] | None = None
) -> dict[str, float]:
    """
    The paper's protocol: deterministic, evaluation target, success at the final step; on a task
    that reports no ``is_success`` (AntGather, scored by its reward: apples minus bombs), the
    success rates are NaN and ``episode_return`` is the measure.

    Also reports the any-step success (the target reached at some step of the episode, what HRAC and
    HIGL report; laxer than the paper's) and the mean final distance to the target.

    :param first_episode: index of the first episode; episode ``k`` is reset with seed
        :func:`episode_seed` ``(seed, k)``, so other indices give fresh episodes
    :param env_kwargs: the env's keyword arguments (:func:`make_env`)
    """
    env = make_env(env_id, evaluation=True, env_kwargs=env_kwargs)
    successes, any_successes, distances, returns = [], [], [], []
    scored_by_success = False
    for episode in range(first_episode, first_episode + n_episodes):
        obs, _ = env.reset(seed=episode_seed(seed, episode))
        state, start, done, total, reached = None, True, False, 0.0, False
        info: dict[str, Any] = {}
        while not done:
            action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            reached = reached or bool(step_success(info))
            start, done = False, terminated or truncated
        final = step_success(info)
        scored_by_success = scored_by_success or final is not None
        successes.append(float(bool(final)))
        any_successes.append(float(reached))
        if "distance" not in info and isinstance(obs, dict) and "achieved_goal" in obs:  # a goal-conditioned Dict env
            info = {**info, "distance": float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]))}
        distances.append(float(info.get("distance", np.nan)))
        returns.append(total)
    env.close()
    # a task without a target (AntGather) is scored by its reward alone: no success rate, not a rate of 0
    return {
        "success_rate": float(np.mean(successes)) if scored_by_success else float("nan"),
        "any_step_success_rate": float(np.mean(any_successes)) if scored_by_success else float("nan"),
        "final_distance": float(np.mean(distances)),
        "episode_return": float(np.mean(returns)),
    }
