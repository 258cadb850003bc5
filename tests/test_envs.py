"""Tests of sb3_hiro_envs: API conformance, determinism, geometry, physics of Push and Fall, targets, Gather."""

from __future__ import annotations

import os
import re
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sb3_hiro_envs
from sb3_hiro_envs.gather_env import APPLE, BOMB, GatherEnv, sensor_readings
from sb3_hiro_envs.maze_env import MazeEnv

ALL_IDS = sb3_hiro_envs.env_ids()
BASE_IDS = [env_id for env_id in ALL_IDS if "HIRO" not in env_id]
# Style advice of the checker, true of Gymnasium's own MuJoCo envs too: +-30 torques (the release's ant)
# and unbounded observations.
EXPECTED_WARNINGS = ("symmetric and normalized space", "is -infinity", "is infinity")


def _zero_steps(env: MazeEnv, n: int) -> None:
    for _ in range(n):
        env.step(np.zeros(env.action_space.shape))


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_check_env_passes_on_every_id(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.spec is not None and env.spec.max_episode_steps == 500
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    unexpected = [str(w.message) for w in caught if not any(text in str(w.message) for text in EXPECTED_WARNINGS)]
    assert unexpected == []
    env.close()


def test_hiro_ids_share_the_spec_of_the_plain_ids() -> None:
    for env_id in BASE_IDS:
        plain, hiro = gym.spec(env_id), gym.spec(env_id.replace("-v0", "HIRO-v0"))
        assert (plain.entry_point, plain.kwargs, plain.max_episode_steps) == (
            hiro.entry_point,
            hiro.kwargs,
            hiro.max_episode_steps,
        )


@pytest.mark.parametrize("env_id", BASE_IDS)
def test_seeding_is_deterministic(env_id: str) -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        observations = [obs]
        for _ in range(20):
            observations.append(env.step(env.action_space.sample())[0])
        return np.array(observations)

    np.testing.assert_array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


@pytest.mark.parametrize(
    ("env_id", "n_obs"),
    [("AntMaze-v0", 32), ("AntFall-v0", 33), ("PointMaze-v0", 9), ("PointFall-v0", 10), ("AntGather-v0", 50)],
)
def test_observation_layout(env_id: str, n_obs: int) -> None:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (n_obs,) == env.observation_space.shape
    unwrapped = env.unwrapped
    n_agent = unwrapped.agent.obs_dim
    n_qpos, n_qvel = unwrapped.agent.n_qpos_obs, unwrapped.agent.n_qvel_obs
    np.testing.assert_array_equal(obs[:n_qpos], unwrapped.data.qpos[:n_qpos])
    np.testing.assert_array_equal(obs[n_qpos:n_agent], unwrapped.data.qvel[:n_qvel])
    assert n_qpos == (15 if env_id.startswith("Ant") else 3)
    obs, *_ = env.step(env.action_space.sample())
    assert obs[n_agent] == pytest.approx(0.001)  # t * 0.001 after one step
    if "Gather" not in env_id:
        np.testing.assert_array_equal(obs[n_agent + 1 :], unwrapped.target)


@pytest.mark.parametrize("env_id", ["AntMaze-v0", "AntPush-v0", "AntFall-v0", "PointMaze-v0", "PointPush-v0", "PointFall-v0"])
def test_random_rollouts_never_end_inside_a_wall(env_id: str) -> None:
    env = gym.make(env_id)
    layout, size = env.unwrapped.layout, env.unwrapped.agent.cell_size
    env.reset(seed=0)
    env.action_space.seed(0)
    n_steps = 600 if env_id.startswith("Ant") else 5000
    for _ in range(n_steps):
        obs, _, _, truncated, info = env.step(env.action_space.sample())
        i, j = layout.cell_of(info["x_position"], info["y_position"], size)
        assert 0 <= i < layout.shape[0] and 0 <= j < layout.shape[1]
        assert not layout.wall_mask[i, j], (info["x_position"], info["y_position"])
        assert np.all(np.isfinite(obs))
        if truncated:
            env.reset()


def test_ant_stands_under_zero_action_and_survives_random_torques() -> None:
    env = MazeEnv("ant", "maze")
    env.reset(seed=0)
    _zero_steps(env, 100)
    # the release's soft contacts (solimp .8 .8 .01) let the feet sink a little: the torso rests at about 0.38
    assert 0.3 < env.data.qpos[2] < 0.8
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(300):
        obs, *_ = env.step(env.action_space.sample())
        assert 0.2 < obs[2] < 1.5 and np.abs(obs[15:29]).max() < 50


def test_ant_push_block_moves_when_pushed_and_blocks_the_corridor() -> None:
    env = MazeEnv("ant", "push")
    env.reset(seed=0)
    qpos, qvel = env.data.qpos.copy(), np.zeros(env.model.nv)
    # The block (cell (2, 2), centre (0, 8)) slides in x (qpos[15]) and y (qpos[16]); run the ant into it along +y.
    qpos[:3], qpos[15:] = (0.0, 2.8, 0.75), 0.0
    qvel[1] = 6.0
    env.set_state(qpos, qvel)
    _zero_steps(env, 30)
    assert env.data.qpos[16] > 0.2
    # Pushed forward into the corridor cell (3, 2), the block seals the way to the target (0, 19).
    qpos, qvel = env.data.qpos.copy(), np.zeros(env.model.nv)
    qpos[:3], qpos[15:] = (0.0, 8.0, 0.75), (0.0, 8.0)
    env.set_state(qpos, qvel)
    torso = env.model.body("torso").id
    for _ in range(60):
        env.data.xfrc_applied[torso, 1] = 20.0  # shove the ant (mass 0.9) towards the target
        env.step(np.zeros(8))
    assert env.data.qpos[1] < 12.5  # held at the block's face, y = 12
    assert env.data.qpos[16] < 8.5  # which the wall cell (4, 2) holds


def test_point_push_block_moves_when_pushed_and_blocks_the_corridor() -> None:
    env = MazeEnv("point", "push")
    env.reset(seed=0)
    env.data.qpos[:3] = (0.0, 1.0, np.pi / 2)  # below the block (centre (0, 4), half 2), facing +y
    for _ in range(40):
        env.step(np.array([1.0, 0.0]))
    # The block went forward until the wall cell (4, 2) stopped it: it now fills the corridor to the target.
    assert env.data.qpos[4] > 2.5
    assert env.data.qpos[1] < 6.5
    assert env.unwrapped._blocked(0.0, 5.0, 0.0, 9.0)


def _point_moves(env: MazeEnv, moves: list[tuple[float, int]]) -> None:
    """Walk the point at full speed: ``(heading, steps)`` pairs."""
    for heading, steps in moves:
        env.data.qpos[2] = heading
        for _ in range(steps):
            env.step(np.array([1.0, 0.0]))


def test_point_pushes_the_block_along_the_normal_of_the_face_it_crosses() -> None:
    # A point crossing the block's lower face moves it up (+y), as a contact would, however large the x share of
    # its move: a diagonal step from below once shoved the block sideways, out of the corridor, in one step.
    env = MazeEnv("point", "push")
    env.reset(seed=0)
    env.data.qpos[:3] = (0.5, 1.95, np.radians(30))
    _point_moves(env, [(np.radians(30), 1)])
    assert env.data.qpos[3] == pytest.approx(0.0)  # block x: unmoved
    assert env.data.qpos[4] == pytest.approx(0.05, abs=1e-6)  # block y: the face stays at the point
    _point_moves(env, [(np.pi / 2, 40)])
    assert env.data.qpos[1] < 6.5 and not env._get_info()["is_success"]  # the corridor is filled
    # The task's way: round the left of the block, push it right from its left face, then go up past it.
    env.reset(seed=0)
    _point_moves(env, [(np.pi, 20), (np.pi / 2, 20), (0.0, 25), (np.pi, 4), (np.pi / 2, 30)])
    assert env.data.qpos[3] > 2.5  # block pushed right, into the free cell
    assert env._get_info()["is_success"]


def test_point_collides_as_a_point_and_slips_past_a_block_pushed_part_of_the_way() -> None:
    # The point has no radius: a block pushed only 0.6 to the right leaves a gap on its left, and the point goes up
    # through it to the target (as documented in MazeEnv's docstring).
    env = MazeEnv("point", "push")
    env.reset(seed=0)
    env.data.qpos[:3] = (0.0, 0.0, 0.0)
    _point_moves(env, [(np.pi, 20), (np.pi / 2, 20), (0.0, 13)])
    assert env.data.qpos[3] == pytest.approx(0.6, abs=1e-6)  # block x, pushed by the last 3 steps
    _point_moves(env, [(np.pi, 1), (np.pi / 2, 25)])
    assert env.data.qpos[3] == pytest.approx(0.6, abs=1e-6) and env.data.qpos[1] > 8.5
    assert env._get_info()["is_success"]


@pytest.mark.parametrize("layout", ["push", "fall"])
def test_point_random_walks_never_enter_a_block_and_push_it_along_one_axis(layout: str) -> None:
    env = MazeEnv("point", layout)
    rng = np.random.default_rng(0)
    pushes = 0
    for episode in range(40):
        env.reset(seed=episode)
        (block,) = env._blocks
        env.data.qpos[2] = np.pi / 2 + rng.uniform(-1.0, 1.0)  # towards the block, more or less
        for _ in range(300):
            before = np.array(block.center(env.data.qpos))
            env.step(np.array([rng.uniform(0.3, 1.0), rng.uniform(-0.25, 0.25)]))
            qpos = env.data.qpos
            after = np.array(block.center(qpos))
            moved = np.abs(after - before) > 1e-9
            assert moved.sum() <= 1, f"episode {episode}: the block moved along x and y in one step"
            pushes += int(moved.any())
            inside = np.all(np.abs(qpos[:2] - after) < block.half - 1e-6)
            assert block.fallen(qpos) or not inside, f"episode {episode}: the point is inside the block"
    assert pushes > 100  # the walks do push the block


def test_ant_fall_starts_on_the_platform_and_falls_into_the_chasm() -> None:
    env = MazeEnv("ant", "fall")
    env.reset(seed=0)
    assert env.data.qpos[2] == pytest.approx(4.75, abs=0.1)
    _zero_steps(env, 50)
    assert 4.3 < env.data.qpos[2] < 4.9  # stands on the platform
    qpos, qvel = env.data.qpos.copy(), np.zeros(env.model.nv)
    qpos[:3] = (0.0, 16.0, 4.75)  # over the chasm cell (3, 1)
    env.set_state(qpos, qvel)
    _zero_steps(env, 30)
    assert env.data.qpos[2] < 1.0


def test_ant_fall_block_drops_into_the_chasm_flush_with_the_platform() -> None:
    env = MazeEnv("ant", "fall")
    env.reset(seed=0)
    qpos, qvel = env.data.qpos.copy(), np.zeros(env.model.nv)
    qpos[15] = 8.0  # slide the block (y, z slides: qpos[15], qpos[16]) to its y limit, over the chasm
    env.set_state(qpos, qvel)
    _zero_steps(env, 40)
    block = env.model.body("movable_2_2").id
    top = env.data.xpos[block][2] + env.model.geom("movable_2_2_geom").size[2]
    assert env.data.qpos[16] == pytest.approx(-4.0, abs=0.05)
    assert top == pytest.approx(4.0, abs=0.05)


def test_point_fall_chasm_stops_the_point_until_the_block_fills_it() -> None:
    env = MazeEnv("point", "fall")
    env.reset(seed=0)
    env.data.qpos[:3] = (0.0, 0.0, np.pi / 2)
    for _ in range(60):
        env.step(np.array([1.0, 0.0]))
    assert env.data.qpos[1] < 6.0  # the chasm row is y in [6, 10]
    env.data.qpos[:3] = (4.0, 1.0, np.pi / 2)  # below the block (centre (4, 4)), facing +y
    for _ in range(60):
        _, _, _, _, info = env.step(np.array([1.0, 0.0]))
    assert env.data.qpos[4] == pytest.approx(-2.0)  # the block dropped
    assert info["y_position"] > 10.0  # and the point walked over it


@pytest.mark.parametrize(
    ("agent", "layout", "position", "target"),
    [
        ("ant", "maze", (0.0, 0.0, 0.55), (0.0, 16.0)),
        ("ant", "maze", (0.0, 12.0, 0.55), (0.0, 16.0)),
        ("ant", "push", (3.0, 15.0, 0.55), (0.0, 19.0)),
        ("ant", "fall", (0.0, 0.0, 4.5), (0.0, 27.0, 4.5)),
        ("point", "maze", (0.0, 6.0, 0.5), (0.0, 8.0)),
        ("point", "fall", (2.0, 2.0, 2.5), (0.0, 13.5, 2.25)),
    ],
)
def test_eval_target_reward_and_success_at_known_positions(agent: str, layout: str, position: tuple, target: tuple) -> None:
    env = MazeEnv(agent, layout, evaluate=True)
    env.reset(seed=0)
    np.testing.assert_allclose(env.target, target)
    env.data.qpos[:2] = position[:2]
    if agent == "ant":
        env.data.qpos[2] = position[2]
    info = env._get_info()
    expected = float(np.linalg.norm(np.array(position[: len(target)]) - np.array(target)))
    assert info["distance"] == pytest.approx(expected)
    assert info["is_success"] == (expected < 5.0 * env.agent.cell_size / 8)
    assert info["x_position"] == position[0] and info["y_position"] == position[1]
    # The reward of a step is minus the distance after it (the point stands still under a zero action).
    if agent == "point":
        _, reward, *_ = env.step(np.zeros(2))
        assert reward == pytest.approx(-expected)


def test_training_targets_follow_the_paper_and_the_release() -> None:
    maze = MazeEnv("ant", "maze")
    targets = np.array([maze.reset(seed=seed)[0][30:] for seed in range(50)])
    assert targets.min() >= -4 and targets.max() <= 20 and targets.std() > 3
    push = MazeEnv("ant", "push")
    np.testing.assert_array_equal(push.reset(seed=0)[0][30:], (0.0, 19.0))
    multi = MazeEnv("ant", "push", multi_target=True)
    targets = np.array([multi.reset(seed=seed)[0][30:] for seed in range(50)])
    assert targets[:, 0].min() >= -16 and targets[:, 0].max() <= 16 and targets[:, 0].std() > 4
    point = MazeEnv("point", "maze")
    targets = np.array([point.reset(seed=seed)[0][7:] for seed in range(50)])
    assert targets.min() >= -2 and targets.max() <= 10
    fixed = MazeEnv("ant", "fall", target=(4.0, 20.0, 4.5))
    np.testing.assert_array_equal(fixed.reset(seed=0)[0][30:], (4.0, 20.0, 4.5))


@pytest.mark.parametrize("env_id", BASE_IDS)
def test_hiro_goal_spec_contract(env_id: str) -> None:
    env = gym.make(env_id)
    spec = env.get_wrapper_attr("hiro_goal_spec")
    assert set(spec) == {"goal_indices", "goal_half_range", "hidden_indices", "zeroed_indices", "presets", "default_preset"}
    assert spec["default_preset"] == "full" and set(spec["presets"]) == {"full", "xy"}
    assert spec["goal_indices"] == spec["presets"]["full"]["goal_indices"]
    assert spec["zeroed_indices"] == (0, 1) and spec["presets"]["xy"]["goal_indices"] == (0, 1)
    for preset in spec["presets"].values():
        assert len(preset["goal_indices"]) == len(preset["goal_half_range"])
    n_obs = env.observation_space.shape[0]
    if env_id.startswith("Ant"):
        assert spec["goal_indices"] == tuple(range(15))
        assert spec["goal_half_range"] == (10, 10, 0.5, 1, 1, 1, 1, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3, 0.5, 0.3)
        assert spec["presets"]["xy"]["goal_half_range"] == (10.0, 10.0)
    else:
        assert spec["goal_indices"] == (0, 1) and spec["goal_half_range"] == (5.0, 5.0)
    assert spec["hidden_indices"] == tuple(range(n_obs - (20 if "Gather" in env_id else 3 if "Fall" in env_id else 2), n_obs))


def test_gather_counts_apples_and_bombs() -> None:
    env = GatherEnv()
    env.reset(seed=0)
    assert len(env.objects) == 16 and env.kinds.tolist() == [APPLE] * 8 + [BOMB] * 8
    assert np.all(np.abs(env.objects) <= 10) and np.all(np.linalg.norm(env.objects, axis=1) >= 2)
    apple, bomb = env.objects[0], env.objects[8]
    env.data.qpos[:2] = apple
    _, reward, terminated, _, info = env.step(np.zeros(8))
    assert reward == 1.0 and info["apples"] == 1 and info["bombs"] == 0 and not terminated
    _, reward, _, _, info = env.step(np.zeros(8))
    assert reward == 0.0 and info["apples"] == 1  # an apple is collected once
    env.data.qpos[:2] = bomb
    _, reward, _, _, info = env.step(np.zeros(8))
    assert reward == -1.0 and info["apples"] == 1 and info["bombs"] == 1
    assert np.flatnonzero(~env.alive).tolist() == [0, 8]  # the collected ones
    env.alive[:] = False  # a copy: the env's own record is not written through it
    assert env.alive.sum() == 14


def test_gather_ends_when_the_ant_falls() -> None:
    env = GatherEnv(dying_cost=-10.0)
    env.reset(seed=0)
    env.data.qpos[2] = 1.5  # torso above the healthy range (0.2, 1.0)
    _, reward, terminated, _, _ = env.step(np.zeros(8))
    assert terminated and reward == -10.0


def test_gather_sensor_bins_are_relative_to_the_heading() -> None:
    objects = np.array([[3.0, 0.0], [0.0, 3.0], [5.0, 0.0], [0.0, 7.0]])
    kinds = np.array([APPLE, BOMB, APPLE, APPLE])
    apples, bombs = sensor_readings((0.0, 0.0), 0.0, objects, kinds, n_bins=4, sensor_range=6.0, sensor_span=2 * np.pi)
    # Bins of pi/2 from -pi: angle 0 -> bin 2, angle pi/2 -> bin 3; the closer apple wins; (0, 7) is out of range.
    np.testing.assert_allclose(apples, [0, 0, 0.5, 0])
    np.testing.assert_allclose(bombs, [0, 0, 0, 0.5])
    apples, _ = sensor_readings((0.0, 0.0), np.pi / 2, objects, kinds, n_bins=4, sensor_range=6.0, sensor_span=2 * np.pi)
    np.testing.assert_allclose(apples, [0, 0.5, 0, 0])  # facing +y, the apple at +x is to the right


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"layout": "spiral"}, "layout='spiral'"),
        ({"agent": "humanoid"}, "agent='humanoid'"),
        ({"target": (100.0, 0.0)}, "target=(100.0, 0.0)"),
        ({"layout": "fall", "target": (0.0, 16.0)}, "target=(0.0, 16.0)"),
        ({"render_mode": "ascii"}, "render_mode='ascii'"),
        ({"reset_noise_scale": -0.1}, "reset_noise_scale=-0.1"),
        ({"reset_noise_scale": "small"}, "reset_noise_scale='small'"),
        ({"width": 0}, "width=0"),
        ({"height": 64.5}, "height=64.5"),
        ({"camera_name": "side"}, "camera_name='side'"),
    ],
)
def test_bad_input_gets_a_clear_error(kwargs: dict, argument: str) -> None:
    with pytest.raises(ValueError, match="choose|allowed|must be") as error:
        MazeEnv(**kwargs)
    assert argument in str(error.value)


