"""The learning benchmark's rows stay valid HIRO settings, and its ``--set`` overrides parse."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import sb3_hiro_envs  # noqa: F401  (registers the envs)
from sb3_hiro import HIRO
from sb3_hiro.cli import parse_key_values

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def learning() -> ModuleType:
    spec = importlib.util.spec_from_file_location("learning_benchmark", ROOT / "benchmarks" / "learning.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _benchmark(name: str) -> ModuleType:
    """benchmarks/<name>.py (e.g. ``analysis/swap_levels``), loaded as a module."""
    spec = importlib.util.spec_from_file_location(name.replace("/", "."), ROOT / "benchmarks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def training_episodes() -> ModuleType:
    return _benchmark("analysis/training_episodes")


@pytest.fixture(scope="module")
def swap() -> ModuleType:
    return _benchmark("analysis/swap_levels")


def test_trajectory_figure_draws_a_pushed_block_where_the_episode_left_it() -> None:
    import gymnasium as gym

    from sb3_hiro.trajectories import block_footprints

    env = gym.make("PointPush-v0", evaluate=True)
    env.reset(seed=0)
    ((x, y, half_x, half_y),) = block_footprints(env)
    assert (x, y, half_x, half_y) == pytest.approx((0.0, 4.0, 2.0, 2.0))
    (block,) = env.unwrapped._blocks
    env.unwrapped.data.qpos[block.qpos_adr[0]] = 1.5  # the block's x slide: pushed 1.5 to the right
    ((x, y, _, _),) = block_footprints(env)
    assert (x, y) == pytest.approx((1.5, 4.0))
    env.close()


def test_trajectory_figure_of_gather_marks_the_objects_the_episode_collected() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_hiro import HIRO
    from sb3_hiro.evaluation import make_env
    from sb3_hiro.trajectories import draw_episode, rollout

    env = make_env("AntGather-v0", evaluation=True)
    model = HIRO("MlpPolicy", env, buffer_size=100, high_buffer_size=10, seed=0)
    result = rollout(model, env, seed=3)
    objects = result["objects"]
    assert objects.shape == (16, 4) and objects[:, 2].tolist() == [0] * 8 + [1] * 8  # x, y, kind, collected
    np.testing.assert_array_equal(objects[:, 3].astype(bool), ~env.unwrapped.alive)
    assert result["blocks"] == [] and len(result["positions"]) >= 2
    fig, ax = plt.subplots()
    assert draw_episode(ax, model, env, 3, "AntGather-v0") is None  # no target: no success to report
    assert ax.get_title().startswith("AntGather-v0: ") and "apple" in ax.get_title() and "bomb" in ax.get_title()
    plt.close(fig)
    env.close()


def test_trajectory_figure_of_a_gymnasium_robotics_maze() -> None:
    pytest.importorskip("gymnasium_robotics")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_hiro import HIRO
    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro.evaluation import make_env
    from sb3_hiro.trajectories import draw_episode, rollout

    import_gym_packages(["gymnasium_robotics"])
    env = make_env("PointMaze_UMaze-v3", evaluation=True)
    model = HIRO("MultiInputPolicy", env, buffer_size=100, high_buffer_size=10, seed=0)
    first, _ = env.reset(seed=5)
    result = rollout(model, env, seed=5)
    np.testing.assert_allclose(result["positions"][0], first["achieved_goal"])  # x, y from the Dict's achieved_goal
    np.testing.assert_allclose(result["target"], first["desired_goal"])
    assert result["subgoals"].shape[1] == 2 and result["blocks"] == []
    fig, ax = plt.subplots()
    assert draw_episode(ax, model, env, 5, "PointMaze_UMaze-v3") in (True, False)
    walls = sum(cell == 1 for row in env.unwrapped.maze.maze_map for cell in row)
    assert len(ax.patches) == walls
    plt.close(fig)
    env.close()


@pytest.mark.parametrize("success", [True, False])
def test_trajectory_figure_reads_the_success_of_a_bare_gymnasium_robotics_env(success: bool) -> None:
    pytest.importorskip("gymnasium_robotics")
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_hiro import HIRO
    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro.trajectories import draw_episode

    class Reports(gym.Wrapper):  # Gymnasium-Robotics' own key, no SuccessInfo
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            assert "is_success" not in info
            return obs, reward, terminated, truncated, {**info, "success": success}

    import_gym_packages(["gymnasium_robotics"])
    env = Reports(gym.make("PointMaze_UMaze-v3", max_episode_steps=20))
    model = HIRO("MultiInputPolicy", env, buffer_size=100, high_buffer_size=10, seed=0)
    fig, ax = plt.subplots()
    assert draw_episode(ax, model, env, 5, "bare") is success
    assert ax.get_title() == f"bare: {'success' if success else 'no success'}"
    plt.close(fig)
    env.close()


def test_trajectory_figure_of_an_env_without_success_is_refused() -> None:
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_hiro import HIRO
    from sb3_hiro.trajectories import draw_episode

    class Silent(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, {key: value for key, value in info.items() if key != "is_success"}

    env = Silent(gym.make("PointMaze-v0", max_episode_steps=20))
    model = HIRO("MlpPolicy", env, buffer_size=100, high_buffer_size=10, seed=0)
    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match=r"'PointMaze-v0'.*no success"):
        draw_episode(ax, model, env, 5, "silent")
    plt.close(fig)
    env.close()


@pytest.mark.parametrize(("env_id", "packages"), [("AntGather-v0", []), ("PointMaze_UMaze-v3", ["gymnasium_robotics"])])
def test_plot_trajectories_draws_gather_and_robotics_mazes(env_id: str, packages: list[str], tmp_path: Path) -> None:
    from sb3_hiro import HIRO
    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro.evaluation import make_env

    for package in packages:
        pytest.importorskip(package)
    import_gym_packages(packages)
    env = make_env(env_id)
    policy = "MultiInputPolicy" if packages else "MlpPolicy"
    HIRO(policy, env, buffer_size=100, high_buffer_size=10, seed=0).save(tmp_path / "model.zip")
    extra = ["--gym-packages", *packages] if packages else []
    args = ["--model", str(tmp_path / "model.zip"), "--env", env_id, "--out", str(tmp_path / "t.png"), *extra]
    result = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "analysis" / "plot_trajectories.py"), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert (tmp_path / "t.png").stat().st_size > 0


def test_trajectory_figure_refuses_an_env_it_cannot_draw_by_name() -> None:
    import gymnasium as gym

    from sb3_hiro.trajectories import rollout

    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match="'Pendulum-v1'.*Gymnasium-Robotics' mazes; this env is none of them"):
        rollout(None, env, seed=0)  # type: ignore[arg-type]
    env.close()


def test_every_hiro_row_builds_on_pointmaze(learning: ModuleType) -> None:
    params = {**learning.hiro_hyperparams("PointMaze-v0"), "buffer_size": 1000, "high_buffer_size": 1000}
    for algo, row in learning.ALGOS.items():
        if algo == "td3":
            continue
        model = HIRO("MlpPolicy", gym.make("PointMaze-v0"), **{**params, **row})
        for key, value in row.items():
            assert getattr(model, key) == value, (algo, key)


def test_the_packaged_point_entry_is_the_earlier_one_with_the_peer_settings(learning: ModuleType) -> None:
    """
    hiro.yml's Point entry is what the Point runs at scale trained (benchmarks/point_at_scale.sh: the earlier
    entry, benchmarks/hiro_point_150k.yml, with the peer's settings of benchmarks/peer_settings.sh over it),
    so a run of the packaged entry is the same run as theirs.
    """
    import shlex

    script = ROOT / "benchmarks" / "peer_settings.sh"
    printed = subprocess.run(
        ["bash", "-c", f'source "{script}"; printf "%s\\n" "$PEER_EXPLORATION $PEER_OTHERS $PEER_NETS"'],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    overrides = parse_key_values(shlex.split(printed))
    assert {"policy_kwargs", "train_freq", "gamma", "exploration_noise"} <= set(overrides)
    earlier = learning.hiro_hyperparams("PointMaze-v0", ROOT / "benchmarks" / "hiro_point_150k.yml")
    packaged = learning.hiro_hyperparams("PointMaze-v0")
    assert packaged != earlier
    for env_id in ("PointMaze-v0", "PointPush-v0", "PointFall-v0", "PointFallHIRO-v0"):
        assert learning.hiro_hyperparams(env_id) == packaged
    at_scale, at_scale_keys = learning.make_model("hiro", gym.make("PointMaze-v0"), earlier, overrides, seed=3)
    model, keys = learning.make_model("hiro", gym.make("PointMaze-v0"), packaged, None, seed=3)
    for key in set(keys) | set(at_scale_keys):
        assert learning._same_setting(getattr(model, key), getattr(at_scale, key)), key
    assert model.train_freq == at_scale.train_freq and model.train_freq.unit.value == "episode"
    for a, b in zip(model.get_parameters()["policy"].values(), at_scale.get_parameters()["policy"].values(), strict=True):
        assert th.equal(a, b)  # the same networks, seeded alike
    assert model.policy.actor.mu[0].out_features == 300


def test_point_goal_presets_coincide() -> None:
    """On the Point tasks ``full`` and ``xy`` are the same goal (x, y): their benchmark rows are one row."""
    specs = [
        HIRO("MlpPolicy", "PointMaze-v0", goal_space=preset, buffer_size=100, high_buffer_size=100).resolved_goal_spec
        for preset in ("full", "xy")
    ]
    assert specs[0].goal_indices == specs[1].goal_indices == (0, 1)
    assert tuple(specs[0].goal_half_range) == tuple(specs[1].goal_half_range)


def test_an_entrys_zoo_wrappers_wrap_every_env_of_the_rows(learning: ModuleType, tmp_path: Path) -> None:
    """The entry's ``env_wrapper`` (rl-zoo3's forms) wraps the env of training, evaluation and the flat rows alike;
    another entry in the same process leaves it unwrapped; a wrapper that cannot be imported is a usage error."""
    import yaml

    pytest.importorskip("gymnasium_robotics")
    from sb3_hiro.cli import import_gym_packages
    from sb3_hiro.evaluation import make_env
    from sb3_hiro_envs.robotics import mujoco_model

    import_gym_packages(["gymnasium_robotics"])
    entries = yaml.safe_load((ROOT / "hyperparams" / "hiro.yml").read_text())
    base = entries["AntMaze_UMaze-v5"]
    wrapped, forms, plain, bad = (tmp_path / f"{name}.yml" for name in ("wrapped", "forms", "plain", "bad"))
    wrapped.write_text(
        yaml.safe_dump(
            {"AntMaze_UMaze-v5": {**base, "env_wrapper": [learning.SUCCESS_INFO, "sb3_hiro_envs.robotics.ReleaseAnt"]}}
        )
    )
    forms.write_text(
        yaml.safe_dump({"AntMaze_UMaze-v5": {**base, "env_wrapper": {"sb3_hiro_envs.robotics.ActuatorGear": {"gear": 40}}}})
    )
    plain.write_text(yaml.safe_dump({"AntMaze_UMaze-v5": base}))
    bad.write_text(yaml.safe_dump({"AntMaze_UMaze-v5": {**base, "env_wrapper": ["sb3_hiro_envs.robotics.NoSuchWrapper"]}}))
    assert learning.entry_wrappers("AntMaze_UMaze-v5", wrapped) == [("sb3_hiro_envs.robotics.ReleaseAnt", {})]
    assert learning.entry_wrappers("AntMaze_UMaze-v5", forms) == [("sb3_hiro_envs.robotics.ActuatorGear", {"gear": 40})]
    assert learning.entry_wrappers("AntMaze_UMaze-v5") == []  # the packaged entry: SuccessInfo only
    try:
        learning.use_entry_wrappers("AntMaze_UMaze-v5", wrapped)
        env = make_env("AntMaze_UMaze-v5", evaluation=True)
        assert mujoco_model(env).opt.timestep == 0.02 and mujoco_model(env).actuator_gear[0, 0] == 30.0
        assert [w.name for w in env.spec.additional_wrappers] == ["ReleaseAnt", "SuccessInfo"]
        learning.use_entry_wrappers("AntMaze_UMaze-v5", forms)
        assert mujoco_model(make_env("AntMaze_UMaze-v5")).actuator_gear[0, 0] == 40.0
        learning.use_entry_wrappers("AntMaze_UMaze-v5", plain)
        assert mujoco_model(make_env("AntMaze_UMaze-v5")).actuator_gear[0, 0] == 150.0
        out = tmp_path / "out"
        learning.run(
            "td3_her", "AntMaze_UMaze-v5", 0, 200, 200, 1, str(out), best_episodes=0, probe_trials=0, conf_file=str(wrapped)
        )
        assert mujoco_model(gym.make("AntMaze_UMaze-v5")).opt.timestep == 0.02  # the run's env, flat row too
    finally:
        learning.use_entry_wrappers("AntMaze_UMaze-v5")  # as registered, for the other tests
    args = ["--env", "AntMaze_UMaze-v5", "--gym-packages", "gymnasium_robotics", "--algos", "hiro", "--conf-file", str(bad)]
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "learning.py"), *args], capture_output=True, text=True)
    assert result.returncode == 2
    assert "env_wrapper sb3_hiro_envs.robotics.NoSuchWrapper: cannot be imported" in result.stderr


def test_set_overrides_parse_literals_and_names() -> None:
    overrides = parse_key_values(["high_actor_learning_rate=1e-4", "correction=fun", "c=5", "correction_std_scale=0.25"])
    assert overrides == {"high_actor_learning_rate": 1e-4, "correction": "fun", "c": 5, "correction_std_scale": 0.25}
    assert parse_key_values(["correction=None"]) == {"correction": None}


@pytest.mark.parametrize("pair", ["high_actor_learning_rate", "=1", "not a name=1"])
def test_set_rejects_malformed_pairs(pair: str) -> None:
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_key_values([pair])


def test_runs_record_the_low_level_probe_for_hiro_only(learning: ModuleType, tmp_path: Path) -> None:
    import csv

    for algo in ("hiro", "td3"):
        path = learning.run(algo, "PointMaze-v0", 0, 200, 100, 1, str(tmp_path), probe_trials=2, probe_fraction=0.4)
        with open(path) as f:
            rows = list(csv.DictReader(f))
        assert [int(row["step"]) for row in rows] == [100, 200]
        probes = [float(row["low_level_probe"]) for row in rows]
        assert all(np.isfinite(probes)) if algo == "hiro" else all(np.isnan(probes))
    curves = learning.aggregate(str(tmp_path))
    assert {"low_level_probe_mean", "low_level_probe_se"} <= set(curves[0])


@pytest.mark.parametrize("algo", ["hiro", "td3"])
def test_a_checkpointed_run_resumes_where_it_stopped(learning: ModuleType, tmp_path: Path, algo: str) -> None:
    """``--checkpoint`` then ``--resume``: the rows up to the checkpoint stay, training goes on from its step."""
    import csv

    args = (algo, "PointMaze-v0", 0)
    learning.run(*args, 200, 100, 1, str(tmp_path), probe_trials=2, checkpoint=True)
    name = f"{algo}_seed0"
    assert (tmp_path / "checkpoints" / f"{name}.zip").exists()
    assert (tmp_path / "checkpoints" / f"{name}_replay_buffer.pkl").exists()
    assert not list((tmp_path / "checkpoints").glob("*.tmp.*"))
    kept = sorted(path.name for path in (tmp_path / "checkpoints").glob(f"{name}_step*.zip"))
    assert kept == [f"{name}_step100.zip", f"{name}_step200.zip"]
    # a row written after the checkpoint (as by a run stopped between the two) is dropped on resume
    with open(tmp_path / "runs" / f"{name}.csv", "a") as f:
        f.write(f"{algo},0,250,0,0,0,0,0,0,1\n")
    path = learning.run(*args, 400, 100, 1, str(tmp_path), probe_trials=2, checkpoint=True, resume=True)
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert [int(row["step"]) for row in rows] == [100, 200, 300, 400]
    walls = [float(row["wall_s"]) for row in rows]
    assert walls == sorted(walls)  # the wall time goes on from the first stretch's
    model_cls = HIRO if algo == "hiro" else __import__("stable_baselines3").TD3
    resumed = model_cls.load(tmp_path / "checkpoints" / f"{name}.zip")
    assert resumed.num_timesteps == 400
    # without --resume the run starts again from step 0
    path = learning.run(*args, 100, 100, 1, str(tmp_path), probe_trials=2)
    with open(path) as f:
        assert [int(row["step"]) for row in csv.DictReader(f)] == [100]


def test_env_kwargs_reach_training_evaluation_and_resume(learning: ModuleType, tmp_path: Path) -> None:
    """``--env-kwargs``: the training env and the evaluation's take them (the protocol still sets the evaluation's
    target), and a checkpoint trained on another env is not resumed."""
    from sb3_hiro.evaluation import make_env

    multi = {"multi_target": True}
    train, evaluation = make_env("PointPush-v0", env_kwargs=multi), make_env("PointPush-v0", True, multi)
    assert train.unwrapped.multi_target and not train.unwrapped.evaluate
    assert evaluation.unwrapped.multi_target and evaluation.unwrapped.evaluate
    targets = set()
    for k in range(5):
        train.reset(seed=k)
        targets.add(tuple(np.round(train.unwrapped.target, 3)))
    assert len(targets) == 5  # the release's uniform training targets of Push, not the fixed one
    with pytest.raises(ValueError, match="evaluate is set by the protocol"):
        make_env("PointPush-v0", env_kwargs={"evaluate": True})
    args = ("hiro", "PointPush-v0", 0)
    learning.run(*args, 100, 100, 1, str(tmp_path), None, "_m", probe_trials=1, checkpoint=True, env_kwargs=multi)
    saved = tmp_path / "checkpoints" / "hiro_m_seed0.zip"
    before = saved.read_bytes()
    with pytest.raises(
        ValueError, match=r"trained with --env-kwargs \{'multi_target': True\}, but this command asks for \{\}"
    ):
        learning.run(*args, 200, 100, 1, str(tmp_path), None, "_m", probe_trials=1, checkpoint=True, resume=True)
    assert saved.read_bytes() == before
    path = learning.run(
        *args, 200, 100, 1, str(tmp_path), None, "_m", probe_trials=1, checkpoint=True, resume=True, env_kwargs=multi
    )
    assert Path(path).read_text().count("\nhiro_m,") == 2


def test_resume_refuses_a_checkpoint_of_other_settings(learning: ModuleType, tmp_path: Path) -> None:
    """A checkpoint trained with other settings is not silently resumed under this command's name; it is left as it was."""
    args = ("hiro", "PointMaze-v0", 0)
    learning.run(*args, 100, 100, 1, str(tmp_path), {"tau": 0.01}, "_x", probe_trials=0, checkpoint=True)
    saved = tmp_path / "checkpoints" / "hiro_x_seed0.zip"
    before = saved.read_bytes()
    with pytest.raises(ValueError, match=r"tau=0\.01, asked 0\.02"):
        learning.run(*args, 200, 100, 1, str(tmp_path), {"tau": 0.02}, "_x", probe_trials=0, checkpoint=True, resume=True)
    assert saved.read_bytes() == before
    # the same settings resume
    path = learning.run(*args, 200, 100, 1, str(tmp_path), {"tau": 0.01}, "_x", probe_trials=0, checkpoint=True, resume=True)
    assert Path(path).read_text().count("\n") == 3  # header, 100, 200


