"""``benchmarks/learning.py --ray``: the runs of a table as Ray tasks, with the same files as the process pool."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
LEARNING = ROOT / "benchmarks" / "learning.py"
#: a tiny two-seed table on PointMaze-v0
TINY = ["--env", "PointMaze-v0", "--algos", "hiro", "--seeds", "0", "1", "--eval-episodes", "1", "--probe-trials", "0"]


@pytest.fixture(scope="module")
def learning() -> ModuleType:
    spec = importlib.util.spec_from_file_location("learning_cluster", LEARNING)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _usage_error(learning: ModuleType, argv: list[str], monkeypatch, capsys) -> str:
    monkeypatch.setattr(sys, "argv", ["learning.py", *argv])
    with pytest.raises(SystemExit) as exit_info:
        learning.main()
    assert exit_info.value.code == 2
    return capsys.readouterr().err


def test_ray_without_the_extra_is_an_error_naming_it(learning: ModuleType, monkeypatch, capsys, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    err = _usage_error(learning, [*TINY, "--ray", "--out", str(tmp_path)], monkeypatch, capsys)
    assert "--ray needs Ray" in err and 'pip install -e ".[cluster]"' in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("flag", [["--storage", "shared"], ["--cpus-per-run", "2"]])
def test_cluster_flags_without_ray_are_an_error(learning: ModuleType, flag: list[str], monkeypatch, capsys, tmp_path) -> None:
    err = _usage_error(learning, [*TINY, *flag, "--out", str(tmp_path)], monkeypatch, capsys)
    assert f"{flag[0]} applies to --ray runs only" in err


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        (["--cpus-per-run", "0"], "--cpus-per-run must be a positive number of CPUs, got 0.0"),
        (["--max-retries", "-1"], "--max-retries must be 0 or more, got -1"),
        (["--storage", "s3://bucket/results"], "--storage s3://bucket/results: give a directory that every node mounts"),
    ],
)
def test_bad_cluster_flags_are_an_error(learning: ModuleType, flag, message, monkeypatch, capsys, tmp_path) -> None:
    pytest.importorskip("ray")
    err = _usage_error(learning, [*TINY, "--ray", *flag, "--out", str(tmp_path)], monkeypatch, capsys)
    assert message in err


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return [{key: value for key, value in row.items() if key != "wall_s"} for row in csv.DictReader(f)]


def _learning(*argv: str, cwd: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    env = {**(env or os.environ), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "RAY_DEDUP_LOGS": "0"}
    return subprocess.Popen(
        [sys.executable, str(LEARNING), *argv], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _cluster_page_commands() -> dict[str, str]:
    """docs/cluster.md's commands: the token, the head's start, the table's command and the stop (the install
    step and the join of another node are not run: CI's install has the extra, and a second node needs a second
    machine)."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", (ROOT / "docs" / "cluster.md").read_text(), flags=re.S):
        commands += [line.strip() for line in block.replace("\\\n", " ").splitlines() if line.strip()]
    token = next(c for c in commands if c.startswith("ray get-auth-token"))
    head = next(c for c in commands if c.startswith("ray start --head"))
    table = next(c for c in commands if "benchmarks/learning.py" in c and "--ray" in c)
    stop = next(c for c in commands if c.startswith("ray stop"))
    page = {"token": token, "head": head, "table": table, "stop": stop}
    assert {c for c in commands if c.startswith(("pip install", "ray start --address"))} | set(page.values()) == set(commands)
    return page


def _tiny_table(command: str, storage: Path) -> list[str]:
    """The page's table command at tiny size (2 seeds, 300 steps), its storage in the test's folder."""
    argv = shlex.split(command)[1:]  # without "python"
    sizes = {"--steps": "300", "--eval-freq": "300", "--eval-episodes": "1", "--storage": str(storage)}
    for flag, value in sizes.items():
        argv[argv.index(flag) + 1] = value
    seeds = argv.index("--seeds")
    end = next(i for i in range(seeds + 1, len(argv)) if argv[i].startswith("--"))
    argv[seeds + 1 : end] = ["0", "1"]
    return [*argv[1:], "--probe-trials", "0", "--best-episodes", "1"]  # argv[0] is benchmarks/learning.py


