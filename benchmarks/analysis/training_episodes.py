"""
How often a HIRO run's exploring (training) episodes end at their target, read from its saved replay buffers.

Set beside the deterministic evaluations it tells two failures apart: a task that the behaviour policy (with its
exploration noise) solves in some episodes while the learned policy never does, and one that no episode solves.
The high-level buffer keeps each c-step window's states (the last ``high_buffer_size`` windows) and the state
after it; an episode starts where the time dim of a window's first state is 0. Per block of ``--block`` env
steps this prints the episodes' final-step success (the distance from the episode's own target, read from the
observation's target dims, below the task's success distance: the paper's success, as the env's
``info["is_success"]`` at the last step; x, y on Maze and Push, x, y, z on Fall), their any-step success and their
mean final distance.

Usage::

    python benchmarks/analysis/training_episodes.py --env PointPush-v0 \
        --buffer results/pointpush_1m/checkpoints/hiro_peer_all_300_seed0_replay_buffer.pkl \
        --out results/pointpush_1m/training_episodes_seed0.csv

``--last-step`` (the checkpoint's step) dates the blocks of a buffer that has wrapped round; a buffer that has not
starts at step 0. The sb3_hiro_envs navigation tasks whose agent's position is observed are supported: every Maze and
Push task, and AntFall (the point's height is not in its observation, so PointFall is not).

``--region X_MIN X_MAX Y_MIN Y_MAX`` adds the share of each block's episodes whose path enters that x, y box
(``region_share``), e.g. on PointPush-v0 the side of the block from which it can be pushed out of the way
(``--region -6 -2 2 6``), which an episode pushing it straight ahead never visits, or on AntFall-v0 the chasm's cell
that no block can fill (``--region -4 4 12 20``), which the ant enters only by falling in.
"""

from __future__ import annotations

import argparse
import csv
import os

import gymnasium as gym
import numpy as np
from stable_baselines3.common.save_util import load_from_pkl

import sb3_hiro  # noqa: F401  (registers the envs)

FIELDS = ["step_from", "step_to", "episodes", "final_step_success", "any_step_success", "final_distance"]


def episode_states(
    windows: np.ndarray, lengths: np.ndarray, next_obs: np.ndarray, ends: np.ndarray, time_dim: int
) -> list[tuple[int, np.ndarray]]:
    """Per finished episode (in buffer order): its first window's index and its states, the state after its last
    window included.

    :param windows: ``(n, c, obs_dim)`` states of each window, oldest first.
    :param lengths: ``(n,)`` number of valid steps of each window.
    :param next_obs: ``(n, obs_dim)`` the state after each window.
    :param ends: ``(n,)`` whether the episode ended with the window (its done or time-out flag).
    :param time_dim: index of the time feature (0 at an episode's first state).
    """
    starts = np.flatnonzero(np.abs(windows[:, 0, time_dim]) < 1e-9)
    episodes = []
    for k, start in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(windows)
        if not ends[end - 1]:
            continue  # still running when the buffer was saved (or its start was overwritten)
        states = np.concatenate([windows[i, : lengths[i]] for i in range(start, end)] + [next_obs[end - 1][None]])
        episodes.append((int(start), states))
    return episodes


def entered_region(states: np.ndarray, xy_dims, region: tuple[float, float, float, float]) -> bool:
    """Whether a path of states enters the x, y box ``region`` = (x_min, x_max, y_min, y_max)."""
    x_dim, y_dim = xy_dims
    x, y = states[:, x_dim], states[:, y_dim]
    x_min, x_max, y_min, y_max = region
    return bool(((x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)).any())


def observed_position_dims(env, goal_dims, n_dims: int) -> tuple[int, ...] | None:
    """The observation's dims that hold the agent's position (x, y, or x, y, z as its target), or None.

    They are the first ``n_dims`` goal dims where those equal the agent's position after a reset (the ant's x, y, z
    and the point's x, y are its first observed coordinates; the point's height is not observed).

    :param env: the unwrapped sb3_hiro_envs env.
    :param goal_dims: indices of the high level's goal dims in the observation.
    :param n_dims: how many position dims the target has.
    """
    dims = tuple(int(i) for i in goal_dims[:n_dims])
    if len(dims) < n_dims:
        return None
    obs, _ = env.reset(seed=0)
    position = np.asarray(env.agent.position(env.data)[:n_dims])
    return dims if np.allclose(obs[list(dims)], position) else None