def test_a_resume_repeats_another_resume_of_the_same_checkpoint(learning: ModuleType, tmp_path: Path) -> None:
    """
    Past a resume, a run is not the uninterrupted one (``load`` seeds the random streams again from the
    run's seed and the running episode is cut short), but it is reproducible: two resumes of one
    checkpoint train the same model and write the same rows (all but the wall time).
    """
    import csv
    import shutil

    args = ("hiro", "PointMaze-v0", 0)
    # updates at every step, so that the stretch after the checkpoint trains (the Point entry's come at episode ends)
    settings = {"learning_starts": 50, "train_freq": 1, "gradient_steps": 1}
    first, second = tmp_path / "first", tmp_path / "second"
    options = {"probe_trials": 2, "checkpoint": True, "best_episodes": 0}
    learning.run(*args, 200, 100, 1, str(first), settings, **options)
    shutil.copytree(first, second)
    rows = []
    for out in (first, second):
        path = learning.run(*args, 300, 100, 1, str(out), settings, resume=True, **options)
        with open(path) as f:
            rows.append([{key: value for key, value in row.items() if key != "wall_s"} for row in csv.DictReader(f)])
    assert [int(row["step"]) for row in rows[0]] == [100, 200, 300]
    assert rows[0] == rows[1]
    models = [HIRO.load(out / "checkpoints" / "hiro_seed0.zip") for out in (first, second)]
    assert models[0].num_timesteps == models[1].num_timesteps == 300
    at_checkpoint = HIRO.load(first / "checkpoints" / "hiro_seed0_step200.zip")
    assert not th.equal(at_checkpoint.policy.actor.mu[0].weight, models[0].policy.actor.mu[0].weight)  # it trained on
    for a, b in zip(models[0].get_parameters().values(), models[1].get_parameters().values(), strict=True):
        for key in a:
            if isinstance(a[key], th.Tensor):
                assert th.equal(a[key], b[key]), key


