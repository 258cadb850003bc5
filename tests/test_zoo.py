"""rl-zoo3 integration (sb3_hiro.zoo): train, enjoy, record_video and --optimize with ``--algo hiro``, as subprocesses."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest
import yaml
from stable_baselines3.common.vec_env import DummyVecEnv
from tiny_env import TinyPointEnv

from sb3_hiro import HIRO, zoo
from sb3_hiro_envs.registration import env_ids

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "PointMaze-v0"
#: tiny runs: small nets, a short warm-up
TINY = ["-params", "learning_starts:100", "policy_kwargs:dict(net_arch=[64, 64])"]
SUBPROCESS_ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def run(module: str, *args: str, cwd: Path, timeout: float = 120, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=cwd,
        env=env or SUBPROCESS_ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def check(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 0, f"exit code {result.returncode}\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
    return result.stdout + result.stderr


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One tiny training run of PointMaze with evaluation and tensorboard: (working folder, output)."""
    cwd = tmp_path_factory.mktemp("zoo_train")
    output = check(
        run(
            "sb3_hiro.train",
            *("--algo", "hiro", "--env", ENV_ID, "-n", "600", "--eval-freq", "300", "--eval-episodes", "1"),
            *("-f", "logs", "-tb", "tb", "--seed", "1", "--num-threads", "1", *TINY),
            cwd=cwd,
        )
    )
    return cwd, output


# ---------------------------------------------------------------------- hyperparams/hiro.yml
def test_hyperparams_cover_every_registered_env() -> None:
    hyperparams = yaml.safe_load(zoo.DEFAULT_HYPERPARAMS.read_text())
    robotics = {"PointMaze_UMaze-v3", "PointMaze_UMazeDense-v3", "AntMaze_UMaze-v5", "AntMaze_UMazeDense-v5"}
    assert set(hyperparams) == set(env_ids()) | robotics and len(env_ids()) == 14
    assert "default" not in hyperparams  # an unknown env gets rl-zoo3's own error
    for env_id in robotics:
        assert hyperparams[env_id]["policy"] == "MultiInputPolicy"
        assert hyperparams[env_id]["env_wrapper"] == "sb3_hiro.dict_obs.SuccessInfo"
    for env_id, params in hyperparams.items():
        if env_id in robotics:
            continue
        assert params["policy"] == "MlpPolicy"
        if env_id.startswith("Ant"):
            assert params["n_timesteps"] == 1e7 and params["c"] == 10 and params["learning_starts"] == 2500
            assert params["exploration_noise"] == 1.0 and params["reward_scale"] == 0.1
        else:
            # CPU-sized (the learning benchmark's settings, docs/results_point.md), x, y goals
            assert params["n_timesteps"] <= 1e6 and params["goal_space"] == "xy"


def test_repo_root_hyperparams_is_the_packaged_file() -> None:
    assert (ROOT / "hyperparams" / "hiro.yml").read_bytes() == zoo.DEFAULT_HYPERPARAMS.read_bytes()


# ---------------------------------------------------------------------- train
def test_train_uses_packaged_hyperparams_and_eval_target(trained: tuple[Path, str]) -> None:
    cwd, output = trained
    assert f"Loading hyperparameters from: {zoo.DEFAULT_HYPERPARAMS}" in output
    assert "eval_env_kwargs={'evaluate': True}" in output  # the paper's evaluation target
    assert "success_rate" in output
    run_dir = cwd / "logs" / "hiro" / f"{ENV_ID}_1"
    assert (run_dir / f"{ENV_ID}.zip").is_file() and (run_dir / "evaluations.npz").is_file()


def test_train_tensorboard_shows_both_levels(trained: tuple[Path, str]) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cwd, _ = trained
    (events_dir,) = (cwd / "tb" / ENV_ID).iterdir()
    accumulator = EventAccumulator(str(events_dir))
    accumulator.Reload()
    tags = set(accumulator.Tags()["scalars"])
    expected = {
        "eval/success_rate",
        "eval/any_step_success_rate",
        "eval/final_distance",
        "train/low/critic_loss",
        "train/low/actor_loss",
        "train/high/critic_loss",
        "train/high/actor_loss",
        "rollout/intrinsic_reward",
        "rollout/subgoal_final_distance",
    }
    assert expected <= tags, f"missing {expected - tags}"
    assert any(tag.startswith("correction/") for tag in tags)


