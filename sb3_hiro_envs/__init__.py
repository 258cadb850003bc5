"""Gymnasium environments of the HIRO paper (Nachum et al., 2018) on the official MuJoCo bindings.

Importing this package registers ``AntMaze-v0``, ``AntPush-v0``, ``AntFall-v0``, ``AntGather-v0``,
``PointMaze-v0``, ``PointPush-v0`` and ``PointFall-v0`` (each also as ``<Name>HIRO-v0``), 500 steps each.
Each env publishes the paper's goal space for HIRO as ``env.unwrapped.hiro_goal_spec``.
"""

from sb3_hiro_envs.agents import AntAgent, PointAgent
from sb3_hiro_envs.gather_env import GatherEnv
from sb3_hiro_envs.layouts import FALL, LAYOUTS, MAZE, PUSH, Layout
from sb3_hiro_envs.maze_env import MazeEnv
from sb3_hiro_envs.registration import env_ids, register_envs
from sb3_hiro_envs.tasks import TASKS, NavigationTask

register_envs()

__all__ = [
    "FALL",
    "LAYOUTS",
    "MAZE",
    "PUSH",
    "TASKS",
    "AntAgent",
    "GatherEnv",
    "Layout",
    "MazeEnv",
    "NavigationTask",
    "PointAgent",
    "env_ids",
    "register_envs",
]