def test_same_setting_compares_arrays_and_plain_values(learning: ModuleType) -> None:
    assert learning._same_setting([0.3, 0.075], np.array([0.3, 0.075]))
    assert not learning._same_setting([0.3, 0.075], np.array([0.3, 0.07]))
    assert not learning._same_setting({"net_arch": [64, 64]}, {"net_arch": [300, 300]})
    assert learning._same_setting(None, None) and not learning._same_setting("fun", None)
    assert learning._same_setting(object(), object())  # not a plain value: not compared


def test_runs_keep_their_best_evaluation_and_summarise(learning: ModuleType, tmp_path: Path) -> None:
    """The best evaluation's model is re-evaluated on fresh episodes; summary.csv holds one row per algorithm."""
    import csv

    path = learning.run("hiro", "PointMaze-v0", 0, 300, 100, 2, str(tmp_path), probe_trials=0, best_episodes=2)
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        assert float(row["any_step_success_rate"]) >= float(row["success_rate"])
    assert (tmp_path / "models" / "hiro_seed0_best.zip").exists()
    with open(tmp_path / "best" / "hiro_seed0.csv") as f:
        (best,) = list(csv.DictReader(f))
    assert best["best_step"] == max(rows, key=learning._score)["step"]
    assert int(best["reeval_episodes"]) == 2 and np.isfinite(float(best["reeval_final_distance"]))
    (entry,) = learning.summarize(str(tmp_path))
    assert entry["algo"] == "hiro" and entry["n_seeds"] == 1 and entry["final_step"] == 300 and entry["best_n_seeds"] == 1
    assert (tmp_path / "summary.csv").exists()

    # --best-so-far: the same re-evaluation from the files alone, as for a run in progress
    (tmp_path / "best" / "hiro_seed0.csv").unlink()
    again = learning.reevaluate_best("hiro", "PointMaze-v0", 0, str(tmp_path), best_episodes=2)
    with open(tmp_path / "best" / "hiro_seed0.csv") as f:
        (rewritten,) = list(csv.DictReader(f))
    assert rewritten == best and again is not None and str(again["best_step"]) == best["best_step"]
    assert learning.reevaluate_best("hiro", "PointMaze-v0", 1, str(tmp_path)) is None  # no such run
    # rows that make another evaluation the best than the kept model's: refused, not a wrong row
    other = next(row for row in rows if row["step"] != best["best_step"])
    other["success_rate"] = "2.0"
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    with pytest.raises(ValueError, match="disagree"):
        learning.reevaluate_best("hiro", "PointMaze-v0", 0, str(tmp_path), best_episodes=2)


