"""
How often an ant lies on its back in a HIRO run's training data, read from its saved replay buffers.

An ant on its back cannot walk, so the low level cannot reach a subgoal from there, whatever it learns; an ant
that flips over often puts few states in the buffer from which a subgoal can be reached. The high-level buffer
keeps each c-step window's states (the last ``high_buffer_size`` windows). Per block of ``--block`` env steps
this prints the share of those states in which the torso's up axis points below the horizon (``on_back``: its z
component, from the torso's orientation quaternion, below 0), the share within 60 degrees of upright
(``upright``: above 0.5) and the mean torso height.

Usage::

    python benchmarks/analysis/upright_share.py --env AntMaze_UMaze-v5 --gym-packages gymnasium_robotics \
        --buffer results/robotics_ant_defaults/checkpoints/hiro_seed0_replay_buffer.pkl \
        --out results/robotics_ant_defaults/upright_seed0.csv

The torso's height and quaternion are found in the observation (flattened as HIRO flattens a Dict one) by
matching them to the MuJoCo state after a reset: ``qpos[2:7]`` of the agent's free joint, on this package's
ants and on Gymnasium-Robotics' AntMaze alike. ``--env-kwargs`` takes the run's env arguments (e.g. its
``xml_file``). ``--last-step`` (the checkpoint's step) dates the blocks of a buffer that has wrapped round; a
buffer that has not starts at step 0.

``--random-episodes N`` in place of ``--buffer`` asks the same of the env alone: N episodes of uniform random
actions (seeded by ``--seed``), one row each (its steps, the share of them on the back, whether it ended there)::

    python benchmarks/analysis/upright_share.py --env AntMaze_UMaze-v5 --gym-packages gymnasium_robotics \
        --random-episodes 10
"""

from __future__ import annotations

import argparse
import csv
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.save_util import load_from_pkl

import sb3_hiro  # noqa: F401  (registers the envs)
from sb3_hiro.cli import check_env_id, parse_key_values
from sb3_hiro.dict_obs import DictLayout
from sb3_hiro_envs.robotics import mujoco_agent

FIELDS = ["step_from", "step_to", "windows", "on_back", "upright", "torso_height"]
RANDOM_FIELDS = ["episode", "steps", "on_back", "ended_on_back"]


def flat_observation(space: spaces.Space, obs) -> np.ndarray:
    """The observation as one vector, laid out as HIRO lays it out in its buffers."""
    if isinstance(space, spaces.Dict):
        obs = DictLayout(space).flatten(obs)
    return np.asarray(obs, dtype=np.float64).reshape(-1)


def torso_dims(env: gym.Env) -> tuple[int, int]:
    """The flat observation's index of the torso's height and of the first of its quaternion's four dims (w, x, y, z).

    Found by matching the observation one step after a reset (where the state is no longer a round one) to
    ``qpos[2]`` and ``qpos[3:7]`` (the free joint's height and orientation).
    """
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
    flat = flat_observation(env.observation_space, obs)
    qpos = np.asarray(mujoco_agent(env).data.qpos, dtype=np.float64)
    height, quaternion = qpos[2], qpos[3:7]
    for start in range(len(flat) - 3):
        if np.allclose(flat[start : start + 4], quaternion, atol=1e-6) and start >= 1 and np.isclose(flat[start - 1], height):
            return start - 1, start
    raise ValueError("the torso's height and orientation quaternion (qpos[2:7]) are not in the observation")


def up_axis_z(quaternion: np.ndarray) -> np.ndarray:
    """The z component of the body's up axis for quaternions (w, x, y, z) along the last dim (not necessarily unit)."""
    w, x, y, z = np.moveaxis(quaternion, -1, 0)
    return (w**2 - x**2 - y**2 + z**2) / np.maximum(w**2 + x**2 + y**2 + z**2, 1e-12)


def upright_rows(
    windows: np.ndarray, lengths: np.ndarray, c: int, height_dim: int, first_step: int, block: int
) -> list[dict[str, float]]:
    """Per block of ``block`` env steps: the windows in it and their states' shares on the back and upright.

    :param windows: ``(n, c, obs_dim)`` states of each window, oldest first.
    :param lengths: ``(n,)`` valid steps of each window.
    :param c: the window length (env steps per window, to date the windows).
    :param height_dim: index of the torso's height; its quaternion follows.
    :param first_step: the env step of the first window.
    :param block: env steps per row.
    """
    valid = np.arange(windows.shape[1])[None, :] < lengths[:, None]
    up = up_axis_z(windows[:, :, height_dim + 1 : height_dim + 5])
    steps = first_step + c * np.arange(len(windows))
    rows = []
    for start in range(first_step - first_step % block, int(steps[-1]) + 1 if len(steps) else 0, block):
        inside = (steps >= start) & (steps < start + block)
        mask = valid[inside]
        if not mask.any():
            continue
        block_up = up[inside][mask]
        rows.append(
            {
                "step_from": start,
                "step_to": start + block,
                "windows": int(inside.sum()),
                "on_back": float(np.mean(block_up < 0.0)),
                "upright": float(np.mean(block_up > 0.5)),
                "torso_height": float(windows[inside][:, :, height_dim][mask].mean()),
            }
        )
    return rows


