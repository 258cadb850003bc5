"""
A task seen from above: a maze's layout (this package's or Gymnasium-Robotics'; or Gather's arena, with its
apples and bombs), the agent's path in one deterministic episode of a HIRO model and the subgoals its high
level proposed (the picture of the paper's Figure 4).

The subgoals are drawn where the high level placed them (``s_t + g_t`` on x, y, the absolute position
that the goal transition h keeps fixed), numbered in the order proposed. matplotlib is imported by the
drawing functions only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from sb3_hiro.dict_obs import step_success

if TYPE_CHECKING:
    from sb3_hiro.hiro import HIRO


def _env_name(env: gym.Env) -> str:
    """The env's ID, or its class name where it has no spec."""
    return env.spec.id if env.spec is not None else type(env.unwrapped).__name__


def _task_kind(env: gym.Env) -> str:
    """``"maze"`` (this package's mazes), ``"gather"`` or ``"robotics"`` (Gymnasium-Robotics' mazes)."""
    from sb3_hiro_envs.gather_env import GatherEnv

    unwrapped = env.unwrapped
    if isinstance(unwrapped, GatherEnv):
        return "gather"
    if hasattr(unwrapped, "layout"):
        return "maze"
    if hasattr(getattr(unwrapped, "maze", None), "maze_map"):
        return "robotics"
    raise ValueError(
        f"env {_env_name(env)!r}: a trajectory figure draws this package's maze tasks (AntMaze, AntPush, AntFall and their "
        "Point versions), Gather and Gymnasium-Robotics' mazes; this env is none of them"
    )


def _position(obs: Any) -> np.ndarray:
    """The agent's x, y: the first two entries of a flat observation, a Dict's ``achieved_goal``."""
    return (obs["achieved_goal"] if isinstance(obs, dict) else obs)[:2].copy()


def rollout(model: HIRO, env: gym.Env, seed: int) -> dict[str, Any]:
    """
    One deterministic episode: the agent's x, y at each step and each new subgoal's x, y (the goal's first
    two dims), the target, the blocks where the episode left them; on Gather, its objects
    (``x, y, kind, collected`` rows; kind 0 apple, 1 bomb) and no target.
    """
    kind = _task_kind(env)
    obs, _ = env.reset(seed=seed)
    objects = (env.unwrapped.objects.copy(), env.unwrapped.kinds.copy()) if kind == "gather" else None
    if kind == "maze":
        target = env.unwrapped.target
    else:  # Gymnasium-Robotics: the episode's goal, drawn at reset; Gather has none
        target = obs["desired_goal"] if kind == "robotics" else None
    positions, subgoals = [_position(obs)], []
    state, start, done, info = None, True, False, {}
    while not done:
        action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        if state[1][0] == 1:  # a goal was set at this step
            subgoals.append(state[0][0, :2].copy())
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(_position(obs))
        start, done = False, terminated or truncated
    result = {"positions": np.array(positions), "subgoals": np.array(subgoals).reshape(-1, 2), "info": info}
    result["target"] = None if target is None else np.array(target[:2], dtype=np.float64)
    result["blocks"] = block_footprints(env) if kind == "maze" else []
    if objects is not None:
        xy, kinds = objects
        result["objects"] = np.column_stack((xy, kinds, ~env.unwrapped.alive))
    return result


def block_footprints(env: gym.Env) -> list[tuple[float, float, float, float]]:
    """Each movable block's footprint now: centre x, y and half sizes in x, y."""
    import mujoco

    unwrapped = env.unwrapped
    model, data = unwrapped.model, unwrapped.data
    mujoco.mj_kinematics(model, data)  # body positions from qpos (the point moves blocks by qpos alone)
    footprints = []
    for block in unwrapped.layout.blocks:
        x, y = data.body(block.name).xpos[:2]
        half_x, half_y = model.geom(f"{block.name}_geom").size[:2]
        footprints.append((float(x), float(y), float(half_x), float(half_y)))
    return footprints


def draw_arena(ax: Any, env: gym.Env) -> None:
    """Gather's arena, top-down: its walls (grey), at ``activity_range + 1`` on every side."""
    from matplotlib.patches import Rectangle

    wall = env.unwrapped.activity_range + 1
    ax.add_patch(Rectangle((-wall, -wall), 2 * wall, 2 * wall, fill=False, edgecolor="0.45", lw=4))
    ax.set_xlim(-wall - 0.5, wall + 0.5)
    ax.set_ylim(-wall - 0.5, wall + 0.5)
    ax.set_aspect("equal")