def test_train_console_script_lists_hiro() -> None:
    script = shutil.which("sb3-hiro-train") or pytest.skip("console script sb3-hiro-train not on PATH")
    result = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=60, env=SUBPROCESS_ENV)
    assert "hiro" in check(result)


def test_train_unknown_env_gives_rl_zoo3_error(tmp_path: Path) -> None:
    result = run("sb3_hiro.train", "--algo", "hiro", "--env", "Pendulum-v1", "-n", "10", "-f", "logs", cwd=tmp_path)
    assert result.returncode != 0
    assert "Hyperparameters not found for hiro-Pendulum-v1" in result.stderr


def test_train_a_gymnasium_robotics_maze(tmp_path: Path) -> None:
    pytest.importorskip("gymnasium_robotics")
    output = check(
        run(
            "sb3_hiro.train",
            *("--algo", "hiro", "--env", "PointMaze_UMaze-v3", "--gym-packages", "gymnasium_robotics", "-n", "400"),
            *("--eval-freq", "200", "--eval-episodes", "1", "-f", "logs", "--num-threads", "1", *TINY),
            cwd=tmp_path,
        )
    )
    assert "success_rate" in output  # the env's info["success"], through SuccessInfo
    assert (tmp_path / "logs" / "hiro" / "PointMaze_UMaze-v3_1" / "PointMaze_UMaze-v3.zip").is_file()


def test_rl_zoo3_own_train_does_not_know_hiro(tmp_path: Path) -> None:
    """What docs/ZOO.md says: rl-zoo3 checks --algo against its own table before any plugin is imported."""
    result = run("rl_zoo3.train", "--algo", "hiro", "--env", ENV_ID, "-n", "10", cwd=tmp_path)
    assert result.returncode != 0 and "invalid choice: 'hiro'" in result.stderr


def test_rl_zoo3_console_script_runs() -> None:
    """The rl_zoo3 console script imports seaborn and scipy (the zoo extra installs both)."""
    script = shutil.which("rl_zoo3") or pytest.skip("console script rl_zoo3 not on PATH")
    output = check(
        subprocess.run([script, "plot_train", "--help"], capture_output=True, text=True, timeout=120, env=SUBPROCESS_ENV)
    )
    assert "usage" in output


def test_train_and_enjoy_with_normalize(tmp_path: Path) -> None:
    """An entry with ``normalize: true``: VecNormalize wraps the env, its statistics are saved and loaded by enjoy."""
    check(
        run(
            "sb3_hiro.train",
            *("--algo", "hiro", "--env", ENV_ID, "-n", "400", "--eval-freq", "200", "--eval-episodes", "1"),
            *("-f", "logs", "--seed", "2", "--num-threads", "1", *TINY, "normalize:True"),
            cwd=tmp_path,
        )
    )
    run_dir = tmp_path / "logs" / "hiro" / f"{ENV_ID}_1"
    assert (run_dir / ENV_ID / "vecnormalize.pkl").is_file()
    output = check(
        run("sb3_hiro.enjoy", "--algo", "hiro", "--env", ENV_ID, "-f", "logs", "--no-render", "-n", "100", cwd=tmp_path)
    )
    assert "Loading running average" in output and "'norm_obs': True" in output


# ---------------------------------------------------------------------- enjoy
def test_enjoy_one_episode(trained: tuple[Path, str]) -> None:
    cwd, _ = trained
    output = check(run("sb3_hiro.enjoy", "--algo", "hiro", "--env", ENV_ID, "-f", "logs", "--no-render", "-n", "500", cwd=cwd))
    assert "Episode Length 500" in output and "Success rate" in output


def test_enjoy_corrupt_model_gives_clear_error(tmp_path: Path) -> None:
    run_dir = tmp_path / "logs" / "hiro" / f"{ENV_ID}_1"
    run_dir.mkdir(parents=True)
    (run_dir / f"{ENV_ID}.zip").write_bytes(b"not a model")
    result = run("sb3_hiro.enjoy", "--algo", "hiro", "--env", ENV_ID, "-f", "logs", "--no-render", "-n", "10", cwd=tmp_path)
    assert result.returncode != 0
    assert "Cannot load a HIRO model from" in result.stderr and "wasn't a zip-file" in result.stderr