def random_episodes(env: gym.Env, episodes: int, seed: int = 0) -> list[dict[str, float]]:
    """Per episode of uniform random actions: its steps, the share of them with the agent on its back, whether it
    ended there.

    :param env: the env (a MuJoCo agent with a free joint).
    :param episodes: how many episodes.
    :param seed: the first episode's reset seed (the k-th: ``seed + k``) and the actions' seed.
    """
    env.action_space.seed(seed)
    rows = []
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        data, on_back, done = mujoco_agent(env).data, [], False
        while not done:
            *_, terminated, truncated, _ = env.step(env.action_space.sample())
            on_back.append(float(up_axis_z(np.asarray(data.qpos[3:7], dtype=np.float64))) < 0.0)
            done = terminated or truncated
        rows.append(
            {"episode": episode, "steps": len(on_back), "on_back": float(np.mean(on_back)), "ended_on_back": on_back[-1]}
        )
    return rows


def write_rows(path: str | None, fields: list[str], rows: list[dict[str, float]]) -> None:
    """The rows to the CSV at ``path`` (none: nothing)."""
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields)
            writer.writeheader()
            writer.writerows(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--buffer", help="a replay-buffer file of HIRO.save_replay_buffer")
    source.add_argument("--random-episodes", type=int, help="episodes of uniform random actions instead of a buffer")
    parser.add_argument("--seed", type=int, default=0, help="the random episodes' first reset seed and action seed")
    parser.add_argument("--env", required=True, help="the run's env ID")
    parser.add_argument("--gym-packages", nargs="*", default=[], help="modules to import first (that register --env)")
    parser.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="the run's env arguments")
    parser.add_argument("--block", type=int, default=25_000, help="env steps per row")
    parser.add_argument("--last-step", type=int, help="the step the buffer was saved at (for a buffer that has wrapped)")
    parser.add_argument("--out", help="also write the rows to this CSV")
    args = parser.parse_args()
    if args.block <= 0:
        parser.error(f"--block must be a positive number of steps, got {args.block}")
    if args.random_episodes is not None and args.random_episodes <= 0:
        parser.error(f"--random-episodes must be a positive number of episodes, got {args.random_episodes}")
    if args.buffer is not None and not os.path.isfile(args.buffer):
        parser.error(f"--buffer {args.buffer}: no such file")
    check_env_id(parser, "--env", args.env, args.gym_packages)
    try:
        env_kwargs = parse_key_values(args.env_kwargs, flag="--env-kwargs", of="an argument of the env")
    except ValueError as error:
        parser.error(str(error))
    try:
        env = gym.make(args.env, **env_kwargs)
        height_dim, _ = torso_dims(env)
    except (ValueError, TypeError, gym.error.Error) as error:  # TypeError: an argument the env does not take
        parser.error(f"--env {args.env}: {error}")
    if args.random_episodes is not None:
        rows = random_episodes(env, args.random_episodes, args.seed)
        env.close()
        ended = sum(bool(row["ended_on_back"]) for row in rows)
        share = float(np.mean([row["on_back"] for row in rows]))
        print(f"{len(rows)} episodes of random actions: {ended} ended on the back; {share:.2f} of their steps on it")
        write_rows(args.out, RANDOM_FIELDS, rows)
        return
    env.close()
    high = load_from_pkl(args.buffer)["high"]
    n = high.buffer_size if high.full else high.pos
    order = np.arange(n) if not high.full else (np.arange(n) + high.pos) % n  # oldest first
    obs_dim = high.window_observations.shape[-1]
    if obs_dim <= height_dim + 4:
        parser.error(f"--buffer {args.buffer}: its states have {obs_dim} dims; --env {args.env}'s have more")
    # the torso's height and quaternion only, before reordering: a full buffer's states are gigabytes
    torso = high.window_observations[:n, :, height_dim : height_dim + 5][order].astype(np.float64)
    lengths = high.window_lengths[order]
    first_step = 0 if not high.full else (args.last_step or 0) - high.c * n
    if high.full and args.last_step is None:
        parser.error("--last-step is needed for a buffer that has wrapped round (to date its windows)")
    rows = upright_rows(torso, lengths, high.c, 0, first_step, args.block)
    for row in rows:
        print(
            f"steps {row['step_from']}-{row['step_to']}: {row['windows']} windows, on its back {row['on_back']:.2f}, "
            f"upright {row['upright']:.2f}, torso height {row['torso_height']:.2f}"
        )
    write_rows(args.out, FIELDS, rows)


if __name__ == "__main__":
    main()