def test_a_ray_cluster_gives_the_process_pools_files_and_restarts_a_killed_run(tmp_path: Path) -> None:
    """
    On a local Ray cluster of 2 CPUs, started and stopped by docs/cluster.md's commands: the page's table
    command runs (tiny); a two-seed table gives the process pool's CSVs (all but the wall time); a run whose
    worker is killed after its first checkpoint is retried, resumes from that checkpoint and ends with each
    evaluation row once.
    """
    pytest.importorskip("ray")
    page = _cluster_page_commands()
    # a home of the test's own, where the page's token command writes the cluster's token (~/.ray/auth_token)
    home = tmp_path / "home"
    home.mkdir()
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "HOME": str(home)}
    token = subprocess.run(shlex.split(page["token"]), env=env, capture_output=True, text=True, timeout=120)
    if token.returncode != 0:  # a Ray release without token authentication has no such command, and needs none
        assert "No such command" in token.stderr, token.stderr
    port = _free_port()
    head = page["head"].replace("--port 6379", f"--port {port}") + " --num-cpus 2 --include-dashboard false"
    subprocess.run(shlex.split(head), check=True, env=env, capture_output=True, timeout=240)
    address = f"127.0.0.1:{port}"
    try:
        # the page's command, as written but for its sizes
        table = _learning(*_tiny_table(page["table"], tmp_path / "mnt"), cwd=tmp_path, env=env)
        table_log = table.communicate(timeout=600)[0]
        assert table.returncode == 0, table_log
        assert (tmp_path / "results" / "antpush_3m" / "summary.csv").exists(), table_log
        assert {p.name for p in (tmp_path / "results" / "antpush_3m" / "runs").iterdir()} == {
            "hiro_seed0.csv",
            "hiro_seed1.csv",
        }

        # the same table in the process pool and on Ray
        short = [*TINY, "--steps", "200", "--eval-freq", "100", "--best-episodes", "1"]
        pool = _learning(*short, "--out", str(tmp_path / "pool"), cwd=tmp_path, env=env)
        pool_log = pool.communicate(timeout=600)[0]
        assert pool.returncode == 0, pool_log
        on_ray = ["--ray", address, "--storage", str(tmp_path / "shared"), "--out", str(tmp_path / "ray")]
        cluster = _learning(*short, *on_ray, cwd=tmp_path, env=env)
        cluster_log = cluster.communicate(timeout=600)[0]
        assert cluster.returncode == 0, cluster_log
        for name in ("runs/hiro_seed0.csv", "runs/hiro_seed1.csv", "best/hiro_seed0.csv", "best/hiro_seed1.csv"):
            assert _rows(tmp_path / "ray" / name) == _rows(tmp_path / "pool" / name), name
        assert (tmp_path / "ray" / "summary.csv").exists() and (tmp_path / "ray" / "curves.png").exists()

        # a worker killed after the run's first checkpoint: Ray retries the task, which resumes from it
        steps, freq = 1500, 100
        out = tmp_path / "killed"
        long = [*TINY, "--seeds", "0", "--steps", str(steps), "--eval-freq", str(freq), "--best-episodes", "0"]
        driver = _learning(*long, "--checkpoint", "--ray", address, "--out", str(out), cwd=tmp_path, env=env)
        marker, first_checkpoint = out / "ray" / "hiro_seed0.json", out / "checkpoints" / "hiro_seed0_step200.zip"
        deadline = time.time() + 300
        while not (first_checkpoint.exists() and marker.exists()) and time.time() < deadline and driver.poll() is None:
            time.sleep(0.2)
        assert first_checkpoint.exists(), "the run kept no checkpoint"
        os.kill(json.loads(marker.read_text())["pid"], signal.SIGKILL)
        killed_log = driver.communicate(timeout=600)[0]
        assert driver.returncode == 0, killed_log
        assert json.loads(marker.read_text())["attempts"] == 2, killed_log
        rows = _rows(out / "runs" / "hiro_seed0.csv")
        assert [int(row["step"]) for row in rows] == list(range(freq, steps + 1, freq)), killed_log
        assert "resumed from" in killed_log
    finally:
        subprocess.run([*shlex.split(page["stop"]), "--force"], env=env, capture_output=True, timeout=120)
