"""
Every shell command in README.md and the Markdown pages under docs/ runs, as written, with only its sizes made tiny.

A doc's commands run in order (a training command before the enjoy that loads its model) in a
scratch folder that links the repository's ``benchmarks/`` and ``hyperparams/``. Commands that
share no ``results/<folder>`` share no files, so :func:`command_groups` splits a doc into such
groups, each a test of its own in its own scratch folder, which the test command's workers run
side by side; a group keeps its commands' order. :func:`tiny` shrinks step counts, evaluations,
trials and seeds; nothing else of a command changes. The only commands not run are those listed
in :data:`NOT_RUN`, each with the reason.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [
    "README.md",
    *sorted(str(path.relative_to(ROOT)) for path in (ROOT / "docs").rglob("*.md") if "_build" not in path.parts),
]

#: commands that are not run here, by a pattern they contain, with the reason
NOT_RUN = {
    "pytest": "the test command itself (CI runs it)",
    "-m sphinx": "the docs build (CI runs it, .ci/run)",
    "createdb": "needs a PostgreSQL server",
    "optuna create-study": "needs a PostgreSQL server",
    "postgresql://": "needs a PostgreSQL server",
    # `ray stop` ends every Ray cluster of the machine: one test runs them all, one cluster at a time
    "ray start": "run by tests/test_cluster.py, on a cluster of its own",
    "ray get-auth-token": "run by tests/test_cluster.py, for its cluster",
    "ray stop": "run by tests/test_cluster.py, on a cluster of its own",
    "--ray": "run by tests/test_cluster.py, on a cluster of its own",
}
#: the install steps of the set-up commands: done by CI's own install, dropped from a command
INSTALL = re.compile(r"(python -c \"import torch\" 2>/dev/null \|\| )?pip install [^;&|]*(\s*(&&|;)\s*)?")
TINY_HYPERPARAMS = "learning_starts:100"


def shell_commands(text: str) -> list[str]:
    """The commands of a markdown text's ``bash`` / ``sh`` / ``shell`` fences, continuation lines joined."""
    commands = []
    for block in re.findall(r"```(?:bash|sh|shell)\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                commands.append(line)
    return commands


def _set(command: str, flag: str, value: str, add: bool = True) -> str:
    """``flag value`` in the command: its value replaced where it is given, else appended (if ``add``)."""
    pattern = re.compile(rf"(?<!\S){re.escape(flag)}(\s+)(?:[^\s-][^\s]*(?:\s+(?!-)[^\s;&|#]+)*)")
    if pattern.search(command):
        return pattern.sub(lambda m: f"{flag}{m.group(1)}{value}", command, count=1)
    return _append(command, f"{flag} {value}") if add else command


def _append(command: str, extra: str) -> str:
    """Append arguments to the command, before a trailing comment or ``&`` (a backgrounded loop body)."""
    body, hash_, comment = command.partition(" #")
    match = re.search(r"\s*&\s*(done.*)?$", body)
    if match:
        return body[: match.start()] + f" {extra}" + body[match.start() :] + (hash_ + comment)
    return body.rstrip() + f" {extra}" + (f" #{comment}" if hash_ else "")


def tiny(command: str) -> str:
    """The command with its step counts, evaluations, trials and seeds made tiny; nothing else changes."""
    command = INSTALL.sub("", command).strip()
    # the model a --checkpoint run kept at evaluation N: the tiny runs evaluate (and keep a model) at step 300,
    # and a script's runs keep only their first seed (seed 0 where the script's seeds are its default 0 1 2)
    command = re.sub(r"_step\d+\.zip", "_step300.zip", command)
    command = re.sub(r"_seed\d+_step300\.zip", "_seed0_step300.zip", command)
    if "sb3_hiro.train" in command or "sb3-hiro-train" in command:
        for flag, value in (("-n", "300"), ("--eval-episodes", "1"), ("--n-evaluations", "1"), ("--n-trials", "1")):
            command = _set(command, flag, value, add=flag == "-n")
        command = _set(command, "--eval-freq", "150", add=False)
        command = _set(command, "--max-total-trials", "2", add=False)
        if " -params " in command:
            command = command.replace(" -params ", f" -params {TINY_HYPERPARAMS} ", 1)
        else:
            command = _append(command, f"-params {TINY_HYPERPARAMS}")
    elif "sb3_hiro.enjoy" in command or "sb3_hiro.record_video" in command:
        command = _set(command, "-n", "100")
    elif "benchmarks/learning.py" in command and "--plot-only" not in command:
        for flag, value in (("--steps", "300"), ("--eval-freq", "300"), ("--eval-episodes", "1")):
            command = _set(command, flag, value)
        seeds = re.search(r"--seeds((?:\s+\d+)+)", command)
        if seeds and len(seeds.group(1).split()) > 3:  # up to 3 seeds stay (later commands may load their models)
            command = command.replace(seeds.group(0), f"--seeds {seeds.group(1).split()[0]}", 1)
        command = _set(command, "--probe-trials", "1")
        command = _set(command, "--best-episodes", "1")
    elif "benchmarks/speed/throughput.py" in command:
        for flag, value in (
            ("--steps", "50"),
            ("--warmup", "50"),
            ("--repeats", "1"),
            ("--micro-repeats", "1"),
        ):
            command = _set(command, flag, value)
    elif "benchmarks/speed/env_throughput.py" in command:
        for flag, value in (("--steps", "200"), ("--point-steps", "200"), ("--rounds", "1")):
            command = _set(command, flag, value)
    elif "benchmarks/analysis/probe_low_level.py" in command:
        command = _set(command, "--trials", "2")
        command = _set(command, "--clone", "20", add=False)
    elif "benchmarks/peer_differences.sh" in command or "benchmarks/point_at_scale.sh" in command:
        own = re.search(r"(?<!\S)SEEDS=(\"[^\"]*\"|\S+)\s+", command)
        first = own.group(1).strip('"').split()[0] if own else "0"  # the first of the command's own seeds, or 0
        command = command.replace(own.group(0), "", 1) if own else command
        sizes = f"STEPS=300 SEEDS={first} EVAL_FREQ=300 EVAL_EPISODES=1 BEST_EPISODES=1 PROBE_TRIALS=1"
        command = f"{sizes} {command}"
    elif "benchmarks/dict_envs.sh" in command:
        sizes = "SEEDS=0 STEPS=300 EVAL_FREQ=300 ANT_STEPS=300 ANT_EVAL_FREQ=300 EVAL_EPISODES=1 BEST_EPISODES=1"
        command = f"{sizes} {command}"
    elif "benchmarks/robotics_ant_defaults.sh" in command:
        command = f"STEPS=300 EVAL_FREQ=300 EVAL_EPISODES=1 PROBE_TRIALS=1 {command}"
    elif "benchmarks/analysis/plot_trajectories.py" in command:
        command = _set(command, "--episodes", "1")
    elif "benchmarks/analysis/upright_share.py" in command:
        command = _set(command, "--random-episodes", "1", add=False)
    return command


def test_tiny_shrinks_sizes_only() -> None:
    assert tiny("python -m sb3_hiro.train --algo hiro --env AntMaze-v0 --eval-freq 50000 --eval-episodes 50") == (
        f"python -m sb3_hiro.train --algo hiro --env AntMaze-v0 --eval-freq 150 --eval-episodes 1 -n 300 "
        f"-params {TINY_HYPERPARAMS}"
    )
    assert tiny("python benchmarks/learning.py --algos hiro td3 --seeds 0 1 2 --steps 150000 --out results/x") == (
        "python benchmarks/learning.py --algos hiro td3 --seeds 0 1 2 --steps 300 --out results/x --eval-freq 300 "
        "--eval-episodes 1 --probe-trials 1 --best-episodes 1"
    )
    assert "--seeds 3 --steps 300" in tiny("python benchmarks/learning.py --seeds 3 4 5 6 --steps 9")
    train = "python -m sb3_hiro.train --algo hiro --env PointMaze-v0"
    loop = f"for i in 1 2; do {train} -optimize --n-trials 5 -n 200000 & done; wait"
    assert tiny(loop) == (
        "for i in 1 2; do python -m sb3_hiro.train --algo hiro --env PointMaze-v0 -optimize --n-trials 1 -n 300 "
        f"-params {TINY_HYPERPARAMS} & done; wait"
    )
    figure = (
        "python benchmarks/analysis/plot_trajectories.py --model results/x/checkpoints/hiro_seed2_step650000.zip --episodes 1"
    )
    assert tiny(figure) == figure.replace("seed2_step650000", "seed0_step300")
    setup = 'python -c "import torch" 2>/dev/null || pip install torch==2.13.0; pip install -e ".[zoo]" && '
    assert tiny(setup + train + " -n 20000") == f"{train} -n 300 -params {TINY_HYPERPARAMS}"
    study = "bash benchmarks/robotics_ant_defaults.sh results/x range2 default"
    assert tiny(study) == f"STEPS=300 EVAL_FREQ=300 EVAL_EPISODES=1 PROBE_TRIALS=1 {study}"
    upright = "python benchmarks/analysis/upright_share.py --env AntMaze-v0 --random-episodes 10 --out results/x/r.csv"
    assert tiny(upright) == upright.replace("--random-episodes 10", "--random-episodes 1")
    buffer = "python benchmarks/analysis/upright_share.py --env AntMaze-v0 --buffer results/x/b.pkl"
    assert tiny(buffer) == buffer
    scale = 'ALGOS=hiro SEEDS="0 1 2" PARALLEL=1 bash benchmarks/point_at_scale.sh PointPush-v0 results/x'
    assert tiny(scale) == (
        "STEPS=300 SEEDS=0 EVAL_FREQ=300 EVAL_EPISODES=1 BEST_EPISODES=1 PROBE_TRIALS=1 "
        "ALGOS=hiro PARALLEL=1 bash benchmarks/point_at_scale.sh PointPush-v0 results/x"
    )
    assert tiny(scale.replace('"0 1 2"', '"1 2 0"')) == (
        "STEPS=300 SEEDS=1 EVAL_FREQ=300 EVAL_EPISODES=1 BEST_EPISODES=1 PROBE_TRIALS=1 "
        "ALGOS=hiro PARALLEL=1 bash benchmarks/point_at_scale.sh PointPush-v0 results/x"
    )


def results_folders(command: str) -> list[str]:
    """The ``results/<folder>`` names a command reads or writes (the first path component only)."""
    return sorted(set(re.findall(r"(?<![\w/])results/([\w.-]+)", command)))


def command_groups(commands: list[str]) -> list[list[str]]:
    """The commands in groups that name no ``results/`` folder in common, each in the doc's order.

    Two commands are in one group when they name a common ``results/<folder>``, directly or through
    other commands (a ``cp`` of two folders' CSVs joins both). The commands that name no ``results/``
    folder (the zoo's, which share ``logs/``; those writing a script's default folder) make one group.
    """
    parent: dict[str, str] = {}

    def root(name: str) -> str:
        while parent.setdefault(name, name) != name:
            name = parent[name]
        return name

    for command in commands:
        folders = results_folders(command)
        for folder in folders:
            parent[root(folder)] = root(folders[0])
    groups: dict[str, list[str]] = {}
    for command in commands:
        folders = results_folders(command)
        groups.setdefault(root(folders[0]) if folders else "", []).append(command)
    return list(groups.values())


def runnable_commands(doc: str) -> list[str]:
    """The doc's shell commands, less those of :data:`NOT_RUN`."""
    return [c for c in shell_commands((ROOT / doc).read_text()) if not any(p in c for p in NOT_RUN)]


def _doc_groups() -> list:
    """A ``(doc, group)`` parameter for each doc's command groups, named by the doc and the group's folder."""
    params = []
    for doc in DOCS:
        commands = runnable_commands(doc)
        groups = command_groups(commands) or [[]]
        for group in groups:
            folders = results_folders(" ".join(group))
            name = f"{doc}:results/{folders[0]}" if folders else doc
            params.append(pytest.param(doc, group, id=name))
    return params


def test_command_groups_join_commands_through_shared_folders() -> None:
    commands = [
        "python benchmarks/learning.py --out results/a",
        "python -m sb3_hiro.train --algo hiro --env PointMaze-v0",
        "python benchmarks/learning.py --out results/b",
        "cp results/a/runs/*.csv results/b/runs/*.csv results/c/runs/",
        "python benchmarks/learning.py --out results/d",
        "python -m sb3_hiro.enjoy --algo hiro --env PointMaze-v0 -f logs/",
        "python benchmarks/learning.py --plot-only --out results/c",
    ]
    assert command_groups(commands) == [
        [commands[0], commands[2], commands[3], commands[6]],
        [commands[1], commands[5]],
        [commands[4]],
    ]
    assert results_folders("probe --model results/x/models/m.zip --out results/x_y") == ["x", "x_y"]
    assert results_folders("python benchmarks/speed/env_throughput.py --steps 200") == []


def test_every_documented_command_is_in_one_group() -> None:
    for doc in DOCS:
        commands = runnable_commands(doc)
        grouped = [c for d, group in (p.values for p in _doc_groups()) if d == doc for c in group]
        assert sorted(grouped) == sorted(commands), doc


@pytest.mark.parametrize(("doc", "commands"), _doc_groups())
def test_every_documented_command_runs(doc: str, commands: list[str], tmp_path: Path) -> None:
    for name in ("benchmarks", "hyperparams"):
        (tmp_path / name).symlink_to(ROOT / name)
    shutil.copyfile(ROOT / "sb3_hiro" / "hyperparams" / "hiro.yml", tmp_path / "my_hiro.yml")  # "your own file"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    ran = 0
    for command in commands:
        small = tiny(command)
        if not small:
            continue  # an install step only
        result = subprocess.run(["bash", "-c", small], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, (
            f"{doc}: `{command}`\nran as `{small}`\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
        )
        ran += 1
    assert ran > 0 or not any(tiny(command) for command in commands)  # a doc of install steps only runs none


@pytest.mark.parametrize("doc", DOCS)
def test_every_relative_link_resolves(doc: str) -> None:
    """Each relative link of a doc names a file or folder that the repository holds (a clean clone has it)."""
    path = ROOT / doc
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text()):
        target = target.split("#")[0]
        if target and "://" not in target and not target.startswith("mailto:"):
            if not (path.parent / target).exists():
                broken.append(target)
    assert not broken, f"{doc} links to paths the repository does not hold: {broken}"


def test_committed_results_are_not_ignored() -> None:
    """``docs/results/<experiment>/runs/*.csv`` (the per-seed CSVs) are not caught by an ignore rule."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    probe = "docs/results/experiment/runs/hiro_seed0.csv"
    ignored = subprocess.run(["git", "check-ignore", "-q", "--no-index", probe], cwd=ROOT)
    assert ignored.returncode == 1, f"{probe} is ignored by .gitignore"


def python_examples(text: str) -> list[str]:
    """The code of a markdown text's ``python`` fences."""
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


#: a script to save and run (its first line names the file), rather than code to paste
SCRIPT = re.compile(r"\A# (\S+\.py)\n")


@pytest.mark.parametrize("doc", [doc for doc in DOCS if python_examples((ROOT / doc).read_text())])
def test_every_python_example_runs(doc: str, tmp_path: Path, monkeypatch) -> None:
    """A doc's ``python`` examples run as written, in order and sharing their names (a reader pasting
    them one after the other), with ``learn``'s steps made tiny. ``env``, where an example takes the
    user's own, is AntMaze-v0 (a Box env whose dims the examples name). A script (first line
    ``# name.py``) is saved under its name and run with ``--help``."""
    import gymnasium as gym

    import sb3_hiro_envs  # noqa: F401  (the IDs the examples name)

    monkeypatch.chdir(tmp_path)  # anything an example writes stays in the scratch folder
    namespace = {"env": gym.make("AntMaze-v0")}
    for number, code in enumerate(python_examples((ROOT / doc).read_text())):
        script = SCRIPT.match(code)
        if script:
            path = tmp_path / script.group(1)
            path.write_text(code)
            result = subprocess.run([sys.executable, path.name, "--help"], capture_output=True, text=True, timeout=300)
            assert result.returncode == 0, f"{doc}: {path.name}\n{result.stderr[-3000:]}"
            continue
        small = re.sub(r"\.learn\([^)]*\)", ".learn(64)", code)
        exec(compile(small, f"{doc}, python example {number}", "exec"), namespace)


def test_the_documented_signature_shows_the_real_defaults() -> None:
    """The HIRO page's ``HIRO(...)`` signature gives each argument its default, as ``HIRO.__init__`` has it."""
    import ast
    import inspect

    from sb3_hiro import HIRO

    (call,) = [
        node.value
        for code in python_examples((ROOT / "docs" / "hiro.md").read_text())
        for node in ast.parse(code).body
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call) and getattr(node.value.func, "id", "") == "HIRO"
    ]
    defaults = inspect.signature(HIRO.__init__).parameters
    shown = {keyword.arg: ast.literal_eval(keyword.value) for keyword in call.keywords}
    assert len(shown) > 15
    wrong = {name: (value, defaults[name].default) for name, value in shown.items() if defaults[name].default != value}
    assert not wrong, f"docs/hiro.md shows (shown, real): {wrong}"