def test_bad_gather_and_subgoal_input_gets_a_clear_error() -> None:
    with pytest.raises(ValueError, match="render_mode='video'"):
        GatherEnv(render_mode="video")
    with pytest.raises(ValueError, match="n_apples=95"):
        GatherEnv(n_apples=95)
    for kwargs, argument in (
        ({"activity_range": -3}, "activity_range=-3 must be a number >= 2"),
        ({"catch_range": 0}, "catch_range=0 must be a number > 0"),
        ({"sensor_span": "wide"}, "sensor_span='wide' must be a number > 0"),
        ({"robot_object_spacing": -1.0}, "robot_object_spacing=-1.0 must be a number >= 0"),
        ({"healthy_z_range": (1.0, 0.2)}, r"healthy_z_range=\(1.0, 0.2\) must be \(low, high\)"),
        ({"n_bins": 2.5}, "n_bins=2.5 must be an integer >= 1"),
        ({"reset_noise_scale": float("nan")}, "reset_noise_scale=nan"),
    ):
        with pytest.raises(ValueError, match=argument):
            GatherEnv(**kwargs)
    env = MazeEnv()
    with pytest.raises(ValueError, match="position="):
        env.set_subgoal(np.zeros(4))


@pytest.mark.parametrize("env_id", BASE_IDS)
def test_an_action_of_another_shape_or_not_finite_is_a_clear_error(env_id: str) -> None:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    n = env.action_space.shape[0]
    qpos = env.data.qpos.copy()
    for action in (np.zeros(n + 3), np.zeros(1), 0.0, np.zeros((1, n))):
        message = rf"action of shape {re.escape(str(np.shape(action)))} for an action space of shape \({n},\)"
        with pytest.raises(ValueError, match=message):
            env.step(action)
    for bad in (np.nan, np.inf):
        action = np.zeros(n)
        action[-1] = bad
        with pytest.raises(ValueError, match=r"has a non-finite entry \(NaN or inf\); actions must be finite"):
            env.step(action)
    np.testing.assert_array_equal(env.data.qpos, qpos)  # nothing was simulated
    env.step(np.zeros(n, dtype=np.float32))
    env.step([0.0] * n)