def test_the_best_is_the_highest_success_then_the_smallest_distance(learning: ModuleType) -> None:
    rows = [
        {"success_rate": "0.2", "final_distance": "3.0"},
        {"success_rate": "0.2", "final_distance": "2.0"},
        {"success_rate": "0.0", "final_distance": "0.5"},
    ]
    assert max(rows, key=learning._score) is rows[1]


def test_a_task_without_success_ranks_its_evaluations_by_reward(learning: ModuleType) -> None:
    rows = [
        {"success_rate": "nan", "final_distance": "nan", "episode_return": "1.0"},
        {"success_rate": "nan", "final_distance": "nan", "episode_return": "3.0"},
        {"success_rate": "nan", "final_distance": "nan", "episode_return": "-2.0"},
    ]
    assert max(rows, key=learning._score) is rows[1]


def test_gather_is_scored_by_its_reward_not_a_success_rate(learning: ModuleType, tmp_path: Path) -> None:
    """AntGather has no target: its rows, best and summary report the evaluation reward, success is NaN."""
    import csv

    path = learning.run("hiro", "AntGather-v0", 0, 200, 100, 1, str(tmp_path), probe_trials=0, best_episodes=1)
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert [int(row["step"]) for row in rows] == [100, 200]
    assert all(np.isnan(float(row["success_rate"])) and np.isfinite(float(row["episode_return"])) for row in rows)
    with open(tmp_path / "best" / "hiro_seed0.csv") as f:
        (best,) = list(csv.DictReader(f))
    assert best["best_step"] == max(rows, key=learning._score)["step"]
    assert np.isfinite(float(best["reeval_episode_return"]))
    (entry,) = learning.summarize(str(tmp_path))
    assert np.isnan(entry["final_success_rate_mean"]) and np.isfinite(entry["final_episode_return_mean"])
    assert np.isfinite(entry["best_reeval_episode_return_mean"])
    learning.plot(learning.aggregate(str(tmp_path)), str(tmp_path), "AntGather-v0")
    assert (tmp_path / "curves.png").exists()


def test_standard_errors_use_the_sample_deviation(learning: ModuleType) -> None:
    assert learning.standard_error([0.0, 1.0, 1.0]) == pytest.approx(np.std([0.0, 1.0, 1.0], ddof=1) / np.sqrt(3))
    assert np.isnan(learning.standard_error([0.5])) and np.isnan(learning.standard_error([np.nan, 0.5]))