class MarkerEnv(TinyPointEnv):
    """TinyPointEnv with a subgoal marker that records what it is sent."""

    def __init__(self) -> None:
        super().__init__()
        self.subgoals: list[np.ndarray] = []

    def set_subgoal(self, position: np.ndarray | None) -> None:
        self.subgoals.append(np.asarray(position))


def test_player_loads_without_replay_buffers_and_shows_subgoals(tmp_path: Path) -> None:
    model = HIRO("MlpPolicy", TinyPointEnv(), learning_starts=10, policy_kwargs=dict(net_arch=[16]), buffer_size=1000)
    model.save(tmp_path / "model.zip")
    env = DummyVecEnv([MarkerEnv])
    player = zoo.HIROPlayer.load(tmp_path / "model.zip", env=env)
    assert player.replay_buffer.buffer_size == 1 and player.high_replay_buffer.buffer_size == 1
    obs = env.reset()
    _, state = player.predict(obs, episode_start=np.ones(1, dtype=bool), deterministic=True)
    assert state is not None
    (marker,) = env.get_attr("subgoals")
    np.testing.assert_allclose(marker[-1], state[0][0, :2])
    # an env without a marker: no-op
    zoo.show_subgoals(DummyVecEnv([TinyPointEnv]), state[0])


# ---------------------------------------------------------------------- record_video
def _gl_backend() -> str | None:
    for backend in (os.environ.get("MUJOCO_GL"), "egl", "osmesa"):
        if not backend:
            continue
        probe = "import mujoco; context = mujoco.GLContext(64, 64); context.make_current(); context.free()"
        result = subprocess.run(
            [sys.executable, "-c", probe], env={**SUBPROCESS_ENV, "MUJOCO_GL": backend}, capture_output=True, timeout=60
        )
        if result.returncode == 0:
            return backend
    return None