def test_construction_is_fast() -> None:
    import time

    for env_id in BASE_IDS:
        start = time.perf_counter()
        gym.make(env_id).reset(seed=0)
        assert time.perf_counter() - start < 1.0


def test_processes_that_exit_without_cleanup_leave_no_temp_folders(tmp_path) -> None:
    # SubprocVecEnv workers end with os._exit and runs are stopped by signals: neither runs atexit, so the
    # MJCF files live in one folder per user, shared by every process, and not in a new folder per process.
    import subprocess

    code = "import os, gymnasium as gym, sb3_hiro_envs; gym.make('{}').reset(seed=0); os._exit(0)"
    for env_id in ("PointMaze-v0", "PointMaze-v0", "AntGather-v0"):
        subprocess.run([sys.executable, "-c", code.format(env_id)], check=True, env={**os.environ, "TMPDIR": str(tmp_path)})
    (folder,) = tmp_path.iterdir()
    assert folder.name == f"sb3_hiro_envs-{os.getuid()}"
    assert oct(folder.stat().st_mode & 0o777) == oct(0o700)
    assert len(list(folder.glob("*.xml"))) == 2
    assert not list(folder.glob("*.tmp"))


def test_a_shared_folder_others_may_write_to_is_not_used(tmp_path, monkeypatch) -> None:
    from sb3_hiro_envs import core

    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    shared = tmp_path / f"sb3_hiro_envs-{os.getuid()}"
    assert core._shared_xml_dir() == str(shared)
    shared.chmod(0o777)
    assert core._shared_xml_dir() is None
    shared.rmdir()
    shared.symlink_to(tmp_path)
    assert core._shared_xml_dir() is None