def draw_robotics_maze(ax: Any, env: gym.Env) -> None:
    """A Gymnasium-Robotics maze, top-down: its wall cells (grey), from its ``maze_map``."""
    from matplotlib.patches import Rectangle

    maze = env.unwrapped.maze
    size = maze.maze_size_scaling
    for i, row in enumerate(maze.maze_map):
        for j, cell in enumerate(row):
            if cell == 1:
                x, y = maze.cell_rowcol_to_xy(np.array([i, j]))
                ax.add_patch(Rectangle((x - size / 2, y - size / 2), size, size, color="0.45"))
    ax.set_xlim(-maze.x_map_center, maze.x_map_center)
    ax.set_ylim(-maze.y_map_center, maze.y_map_center)
    ax.set_aspect("equal")


def draw_layout(ax: Any, env: gym.Env) -> None:
    """
    Walls (grey), chasm (black) and movable blocks (red, where they start) of a maze env, top-down;
    Gather's arena (:func:`draw_arena`) and Gymnasium-Robotics' mazes (:func:`draw_robotics_maze`) too.
    """
    from matplotlib.patches import Rectangle

    kind = _task_kind(env)
    if kind == "gather":
        draw_arena(ax, env)
        return
    if kind == "robotics":
        draw_robotics_maze(ax, env)
        return
    unwrapped = env.unwrapped
    layout, size = unwrapped.layout, unwrapped.agent.cell_size
    rows, cols = layout.shape
    for i in range(rows):
        for j in range(cols):
            x, y = layout.cell_center(i, j, size)
            cell = layout.grid[i][j]
            colour = {1: "0.45", -1: "black"}.get(cell) if not isinstance(cell, str) else ("tab:red" if cell != "r" else None)
            if colour is not None:
                ax.add_patch(Rectangle((x - size / 2, y - size / 2), size, size, color=colour, alpha=0.8 if cell != 1 else 1))
    x_min, x_max, y_min, y_max = layout.bounds(size)
    ax.set_xlim(x_min, x_max)
    ax.set_ylim(y_min, y_max)
    ax.set_aspect("equal")


def draw_episode(ax: Any, model: HIRO, env: gym.Env, seed: int, title: str) -> bool | None:
    """
    Draw the task, one deterministic episode's path, its subgoals and the start; a maze's target, or
    Gather's apples (green) and bombs (black), filled where the episode collected them.

    :return: the episode's success at its final step, read by :func:`~sb3_hiro.dict_obs.step_success`
        (``is_success``, else Gymnasium-Robotics' ``success``: a bare ``gym.make`` env is drawn right too);
        None on a task without a target (Gather: its title gives the apples and bombs collected)
    :raises ValueError: on a task with a target whose env reports neither key
    """
    result = rollout(model, env, seed)
    draw_layout(ax, env)
    path, subgoals = result["positions"], result["subgoals"]
    from matplotlib.patches import Rectangle

    for n, (x, y, half_x, half_y) in enumerate(result["blocks"]):
        ax.add_patch(
            Rectangle(
                (x - half_x, y - half_y),
                2 * half_x,
                2 * half_y,
                fill=False,
                edgecolor="darkred",
                linestyle="--",
                lw=1.5,
                label="block at the end" if n == 0 else None,
            )
        )
    if "objects" in result:
        objects = result["objects"]
        for kind, name, colour in ((0, "apple", "tab:green"), (1, "bomb", "black")):
            for collected in (False, True):
                rows = objects[(objects[:, 2] == kind) & (objects[:, 3].astype(bool) == collected)]
                if len(rows):
                    ax.scatter(
                        rows[:, 0],
                        rows[:, 1],
                        s=70,
                        marker="o" if kind == 0 else "X",
                        facecolors=colour if collected else "none",
                        edgecolors=colour,
                        zorder=3,
                        label=f"{name}, {'collected' if collected else 'left'}",
                    )
    ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.5, label="agent")
    ax.scatter(subgoals[:, 0], subgoals[:, 1], color="tab:orange", s=18, zorder=3, label="subgoals")
    for n, (x, y) in enumerate(subgoals):
        ax.annotate(str(n), (x, y), fontsize=6, color="tab:orange", xytext=(2, 2), textcoords="offset points")
    ax.scatter([path[0, 0]], [path[0, 1]], marker="o", s=40, color="black", zorder=4, label="start")
    info = result["info"]
    if "objects" in result:
        apples, bombs = info["apples"], info["bombs"]
        ax.set_title(f"{title}: {apples} apple{'s' * (apples != 1)}, {bombs} bomb{'s' * (bombs != 1)}", fontsize=9)
        return None
    target = result["target"]
    ax.scatter([target[0]], [target[1]], marker="*", s=180, color="tab:green", zorder=4, label="target")
    success = step_success(info)
    if success is None:
        raise ValueError(f"env {_env_name(env)!r}: its final step's info reports no success (is_success or success)")
    ax.set_title(f"{title}: {'success' if success else 'no success'}", fontsize=9)
    return success