def test_record_video_writes_a_video(trained: tuple[Path, str]) -> None:
    backend = _gl_backend()
    if backend is None:
        pytest.skip("no headless OpenGL backend for MuJoCo (tried MUJOCO_GL=egl and osmesa)")
    cwd, _ = trained
    env = {**SUBPROCESS_ENV, "MUJOCO_GL": backend}
    args = ("--algo", "hiro", "--env", ENV_ID, "-f", "logs", "-n", "20", "-o", "videos")
    check(run("sb3_hiro.record_video", *args, cwd=cwd, env=env, timeout=180))
    videos = list((cwd / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


# ---------------------------------------------------------------------- Optuna
def test_sampler_scales_noise_to_the_task() -> None:
    units = zoo.noise_units(gym.make(ENV_ID))
    assert units["action"] == [1.0, 0.25] and "goal_xy" in units and "goal_full" in units
    params = {"c": 10, "exploration_noise_frac": 0.1, "high_exploration_noise_frac": 0.2, "goal_space": "xy"}
    hyperparams = zoo.convert_hiro_params(params, units)
    np.testing.assert_allclose(hyperparams["exploration_noise"], [0.1, 0.025])
    np.testing.assert_allclose(hyperparams["high_exploration_noise"], 0.2 * np.asarray(units["goal_xy"]))
    assert "exploration_noise_frac" not in hyperparams and hyperparams["c"] == 10


def test_optimize_two_workers_share_one_sqlite_study(tmp_path: Path) -> None:
    args = [
        *("-m", "sb3_hiro.train", "--algo", "hiro", "--env", ENV_ID, "-optimize", "--n-trials", "1", "-n", "300"),
        *("--n-evaluations", "1", "--eval-episodes", "1", "-f", "logs", "--num-threads", "1", "--no-optim-plots", *TINY),
    ]
    workers = [
        subprocess.Popen(
            [sys.executable, *args, "--seed", str(seed)],
            cwd=tmp_path,
            env=SUBPROCESS_ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for seed in (1, 2)
    ]
    outputs = [worker.communicate(timeout=180)[0] for worker in workers]
    for worker, output in zip(workers, outputs, strict=True):
        assert worker.returncode == 0, output[-5000:]
    # the embedded default storage and study name
    storage = f"sqlite:///{tmp_path / 'logs' / 'hiro' / 'optuna.db'}"
    study = optuna.load_study(study_name=f"hiro_{ENV_ID}", storage=storage)
    trials = study.get_trials(states=[optuna.trial.TrialState.COMPLETE])
    assert len(trials) == 2
    assert {"c", "goal_space", "learning_rate", "reward_scale", "exploration_noise_frac"} <= set(trials[0].params)
    assert trials[0].user_attrs["units"]["action"] == [1.0, 0.25]


# ---------------------------------------------------------------------- packaging
def test_non_editable_install_ships_hyperparams(tmp_path: Path) -> None:
    """A non-editable install (``pip install --target``, from a copy of the sources) finds the packaged hiro.yml."""
    source = tmp_path / "src"
    source.mkdir()
    for name in ("pyproject.toml", "setup.cfg", "README.md", "LICENSE"):
        if (ROOT / name).exists():
            shutil.copy(ROOT / name, source / name)
    for package in ("sb3_hiro", "sb3_hiro_envs"):
        shutil.copytree(ROOT / package, source / package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    target = tmp_path / "target"
    install = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index"]
    check(subprocess.run([*install, "--target", str(target), str(source)], capture_output=True, text=True, timeout=180))
    assert (target / "sb3_hiro" / "hyperparams" / "hiro.yml").is_file()
    probe = "import sb3_hiro.zoo as zoo; print(zoo.DEFAULT_HYPERPARAMS, zoo.DEFAULT_HYPERPARAMS.is_file())"
    env = {**SUBPROCESS_ENV, "PYTHONPATH": str(target)}
    output = check(subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, capture_output=True, text=True))
    path, found = output.split()[-2:]
    assert Path(path).is_relative_to(target) and found == "True"


def test_defaults_serve_the_zoo_facts_without_importing_rl_zoo3() -> None:
    """learning.py's processes take the hyperparams path and the evaluate check from sb3_hiro.defaults, which
    must stay free of rl-zoo3 (its import, with Optuna's plotting and matplotlib, costs seconds per process)."""
    from sb3_hiro import defaults

    assert zoo.DEFAULT_HYPERPARAMS == defaults.DEFAULT_HYPERPARAMS and zoo.accepts_evaluate is defaults.accepts_evaluate
    assert defaults.accepts_evaluate("PointMaze-v0") and not defaults.accepts_evaluate("Pendulum-v1")
    probe = "import sys, sb3_hiro.defaults; print(sorted(m for m in sys.modules if m.split('.')[0] in ('rl_zoo3', 'optuna')))"
    result = subprocess.run([sys.executable, "-c", probe], env=SUBPROCESS_ENV, capture_output=True, text=True)
    check(result)
    assert result.stdout.strip().splitlines()[-1] == "[]"


def test_eval_callback_logs_any_step_success_and_final_distance() -> None:
    from stable_baselines3.common.logger import configure

    model = HIRO("MlpPolicy", DummyVecEnv([TinyPointEnv]), buffer_size=100, high_buffer_size=100)
    model.set_logger(configure(None, [""]))
    callback = zoo.HIROEvalCallback(DummyVecEnv([TinyPointEnv]), n_eval_episodes=2)
    callback.init_callback(model)
    # episode 1 reaches the target mid-way and leaves it; episode 2 ends on it
    for info, done in [({"is_success": True, "distance": 0.1}, False), ({"is_success": False, "distance": 3.0}, True)]:
        callback._log_success_callback({"info": info, "done": done, "i": 0}, {})
    for info, done in [({"is_success": False, "distance": 2.0}, False), ({"is_success": True, "distance": 0.2}, True)]:
        callback._log_success_callback({"info": info, "done": done, "i": 0}, {})
    assert callback._is_success_buffer == [False, True]  # SB3's final-step success: 0.5
    assert model.logger.name_to_value["eval/any_step_success_rate"] == 1.0
    assert model.logger.name_to_value["eval/final_distance"] == pytest.approx(1.6)