def _gl_works() -> bool:
    try:
        env = MazeEnv("point", "maze", render_mode="rgb_array", width=32, height=32)
        env.reset(seed=0)
        env.render()
        env.close()
        return True
    except Exception:
        return False


@pytest.mark.skipif(not os.environ.get("MUJOCO_GL") and not _gl_works(), reason="no OpenGL backend (set MUJOCO_GL=egl)")
@pytest.mark.parametrize(
    ("env_id", "subgoal"), [("AntMaze-v0", (4.0, 0.0)), ("PointFall-v0", (0.0, 4.0)), ("AntGather-v0", (4.0, 4.0))]
)
def test_rgb_array_render_shows_subgoal(env_id: str, subgoal: tuple[float, float]) -> None:
    env = gym.make(env_id, render_mode="rgb_array", width=96, height=96)
    env.reset(seed=0)
    plain = env.render()
    assert plain.shape == (96, 96, 3) and plain.dtype == np.uint8
    env.unwrapped.set_subgoal(np.array(subgoal))
    with_subgoal = env.render()
    assert not np.array_equal(plain, with_subgoal)  # the marker is drawn where it was put
    env.unwrapped.set_subgoal(None)
    np.testing.assert_array_equal(env.render(), plain)
    env.close()


def test_ant_contacts_are_the_releases() -> None:
    """The release's ant.xml sets the default geom's solref ".02 1" and solimp ".8 .8 .01": softer than MuJoCo's default."""
    env = MazeEnv("ant", "maze")
    model = env.model
    for name in ("torso_geom", "left_ankle_geom", "fourth_ankle_geom"):
        geom = model.geom(name).id
        np.testing.assert_allclose(model.geom_solref[geom], [0.02, 1.0])
        np.testing.assert_allclose(model.geom_solimp[geom][:3], [0.8, 0.8, 0.01])
    assert model.opt.timestep == 0.02
    np.testing.assert_allclose(model.actuator_ctrlrange, np.tile([-30.0, 30.0], (8, 1)))
    np.testing.assert_allclose(model.actuator_gear[:, 0], 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"evaluate": True, "target": (0.0, 16.0)}, "evaluate=True sets the task's evaluation target"),
        ({"evaluate": "yes"}, "evaluate='yes' must be True or False"),
        ({"multi_target": 1}, "multi_target=1 must be True or False"),
        ({"target": (8.0, 8.0)}, r"inside a wall .* \(cell row 2, column 2\)"),
        ({"target": (-8.0, 0.0)}, "inside a wall"),
    ],
)
def test_maze_env_arguments_get_clear_errors(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("AntMaze-v0", **kwargs)


def test_a_target_in_a_free_cell_or_on_a_block_is_accepted() -> None:
    assert gym.make("AntMaze-v0", target=(8.0, 16.0)).unwrapped._fixed_target is not None
    assert gym.make("PointPush-v0", target=(0.0, 4.0)).unwrapped._fixed_target is not None  # the movable block's cell


def test_human_rendering_without_a_display_is_a_python_error(monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    for env_id in ("PointMaze-v0", "AntGather-v0"):
        with pytest.raises(RuntimeError, match=r"render_mode='rgb_array' with MUJOCO_GL=egl"):
            gym.make(env_id, render_mode="human")
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    if sys.platform.startswith("linux"):
        with pytest.raises(RuntimeError, match="no display"):
            gym.make("PointMaze-v0", render_mode="human")


def test_gymnasium_ants_gear_by_wrapper_and_by_xml_file_are_the_same_ant() -> None:
    """``ActuatorGear`` and ``gymnasium_ant_xml`` give Gymnasium-Robotics' ant the release's torques (gear 30 on
    controls in [-1, 1]) the same way: the same model gear, the same states under the same actions."""
    pytest.importorskip("gymnasium_robotics")
    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro_envs.robotics import RELEASE_ANT_GEAR, ActuatorGear, gymnasium_ant_xml, mujoco_model

    import_gym_packages(["gymnasium_robotics"])
    xml = gymnasium_ant_xml()
    assert xml == gymnasium_ant_xml(30) and open(xml).read().count('gear="30"') == 8
    plain = gym.make("AntMaze_UMaze-v5")
    assert mujoco_model(plain).actuator_gear[:, 0].tolist() == [150.0] * 8
    wrapped, by_file = ActuatorGear(gym.make("AntMaze_UMaze-v5")), gym.make("AntMaze_UMaze-v5", xml_file=xml)
    for env in (wrapped, by_file):
        assert mujoco_model(env).actuator_gear[:, 0].tolist() == [RELEASE_ANT_GEAR] * 8
        assert env.action_space == plain.action_space
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 8)).astype(np.float32)
    paths = []
    for env in (wrapped, by_file, plain):
        obs, _ = env.reset(seed=3)
        states = [obs["observation"]]
        for action in actions:
            obs, *_ = env.step(action)
            states.append(obs["observation"])
        paths.append(np.array(states))
    np.testing.assert_allclose(paths[0], paths[1], atol=1e-9)
    assert not np.allclose(paths[0], paths[2])  # gear 150 moves the ant otherwise
    assert mujoco_model(ActuatorGear(gym.make("AntMaze_UMaze-v5"), gear=75)).actuator_gear[0, 0] == 75.0