@pytest.mark.parametrize("env_id", ["PointMaze-v0", "PointMaze_UMaze-v3"])
def test_diagnose_writes_one_row_per_evaluation(learning: ModuleType, tmp_path: Path, env_id: str) -> None:
    import csv

    if env_id.endswith("-v3"):  # Gymnasium-Robotics' Dict observations
        pytest.importorskip("gymnasium_robotics")
    learning.run(
        "hiro",
        env_id,
        0,
        200,
        100,
        1,
        str(tmp_path),
        probe_trials=0,
        best_episodes=0,
        diagnose=True,
        diagnose_region=(6.0, 10.0, 2.0, 10.0),
        gym_packages=("gymnasium_robotics",) if env_id.endswith("-v3") else (),
    )
    with open(tmp_path / "diagnostics" / "hiro_seed0.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(row["step"]) for row in rows] == [100, 200]
    assert {"q_goal0", "best_probe_dir", "low_ratio_mean", "region_windows"} <= set(rows[0])


def test_diagnose_refuses_a_learned_goal_space_by_name(learning: ModuleType, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="--diagnose.*goal_representation='learned'"):
        learning.run(
            "hiro",
            "PointMaze-v0",
            0,
            200,
            100,
            1,
            str(tmp_path),
            probe_trials=0,
            best_episodes=0,
            diagnose=True,
            overrides={"goal_representation": "learned"},
        )
    assert not (tmp_path / "runs").exists()  # refused before anything is written


def test_gymnasium_robotics_rows_hiro_and_td3_her(learning: ModuleType, tmp_path: Path) -> None:
    import csv

    pytest.importorskip("gymnasium_robotics")
    for algo in ("hiro", "td3_her", "sac_her"):
        path = learning.run(
            algo,
            "PointMaze_UMaze-v3",
            0,
            200,
            100,
            1,
            str(tmp_path),
            best_episodes=1,
            probe_trials=3,
            gym_packages=("gymnasium_robotics",),
        )
        with open(path) as f:
            rows = list(csv.DictReader(f))
        assert [int(row["step"]) for row in rows] == [100, 200]
        assert all(np.isfinite(float(row["final_distance"])) for row in rows)  # |achieved_goal - desired_goal|
        probes = [float(row["low_level_probe"]) for row in rows]  # HIRO's low level probed on the Dict env too
        assert all(np.isfinite(probes)) if algo == "hiro" else all(np.isnan(probes))
    for algo in ("td3_her", "sac_her"):
        with pytest.raises(ValueError, match=f"{algo} needs a goal-conditioned Dict env"):
            learning.run(algo, "PointMaze-v0", 0, 100, 100, 1, str(tmp_path))
    # --best-so-far loads a SAC row's best model as SAC
    row = learning.reevaluate_best(
        "sac_her", "PointMaze_UMaze-v3", 0, str(tmp_path), best_episodes=1, gym_packages=("gymnasium_robotics",)
    )
    assert row is not None and row["algo"] == "sac_her"


def test_lost_solutions_pairs_a_success_with_the_failure_after_it(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("lost_solutions", ROOT / "benchmarks" / "analysis" / "lost_solutions.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    (tmp_path / "diagnostics").mkdir()
    with open(tmp_path / "diagnostics" / "hiro_seed0.csv", "w") as f:
        f.write("algo,seed,step,success_rate,goal0_x\nhiro,0,10,0.0,1\nhiro,0,20,0.8,2\nhiro,0,30,0.1,3\nhiro,0,40,0.9,4\n")
    pairs = module.lost_pairs(str(tmp_path), 0.5)
    assert [(p["when"], p["step"]) for p in pairs] == [("before", "20"), ("after", "30")]


def test_models_of_tags_with_a_dot_are_saved_as_zip(learning: ModuleType, tmp_path: Path) -> None:
    learning.run(
        "hiro",
        "PointMaze-v0",
        0,
        200,
        200,
        1,
        str(tmp_path),
        overrides={"gamma": 0.95},
        tag="_gamma0.95",
        probe_trials=0,
        best_episodes=0,
    )
    assert (tmp_path / "models" / "hiro_gamma0.95_seed0.zip").exists()


def test_swap_levels_evaluates_the_four_pairings(swap: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import csv

    paths = []
    for seed in (0, 1):
        model = HIRO(
            "MlpPolicy",
            "PointMaze-v0",
            learning_starts=50,
            buffer_size=500,
            high_buffer_size=100,
            policy_kwargs=dict(net_arch=[16]),
            seed=seed,
        )
        model.learn(100)
        model.save(tmp_path / f"m{seed}.zip")
        paths.append(str(tmp_path / f"m{seed}.zip"))
    paired = swap.paired(paths[0], paths[1])
    lost = HIRO.load(paths[1])
    for name, param in paired.policy.state_dict().items():
        assert th.equal(param, lost.policy.state_dict()[name])
    for name, param in paired.high_policy.state_dict().items():
        assert th.equal(param, HIRO.load(paths[0]).high_policy.state_dict()[name])
    out = tmp_path / "swap.csv"
    argv = ["swap_levels.py", "--found", paths[0], "--lost", paths[1], "--episodes", "1", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    swap.main()
    with open(out) as f:
        rows = list(csv.DictReader(f))
    assert [(row["high_level"], row["low_level"]) for row in rows] == [
        ("found", "found"),
        ("found", "lost"),
        ("lost", "found"),
        ("lost", "lost"),
    ]


def test_swap_levels_pairs_the_best_and_final_models_of_runs_that_held(swap: ModuleType, tmp_path: Path) -> None:
    (tmp_path / "best").mkdir()
    header = "algo,seed,best_step,best_success_rate,reeval_episodes,reeval_success_rate\n"
    for name, seed, reeval in (("hiro_x_seed1", 1, 0.9), ("hiro_x_seed2", 2, 0.2), ("td3_seed0", 0, 1.0)):
        algo = name.rsplit("_seed", 1)[0]
        (tmp_path / "best" / f"{name}.csv").write_text(header + f"{algo},{seed},10,1.0,50,{reeval}\n")
    pairs = swap.run_pairs(str(tmp_path), 0.5)
    models = tmp_path / "models"
    assert pairs == [("hiro_x_seed1", 1, str(models / "hiro_x_seed1_best.zip"), str(models / "hiro_x_seed1.zip"))]


def test_swap_levels_pairs_each_success_with_the_next_evaluation(swap: ModuleType, tmp_path: Path) -> None:
    (tmp_path / "runs").mkdir()
    rows = "".join(f"hiro_x,3,{step},{success}\n" for step, success in ((10, 0.0), (20, 0.9), (30, 0.6), (40, 0.1), (50, 1.0)))
    (tmp_path / "runs" / "hiro_x_seed3.csv").write_text("algo,seed,step,success_rate\n" + rows)
    model = tmp_path / "checkpoints" / "hiro_x_seed3"
    assert swap.next_evaluation_pairs(str(tmp_path), 0.5) == [
        ("hiro_x_seed3 30 -> 40", 3, f"{model}_step30.zip", f"{model}_step40.zip")
    ]


@pytest.mark.parametrize(
    ("script", "args", "env", "message"),
    [
        ("peer_differences.sh", ["results/x", "nope"], {}, "unknown GROUP nope"),
        ("point_at_scale.sh", ["PointMaze-v0", "results/x"], {"ALGOS": "hiro ppo"}, "unknown algo ppo in ALGOS"),
    ],
)
def test_run_scripts_refuse_an_unknown_choice(script: str, args: list[str], env: dict[str, str], message: str) -> None:
    """A mistyped group or algorithm stops the script before any run starts, naming the value and the choices."""
    result = subprocess.run(
        ["bash", str(ROOT / "benchmarks" / script), *args],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert message in result.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--env", "Nope-v0"], "--env Nope-v0: Environment `Nope` doesn't exist"),
        (["--env", "CartPole-v1", "--algos", "hiro"], "--env CartPole-v1 has no entry in"),
        (["--env", "Pendulum-v1", "--algos", "td3"], "--env Pendulum-v1 has no entry in"),  # flat TD3 reads it too
        (["--conf-file", "no_such.yml"], "--conf-file no_such.yml is not a file"),
        (["--env", "AntMaze-v0", "--conf-file", str(ROOT / "benchmarks" / "hiro_point_150k.yml")], "has no entry in"),
        (["--steps", "-5"], "--steps must be a positive number, got -5"),
        (["--eval-freq", "0"], "--eval-freq must be a positive number, got 0"),
        (["--workers", "0"], "--workers must be a positive number of processes, got 0"),
        (["--seeds", "0", "-1"], r"--seeds must be integers >= 0, got [0, -1]"),
        (["--env-kwargs", "multi_target=True"], "--env-kwargs changes the env, so give the rows a --tag"),
        (["--env-kwargs", "evaluate=True", "--tag", "_x"], "--env-kwargs evaluate=...: the protocol sets it"),
        (["--env-kwargs", "=1", "--tag", "_x"], "--env-kwargs expects KEY=VALUE with KEY an argument of the env"),
    ],
)
def test_learning_benchmark_stops_on_bad_arguments_before_any_run(args, message, learning, monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(sys, "argv", ["learning.py", *args, "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit) as stop:
        learning.main()
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing started, nothing written


def _point_buffer(tmp_path: Path, steps: int) -> tuple[HIRO, Path]:
    """A PointMaze-v0 model trained ``steps`` warm-up steps (500-step episodes) and its saved replay buffers."""
    model = HIRO("MlpPolicy", "PointMaze-v0", learning_starts=10_000, seed=0, policy_kwargs={"net_arch": [16]})
    model.learn(steps)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    return model, tmp_path / "buffer.pkl"


def test_training_episodes_reads_the_exploring_episodes_from_a_saved_buffer(training_episodes, tmp_path, monkeypatch, capsys):
    model, buffer = _point_buffer(tmp_path, 1200)  # 2 finished episodes of 500 steps and one still running
    out = tmp_path / "episodes.csv"
    monkeypatch.setattr(
        sys,
        "argv",
        ["training_episodes.py", "--env", "PointMaze-v0", "--buffer", str(buffer), "--block", "500", "--out", str(out)],
    )
    training_episodes.main()
    assert "2 training episodes" in capsys.readouterr().out
    rows = out.read_text().splitlines()
    assert rows[0] == "step_from,step_to,episodes,final_step_success,any_step_success,final_distance"
    assert [row.split(",")[:3] for row in rows[1:]] == [["0", "500", "1"], ["500", "1000", "1"]]
    # each episode's own final distance: the last state's x, y against the target it observed
    high = model.high_replay_buffer
    final = high.next_observations[49, 0]
    assert float(rows[1].split(",")[5]) == pytest.approx(np.linalg.norm(final[:2] - final[7:9]), abs=1e-3)


def test_upright_share_finds_the_torso_and_counts_the_states_on_the_back(tmp_path, monkeypatch, capsys):
    script = _benchmark("analysis/upright_share")
    assert script.up_axis_z(np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 2.0, 0], [0, 0, 0, 1.0]])).tolist() == [
        1.0,
        -1.0,
        -1.0,
        1.0,
    ]  # upright, half turns about x and y (a quaternion of norm 2 too), a turn about z stays upright
    assert script.torso_dims(gym.make("AntMaze-v0")) == (2, 3)  # x, y, z, then the quaternion
    with pytest.raises(ValueError, match="not a MuJoCo env"):
        script.torso_dims(gym.make("Pendulum-v1"))
    # windows of 2 steps, torso height at dim 0 and quaternion at 1-4: upright, then on its back in the second block
    windows = np.zeros((4, 2, 5))
    windows[:, :, 0] = 0.5
    windows[:2, :, 1] = 1.0
    windows[2:, :, 2] = 1.0
    windows[3, 1, :] = 9.0  # past the window's length: not counted
    rows = script.upright_rows(windows, np.array([2, 2, 2, 1]), c=2, height_dim=0, first_step=0, block=4)
    assert [(r["step_from"], r["windows"], r["on_back"], r["upright"], r["torso_height"]) for r in rows] == [
        (0, 2, 0.0, 1.0, 0.5),
        (4, 2, 1.0, 0.0, 0.5),
    ]
    model = HIRO("MlpPolicy", "AntMaze-v0", learning_starts=10_000, seed=0, policy_kwargs={"net_arch": [16]})
    model.learn(200)
    buffer, out = tmp_path / "buffer.pkl", tmp_path / "upright.csv"
    model.save_replay_buffer(buffer)
    argv = ["upright_share.py", "--env", "AntMaze-v0", "--buffer", str(buffer), "--block", "100", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    script.main()
    assert "steps 0-100: 10 windows" in capsys.readouterr().out
    lines = out.read_text().splitlines()
    assert lines[0] == "step_from,step_to,windows,on_back,upright,torso_height" and len(lines) == 3
    states = model.high_replay_buffer.window_observations[:10, :, :7].astype(np.float64)
    assert float(lines[1].split(",")[5]) == pytest.approx(states[:, :, 2].mean(), rel=1e-4)
    monkeypatch.setattr(sys, "argv", [*argv[:2], "Pendulum-v1", *argv[3:]])
    with pytest.raises(SystemExit):
        script.main()
    assert "not a MuJoCo env" in capsys.readouterr().err
    # the env alone, under uniform random actions: the release's ant stays on its feet
    random_out = tmp_path / "random.csv"
    monkeypatch.setattr(sys, "argv", [*argv[:3], "--random-episodes", "1", "--out", str(random_out)])
    script.main()
    assert "1 episodes of random actions: 0 ended on the back" in capsys.readouterr().out
    assert random_out.read_text().splitlines() == ["episode,steps,on_back,ended_on_back", "0,500,0.0,False"]
    monkeypatch.setattr(sys, "argv", [*argv[:3], "--random-episodes", "0"])
    with pytest.raises(SystemExit):
        script.main()
    assert "--random-episodes must be a positive number of episodes, got 0" in capsys.readouterr().err


def test_training_episodes_outcomes_use_each_episodes_own_target(training_episodes):
    # obs: x, y, t, target x, y; two episodes of 2 windows of 2 steps; the first ends at its target, the second
    # passes its target and ends away from it
    w = np.zeros((4, 2, 5))
    w[0:2, :, 3:] = (5.0, 0.0)
    w[2:4, :, 3:] = (0.0, 5.0)
    w[0, :, 2], w[1, :, 2], w[2, :, 2], w[3, :, 2] = (0.0, 0.001), (0.002, 0.003), (0.0, 0.001), (0.002, 0.003)
    w[2, 1, :2] = (0.0, 5.0)  # at the second target mid-episode
    nxt = np.zeros((4, 5))
    nxt[:, 3:] = w[:, 0, 3:]
    nxt[1, :2] = (5.0, 0.5)  # the first ends 0.5 from its target
    nxt[3, :2] = (0.0, -1.0)  # the second ends 6 from its own
    ends = np.array([False, True, False, True])
    paths = training_episodes.episode_states(w, np.full(4, 2), nxt, ends, 2)
    outcomes = training_episodes.episode_outcomes(paths, (0, 1), (3, 4), 2.5)
    assert outcomes == [(0, pytest.approx(0.5), True, True), (2, pytest.approx(6.0), False, True)]
    # --region: only the second episode's path enters the box round (0, 5)
    assert [start for start, _ in paths] == [0, 2] and [len(states) for _, states in paths] == [5, 5]
    assert [training_episodes.entered_region(states, (0, 1), (-1, 1, 4, 6)) for _, states in paths] == [False, True]


def test_training_episodes_region_share_column(training_episodes, tmp_path, monkeypatch, capsys):
    _, buffer = _point_buffer(tmp_path, 1100)
    out = tmp_path / "episodes.csv"
    argv = ["training_episodes.py", "--env", "PointMaze-v0", "--buffer", str(buffer), "--out", str(out)]
    monkeypatch.setattr(sys, "argv", [*argv, "--block", "500", "--region", "-100", "100", "-100", "100"])
    training_episodes.main()
    rows = out.read_text().splitlines()
    assert rows[0].endswith(",region_share") and all(row.endswith(",1.0") for row in rows[1:])  # a box round everything
    monkeypatch.setattr(sys, "argv", [*argv, "--region", "1", "0", "0", "1"])
    with pytest.raises(SystemExit):
        training_episodes.main()
    assert "needs X_MIN < X_MAX" in capsys.readouterr().err


def test_training_episodes_reads_the_position_the_target_is_measured_against(training_episodes, tmp_path, monkeypatch, capsys):
    import gymnasium as gym

    # AntFall's target is x, y, z: the ant's torso position, its first three observed coordinates
    env = gym.make("AntFall-v0").unwrapped
    spec = env.hiro_goal_spec
    assert training_episodes.observed_position_dims(env, spec["goal_indices"], 3) == (0, 1, 2)
    # x, y, z: an episode 3 above its target is 3 away, though at its x, y
    w = np.zeros((1, 2, 7))
    w[0, :, 4:] = (0.0, 0.0, 4.5)
    nxt = np.zeros((1, 7))
    nxt[0, :3], nxt[0, 4:] = (0.0, 0.0, 1.5), (0.0, 0.0, 4.5)
    paths = training_episodes.episode_states(w, np.full(1, 2), nxt, np.array([True]), 3)
    assert training_episodes.episode_outcomes(paths, (0, 1, 2), (4, 5, 6), 2.5) == [(0, pytest.approx(3.0), False, False)]
    # the point's height is not in its observation: PointFall is refused, naming the env
    buffer = tmp_path / "buffer.pkl"
    buffer.write_bytes(b"")
    monkeypatch.setattr(sys, "argv", ["training_episodes.py", "--env", "PointFall-v0", "--buffer", str(buffer)])
    with pytest.raises(SystemExit):
        training_episodes.main()
    assert "--env PointFall-v0: the agent's position (3 dims" in capsys.readouterr().err
    monkeypatch.setattr(sys, "argv", ["training_episodes.py", "--env", "AntGather-v0", "--buffer", str(buffer)])
    with pytest.raises(SystemExit):
        training_episodes.main()
    assert "--env AntGather-v0: only the sb3_hiro_envs navigation tasks" in capsys.readouterr().err


def test_training_episodes_of_a_buffer_without_a_finished_episode(training_episodes, tmp_path, monkeypatch, capsys):
    _, buffer = _point_buffer(tmp_path, 100)
    out = tmp_path / "episodes.csv"
    argv = ["training_episodes.py", "--env", "PointMaze-v0", "--buffer", str(buffer), "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    training_episodes.main()
    assert "0 training episodes" in capsys.readouterr().out
    assert out.read_text().splitlines() == [",".join(training_episodes.FIELDS)]


def test_cli_checks_stop_with_a_usage_error_naming_the_flag(tmp_path, capsys):
    import argparse

    from sb3_hiro.cli import check_env_id, check_model_file, check_positive

    parser = argparse.ArgumentParser(prog="script.py")
    model = tmp_path / "model.zip"
    model.write_bytes(b"")
    check_model_file(parser, "--model", str(model))
    check_model_file(parser, "--model", str(tmp_path / "model"))  # SB3's load adds the .zip
    check_model_file(parser, "--model", None)
    check_env_id(parser, "--env", "PointPush-v0")
    check_env_id(parser, "--env", "sb3_hiro_envs:AntMaze-v0")
    check_positive(parser, steps=1, eval_freq=None)
    for call, message in (
        (lambda: check_model_file(parser, "--found", str(tmp_path / "gone.zip")), "--found"),
        (lambda: check_env_id(parser, "--env", "Nope-v0"), "--env Nope-v0: Environment `Nope` doesn't exist"),
        (lambda: check_positive(parser, eval_freq=0), "--eval-freq must be a positive number, got 0"),
    ):
        with pytest.raises(SystemExit) as stop:
            call()
        assert stop.value.code == 2
        assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("script", "args", "message"),
    [
        ("analysis/plot_trajectories.py", ["--model", "missing.zip"], "--model missing.zip: no such model file"),
        ("analysis/probe_low_level.py", ["--env", "Nope-v0"], "--env Nope-v0:"),
        ("analysis/probe_low_level.py", ["--trials", "0"], "--trials must be a positive number, got 0"),
        ("analysis/swap_levels.py", ["--found", "a.zip", "--lost", "b.zip"], "--found a.zip: no such model file"),
        (
            "learning.py",
            ["--env", "AntMaze-v0", "--algos", "hiro", "--env-kwargs", "wings=2", "--tag", "_w"],
            "--env AntMaze-v0 with --env-kwargs wings=2: MazeEnv.__init__() got an unexpected keyword argument 'wings'",
        ),
        (
            "analysis/upright_share.py",
            ["--env", "AntMaze-v0", "--random-episodes", "1", "--env-kwargs", "maze"],
            "--env-kwargs expects KEY=VALUE with KEY an argument of the env, got 'maze'",
        ),
        (
            "analysis/upright_share.py",
            ["--env", "AntMaze-v0", "--random-episodes", "1", "--env-kwargs", "wings=2"],
            "unexpected keyword argument 'wings'",
        ),
        ("speed/throughput.py", ["--steps", "0"], "--steps must be a positive number, got 0"),
        ("speed/throughput.py", ["--micro-repeats", "0"], "--micro-repeats must be a positive number, got 0"),
        ("speed/throughput.py", ["--micro-repeats", "-5"], "--micro-repeats must be a positive number, got -5"),
        ("speed/env_throughput.py", ["--rounds", "0"], "--rounds must be a positive number, got 0"),
    ],
)
def test_benchmark_scripts_stop_on_bad_arguments(script, args, message, tmp_path):
    result = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *args], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2, result.stderr[-2000:]
    assert message in result.stderr


def test_the_robotics_ant_settings_script_runs_each_setting_as_named(tmp_path: Path) -> None:
    """``benchmarks/robotics_ant_defaults.sh``: one row per setting, each model built with its setting."""
    import csv

    pytest.importorskip("gymnasium_robotics")
    sizes = {"STEPS": "300", "EVAL_FREQ": "300", "EVAL_EPISODES": "1", "PROBE_TRIALS": "2"}
    script = ROOT / "benchmarks" / "robotics_ant_defaults.sh"
    settings = ["default", "range2", "c20", "torso", "reward0.1", "gear30", "release_ant"]
    subprocess.run(["bash", str(script), str(tmp_path), *settings], env={**os.environ, **sizes}, check=True)
    names = ["hiro", "hiro_range2", "hiro_c20", "hiro_torso", "hiro_reward0.1", "hiro_gear30", "hiro_release_ant"]
    for name in names:
        with open(tmp_path / "runs" / f"{name}_seed0.csv") as f:
            (row,) = list(csv.DictReader(f))
        assert int(row["step"]) == 300 and np.isfinite(float(row["low_level_probe"]))
    models = {name: HIRO.load(tmp_path / "models" / f"{name}_seed0.zip") for name in names}
    assert models["hiro"].resolved_goal_half_range.tolist() == [10.0, 10.0] and models["hiro"].c == 10
    assert models["hiro_range2"].resolved_goal_half_range.tolist() == [2.5, 2.5]
    assert (models["hiro_range2"].high_exploration_noise, models["hiro_range2"].high_target_noise_clip) == (0.25, 0.125)
    assert models["hiro_c20"].c == 20
    assert models["hiro_torso"].resolved_goal_half_range.tolist() == [10, 10, 0.5, 1, 1, 1, 1]
    assert models["hiro_reward0.1"].intrinsic_reward_scale == 0.1
    # gear30: the env is built from an ant.xml whose eight motors have gear 30, and the run records it
    xml = tmp_path / "ant_gear30.xml"
    recorded = json.loads((tmp_path / "checkpoints" / "hiro_gear30_seed0_env_kwargs.json").read_text())
    assert recorded == {"xml_file": str(xml)}
    from sb3_hiro.cli import import_gym_packages

    import_gym_packages(["gymnasium_robotics"])
    env = gym.make("AntMaze_UMaze-v5", **recorded)
    assert env.unwrapped.ant_env.model.actuator_gear[:, 0].tolist() == [30.0] * 8
    # release_ant: the release's ant.xml, a step of 0.1 s
    recorded = json.loads((tmp_path / "checkpoints" / "hiro_release_ant_seed0_env_kwargs.json").read_text())
    assert recorded == {"xml_file": str(tmp_path / "ant_release.xml")}
    assert gym.make("AntMaze_UMaze-v5", **recorded).unwrapped.ant_env.dt == pytest.approx(0.1)
    assert not (tmp_path / "checkpoints" / "hiro_seed0_env_kwargs.json").read_text().strip("{}")
    bad = subprocess.run(["bash", str(script), str(tmp_path), "range7"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown SETTING range7" in bad.stderr


def test_high_level_checkpoints_reads_each_kept_model_on_the_runs_env(learning, tmp_path, monkeypatch, capsys):
    """One row per kept model, in order of steps (``--every`` thins them, the last kept), on the env kwargs the run
    was trained with; a folder without kept models is refused by name."""
    import csv

    script = _benchmark("analysis/high_level_checkpoints")
    multi = {"multi_target": True}
    args = ("hiro", "PointPush-v0", 0, 300, 100, 1, str(tmp_path), None, "_m")
    learning.run(*args, probe_trials=0, checkpoint=True, env_kwargs=multi)
    assert [step for step, _ in script.kept_models(tmp_path, "hiro_m", 0)] == [100, 200, 300]
    assert script.trained_env_kwargs(tmp_path, "hiro_m", 0) == multi
    out = tmp_path / "high_level.csv"
    argv = ["high_level_checkpoints.py", "--run", str(tmp_path), "--env", "PointPush-v0", "--row", "hiro_m", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", [*argv, "--every", "2"])
    envs = []
    snapshot = script.high_level_snapshot
    monkeypatch.setattr(script, "high_level_snapshot", lambda *a, **kw: envs.append(kw["env_kwargs"]) or snapshot(*a, **kw))
    script.main()
    with open(out) as f:
        rows = list(csv.DictReader(f))
    assert [int(row["step"]) for row in rows] == [100, 300]
    assert envs == [multi, multi]  # each episode on the env the run was trained on
    assert {"goal0_x", "q_dir_spread", "edge_share", "low_ratio_mean"} <= set(rows[0])
    assert "step 300: goal0" in capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", [*argv[:-1], str(tmp_path / "other.csv"), "--seed", "1"])
    with pytest.raises(SystemExit):
        script.main()
    assert "no hiro_m_seed1_step<N>.zip under" in capsys.readouterr().err