def episode_outcomes(
    paths: list[tuple[int, np.ndarray]], goal_dims, target_dims, radius: float
) -> list[tuple[int, float, bool, bool]]:
    """Per episode: its first window's index, final distance to its own target, final-step and any-step success.

    :param paths: the episodes as :func:`episode_states` gives them.
    :param goal_dims: indices of the agent's position (x, y, or x, y, z), as many as ``target_dims``.
    :param target_dims: indices of the target.
    :param radius: success distance.
    """
    outcomes = []
    for start, states in paths:
        distance = np.linalg.norm(states[:, list(goal_dims)] - states[:, list(target_dims)], axis=-1)
        outcomes.append((start, float(distance[-1]), bool(distance[-1] < radius), bool((distance < radius).any())))
    return outcomes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--buffer", required=True, help="a replay-buffer file of HIRO.save_replay_buffer")
    parser.add_argument("--env", required=True, help="the run's env ID (target dims, time dim, success distance)")
    parser.add_argument("--block", type=int, default=50_000, help="env steps per row")
    parser.add_argument("--last-step", type=int, help="the step the buffer was saved at (for a buffer that has wrapped)")
    parser.add_argument("--out", help="also write the rows to this CSV")
    parser.add_argument(
        "--region",
        nargs=4,
        type=float,
        metavar=("X_MIN", "X_MAX", "Y_MIN", "Y_MAX"),
        help="also the share of episodes whose path enters this x, y box (region_share)",
    )
    args = parser.parse_args()
    if args.region and not (args.region[0] < args.region[1] and args.region[2] < args.region[3]):
        parser.error(f"--region X_MIN X_MAX Y_MIN Y_MAX needs X_MIN < X_MAX and Y_MIN < Y_MAX, got {args.region}")
    if args.block <= 0:
        parser.error(f"--block must be a positive number of steps, got {args.block}")
    if not os.path.isfile(args.buffer):
        parser.error(f"--buffer {args.buffer}: no such file")
    env = gym.make(args.env).unwrapped
    spec, task = getattr(env, "hiro_goal_spec", None), getattr(env, "task", None)
    if spec is None or task is None or not hasattr(env, "agent"):
        parser.error(f"--env {args.env}: only the sb3_hiro_envs navigation tasks (Maze, Push, Fall) are supported")
    target_dims = spec["hidden_indices"]
    position_dims = observed_position_dims(env, spec["goal_indices"], len(target_dims))
    if position_dims is None:
        parser.error(
            f"--env {args.env}: the agent's position ({len(target_dims)} dims, as its target) is not in the observation"
        )
    time_dim = target_dims[0] - 1  # the observation: agent state, t * 0.001, target
    buffers = load_from_pkl(args.buffer)
    if not (isinstance(buffers, dict) and "high" in buffers):
        parser.error(f"--buffer {args.buffer} does not hold HIRO replay buffers")
    high = buffers["high"]
    if high.n_envs != 1:
        parser.error(f"--buffer {args.buffer}: a buffer of {high.n_envs} envs; one env's windows are needed")
    n = high.buffer_size if high.full else high.pos
    order = np.concatenate([np.arange(high.pos, high.buffer_size), np.arange(high.pos)]) if high.full else np.arange(n)
    windows, lengths = high.window_observations[order], high.window_lengths[order]
    next_obs = high.next_observations[order, 0]
    ends = (high.dones[order, 0] > 0) | (high.timeouts[order, 0] > 0)
    first_step = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    if high.full:
        if args.last_step is None:
            parser.error("this buffer has wrapped round: give --last-step (the step it was saved at) to date its rows")
        first_step = first_step + args.last_step - int(lengths.sum())
    paths, xy = episode_states(windows, lengths, next_obs, ends, time_dim), position_dims[:2]
    outcomes = episode_outcomes(paths, position_dims, target_dims, task.success_distance)
    entered = [entered_region(states, xy, tuple(args.region)) for _, states in paths] if args.region else []
    rows = []
    steps = np.array([first_step[start] for start, *_ in outcomes], dtype=np.int64)
    first_block = (int(steps.min()) // args.block) * args.block if len(steps) else 0
    for block_start in range(first_block, int(steps.max()) + 1 if len(steps) else 0, args.block):
        mask = (steps >= block_start) & (steps < block_start + args.block)
        if not mask.any():
            continue
        chosen = [o for o, m in zip(outcomes, mask, strict=True) if m]
        row = {
            "step_from": block_start,
            "step_to": block_start + args.block,
            "episodes": len(chosen),
            "final_step_success": round(float(np.mean([o[2] for o in chosen])), 4),
            "any_step_success": round(float(np.mean([o[3] for o in chosen])), 4),
            "final_distance": round(float(np.mean([o[1] for o in chosen])), 3),
        }
        if args.region:
            row["region_share"] = round(float(np.mean(np.asarray(entered)[mask])), 4)
        rows.append(row)
    print(
        f"{args.env}: {len(outcomes)} training episodes (with exploration noise), success distance {task.success_distance:g}"
    )
    header = "steps            episodes  final-step success  any-step success  final distance"
    print(header + ("  in region" if args.region else ""))
    for row in rows:
        span = f"{row['step_from'] // 1000:5d}k-{row['step_to'] // 1000:5d}k"
        region = f"  {row['region_share']:9.3f}" if args.region else ""
        print(
            f"{span}  {row['episodes']:8d}  {row['final_step_success']:18.3f}  {row['any_step_success']:16.3f}"
            f"  {row['final_distance']:14.2f}{region}"
        )
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=FIELDS + ["region_share"] * bool(args.region))
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