def test_the_releases_ant_in_gymnasium_robotics_maze_moves_as_this_packages_ant() -> None:
    """``release_ant_xml`` in ``AntMaze_UMaze-v5``: dt 0.1, actions in [-30, 30], and from the same state (the
    world shifted in x, y) the same actions move its ant as they move AntMaze-v0's, until a wall is near."""
    pytest.importorskip("gymnasium_robotics")
    import mujoco

    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro_envs.robotics import mujoco_agent, release_ant_xml

    import_gym_packages(["gymnasium_robotics"])
    robotics, own = gym.make("AntMaze_UMaze-v5", xml_file=release_ant_xml()), gym.make("AntMaze-v0")
    robotics.reset(seed=0)
    own.reset(seed=0)
    agent, theirs = mujoco_agent(robotics), own.unwrapped.data
    assert agent.dt == pytest.approx(0.1) and robotics.action_space == own.action_space
    agent.data.qpos[2:15], agent.data.qvel[:14] = theirs.qpos[2:15], theirs.qvel[:14]
    mujoco.mj_forward(agent.model, agent.data)
    start_robotics, start_own = agent.data.qpos[:2].copy(), theirs.qpos[:2].copy()
    for action in np.random.default_rng(1).uniform(-30, 30, (10, 8)).astype(np.float32):
        robotics.step(action)
        own.step(action)
        np.testing.assert_allclose(agent.data.qpos[:2] - start_robotics, theirs.qpos[:2] - start_own, atol=1e-9)
        np.testing.assert_allclose(agent.data.qpos[2:15], theirs.qpos[2:15], atol=1e-9)
        np.testing.assert_allclose(agent.data.qvel[:14], theirs.qvel[:14], atol=1e-9)


