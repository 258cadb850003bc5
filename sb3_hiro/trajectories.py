"""
A maze task seen from above: its layout, the agent's path in one deterministic episode of a HIRO model and
the subgoals its high level proposed (the picture of the paper's Figure 4).

The subgoals are drawn where the high level placed them (``s_t + g_t`` on x, y, the absolute position
that the goal transition h keeps fixed), numbered in the order proposed. matplotlib is imported by the
drawing functions only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from sb3_hiro.hiro import HIRO


def rollout(model: HIRO, env: gym.Env, seed: int) -> dict[str, Any]:
    """One deterministic episode: the agent's x, y at each step and each new subgoal's x, y."""
    obs, _ = env.reset(seed=seed)
    positions, subgoals = [obs[:2].copy()], []
    state, start, done, info = None, True, False, {}
    while not done:
        action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        if state[1][0] == 1:  # a goal was set at this step
            subgoals.append(state[0][0, :2].copy())
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(obs[:2].copy())
        start, done = False, terminated or truncated
    return {"positions": np.array(positions), "subgoals": np.array(subgoals), "info": info, "blocks": block_footprints(env)}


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


def draw_layout(ax: Any, env: gym.Env) -> None:
    """Walls (grey), chasm (black) and movable blocks (red, where they start) of a maze env, top-down."""
    from matplotlib.patches import Rectangle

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


def draw_episode(ax: Any, model: HIRO, env: gym.Env, seed: int, title: str) -> bool:
    """Draw the maze, one deterministic episode's path, its subgoals, the start and the target; returns its success."""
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
    ax.plot(path[:, 0], path[:, 1], color="tab:blue", lw=1.5, label="agent")
    ax.scatter(subgoals[:, 0], subgoals[:, 1], color="tab:orange", s=18, zorder=3, label="subgoals")
    for n, (x, y) in enumerate(subgoals):
        ax.annotate(str(n), (x, y), fontsize=6, color="tab:orange", xytext=(2, 2), textcoords="offset points")
    target = env.unwrapped.target
    ax.scatter([target[0]], [target[1]], marker="*", s=180, color="tab:green", zorder=4, label="target")
    ax.scatter([path[0, 0]], [path[0, 1]], marker="o", s=40, color="black", zorder=4, label="start")
    success = bool(result["info"].get("is_success", False))
    ax.set_title(f"{title}: {'success' if success else 'no success'}", fontsize=9)
    return success
