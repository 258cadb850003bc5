"""Registration of the HIRO envs with Gymnasium (run on ``import sb3_hiro_envs``)."""

from __future__ import annotations

import gymnasium

#: Episode length of every task (the paper and the release: 500 steps).
MAX_EPISODE_STEPS = 500

#: ``{name: (entry point, kwargs)}``; each is registered as ``<name>-v0`` and ``<name>HIRO-v0``.
ENVS: dict[str, tuple[str, dict]] = {
    "AntMaze": ("sb3_hiro_envs.maze_env:MazeEnv", {"agent": "ant", "layout": "maze"}),
    "AntPush": ("sb3_hiro_envs.maze_env:MazeEnv", {"agent": "ant", "layout": "push"}),
    "AntFall": ("sb3_hiro_envs.maze_env:MazeEnv", {"agent": "ant", "layout": "fall"}),
    "AntGather": ("sb3_hiro_envs.gather_env:GatherEnv", {"agent": "ant"}),
    "PointMaze": ("sb3_hiro_envs.maze_env:MazeEnv", {"agent": "point", "layout": "maze"}),
    "PointPush": ("sb3_hiro_envs.maze_env:MazeEnv", {"agent": "point", "layout": "push"}),
    "PointFall": ("sb3_hiro_envs.maze_env:MazeEnv", {"agent": "point", "layout": "fall"}),
}


def env_ids() -> list[str]:
    """All the IDs this package registers."""
    return [f"{name}{suffix}-v0" for name in ENVS for suffix in ("", "HIRO")]


def register_envs() -> None:
    """Register every env of :data:`ENVS` that is not registered yet (importing twice is harmless)."""
    for name, (entry_point, kwargs) in ENVS.items():
        for suffix in ("", "HIRO"):
            env_id = f"{name}{suffix}-v0"
            if env_id not in gymnasium.registry:
                gymnasium.register(
                    id=env_id, entry_point=entry_point, kwargs=dict(kwargs), max_episode_steps=MAX_EPISODE_STEPS
                )