def test_release_ant_wrapper_and_xml_file_are_the_same_ant() -> None:
    """``ReleaseAnt`` (actions in [-1, 1]) and ``release_ant_xml`` (actions in [-30, 30]) give the maze the same
    ant: bit for bit the same observations under the same torques; a step of 0.1 s, the video at its speed."""
    pytest.importorskip("gymnasium_robotics")
    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro_envs.robotics import ReleaseAnt, mujoco_agent, mujoco_model, release_ant_xml

    import_gym_packages(["gymnasium_robotics"])
    plain = gym.make("AntMaze_UMaze-v5")
    wrapped, by_file = ReleaseAnt(gym.make("AntMaze_UMaze-v5")), gym.make("AntMaze_UMaze-v5", xml_file=release_ant_xml())
    assert wrapped.action_space == plain.action_space and by_file.action_space.high.tolist() == [30.0] * 8
    assert mujoco_agent(wrapped).dt == pytest.approx(0.1) and wrapped.metadata["render_fps"] == 10
    np.testing.assert_allclose(mujoco_model(wrapped).geom_solimp, mujoco_model(by_file).geom_solimp)
    actions = (np.random.default_rng(0).integers(-64, 65, (100, 8)) / 64).astype(np.float32)  # x 30 exact
    paths = []
    for env, scale in ((wrapped, 1.0), (by_file, 30.0), (plain, 1.0)):
        obs, _ = env.reset(seed=3)
        states = [obs["observation"]]
        for action in actions:
            obs, *_ = env.step(action * np.float32(scale))
            states.append(obs["observation"])
        paths.append(np.array(states))
    np.testing.assert_array_equal(paths[0], paths[1])
    assert not np.allclose(paths[0], paths[2])


def test_release_ant_refuses_an_env_that_is_not_gymnasiums_ant() -> None:
    pytest.importorskip("gymnasium_robotics")
    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro_envs.robotics import ReleaseAnt

    import_gym_packages(["gymnasium_robotics"])
    with pytest.raises(ValueError, match=r"ReleaseAnt needs Gymnasium's ant, .* PointMaze_UMaze-v3's 2 actuators drive"):
        ReleaseAnt(gym.make("PointMaze_UMaze-v3"))
    with pytest.raises(ValueError, match="Pendulum-v1 is not a MuJoCo env"):
        ReleaseAnt(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match=r"controls are in \[-1, 1\]; AntMaze-v0's are in \[\[-30.0, 30.0\]"):
        ReleaseAnt(gym.make("AntMaze-v0"))  # the release's ant already: gear 30 would give torques of ±900


@pytest.mark.parametrize("wrapper", ["ReleaseAnt", "ActuatorGear", "SuccessInfo"])
def test_the_packages_wrappers_pass_the_env_checker_and_are_made_again_from_the_spec(wrapper: str) -> None:
    """Each wrapper records its arguments (Gymnasium's ``RecordConstructorArgs``): the env checker, which makes
    the env again from its spec, passes, and ``gym.make(env.spec)`` gives the same wrapped ant."""
    pytest.importorskip("gymnasium_robotics")
    from gymnasium.utils.env_checker import check_env

    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro.dict_obs import SuccessInfo
    from sb3_hiro_envs.robotics import ActuatorGear, ReleaseAnt, mujoco_model

    import_gym_packages(["gymnasium_robotics"])
    make = {"ReleaseAnt": ReleaseAnt, "ActuatorGear": lambda env: ActuatorGear(env, gear=40), "SuccessInfo": SuccessInfo}
    env = make[wrapper](gym.make("AntMaze_UMaze-v5"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker's warnings on infinite bounds and on a wrapped env
        check_env(env, skip_render_check=True)
    again = gym.make(env.spec)
    assert [spec.name for spec in again.spec.additional_wrappers][-1] == wrapper
    for attribute in ("actuator_gear", "geom_solimp"):
        np.testing.assert_array_equal(getattr(mujoco_model(again), attribute), getattr(mujoco_model(env), attribute))
    assert mujoco_model(again).opt.timestep == mujoco_model(env).opt.timestep


@pytest.mark.parametrize("gear", [0, -30, float("nan"), float("inf"), "30", True, None])
def test_a_gear_that_is_not_a_positive_number_is_refused_by_name(gear) -> None:
    from sb3_hiro_envs.robotics import ActuatorGear, gymnasium_ant_xml

    with pytest.raises(ValueError, match=r"gear must be a positive finite number .*got"):
        gymnasium_ant_xml(gear)
    with pytest.raises(ValueError, match=r"gear must be a positive finite number"):
        ActuatorGear(gym.make("AntMaze-v0"), gear=gear)


def test_actuator_gear_on_an_env_without_actuators_is_a_clear_error() -> None:
    from sb3_hiro_envs.robotics import ActuatorGear

    with pytest.raises(ValueError, match="Pendulum-v1 is not a MuJoCo env"):
        ActuatorGear(gym.make("Pendulum-v1"))


def test_actuator_gear_as_rl_zoo3s_env_wrapper() -> None:
    """The hyperparameters' line that docs/envs.md gives builds the wrapper through rl-zoo3's own reader."""
    pytest.importorskip("gymnasium_robotics")
    pytest.importorskip("rl_zoo3")
    import yaml
    from rl_zoo3.utils import get_wrapper_class

    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro_envs.robotics import mujoco_model

    import_gym_packages(["gymnasium_robotics"])
    docs = (Path(__file__).resolve().parents[1] / "docs" / "envs.md").read_text()
    (line,) = re.findall(r"`(env_wrapper: [^`]*ActuatorGear[^`]*)`", docs)
    wrapper = get_wrapper_class(yaml.safe_load(line))
    env = wrapper(gym.make("AntMaze_UMaze-v5"))
    assert mujoco_model(env).actuator_gear[:, 0].tolist() == [30.0] * 8
    (line,) = re.findall(r"`(env_wrapper: [^`]*ReleaseAnt[^`]*)`", docs)
    env = get_wrapper_class(yaml.safe_load(line))(gym.make("AntMaze_UMaze-v5"))
    assert mujoco_model(env).opt.timestep == 0.02 and mujoco_model(env).actuator_gear[:, 0].tolist() == [30.0] * 8
