"""
The package as it would be published: the sdist and the wheel build, pass ``twine check``, and the
wheel, installed with its extras in a fresh virtual environment, imports and finds its data files
(the hyperparameter YAML, the envs' MuJoCo XML) from the installed copy, not from the checkout.

The fresh environment sees the test environment's packages (``--system-site-packages``) so that
nothing is downloaded: the extras' requirements are already installed there, and pip is run with
``--no-index``, so an extra whose requirements were missing would fail here rather than go online.
The wheel itself goes into the fresh environment, and the import there must find that copy.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("build") is None or importlib.util.find_spec("twine") is None,
    reason="needs the tests extra's build and twine",
)


@pytest.fixture(scope="module")
def dists(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The sdist and the wheel, built as ``python -m build`` does (the wheel from the sdist)."""
    out = tmp_path_factory.mktemp("dist")
    result = subprocess.run(
        [sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    (sdist,) = out.glob("sb3_hiro-*.tar.gz")
    (wheel,) = out.glob("sb3_hiro-*.whl")
    return {"sdist": sdist, "wheel": wheel}


def test_the_sdist_and_the_wheel_pass_twine_check(dists: dict[str, Path]) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "twine", "check", "--strict", str(dists["sdist"]), str(dists["wheel"])],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_wheel_holds_the_hyperparameters_and_the_env_assets(dists: dict[str, Path]) -> None:
    names = zipfile.ZipFile(dists["wheel"]).namelist()
    assert "sb3_hiro/hyperparams/hiro.yml" in names
    assert "sb3_hiro/py.typed" in names and "sb3_hiro_envs/py.typed" in names
    assert any(name.startswith("sb3_hiro_envs/assets/") and name.endswith(".xml") for name in names), names
    assert not any(name.startswith(("tests/", "benchmarks/", "docs/")) for name in names)


def test_the_wheel_with_its_extras_installs_and_imports_in_a_fresh_venv(dists: dict[str, Path], tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    # without a pip and setuptools of its own (the venv's bundled setuptools would shadow the newer one torch
    # asks for); the test environment's pip installs into it
    make_venv = [sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)]
    subprocess.run(make_venv, check=True, timeout=300)
    python = venv / ("Scripts" if os.name == "nt" else "bin") / "python"
    pip = [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-index"]
    # the wheel itself into the fresh environment (the test environment's own install of the same version, an
    # editable one, would otherwise count as installed), then its extras, whose requirements must all be met
    for args in (["--force-reinstall", "--no-deps", str(dists["wheel"])], [f"{dists['wheel']}[zoo,robotics]"]):
        install = subprocess.run([*pip, *args], capture_output=True, text=True, timeout=600)
        assert install.returncode == 0, install.stdout[-3000:] + install.stderr[-3000:]
    check = """
import sys
from importlib.resources import files

import gymnasium as gym
import yaml

import sb3_hiro
import sb3_hiro_envs

venv = sys.argv[1]
for module in (sb3_hiro, sb3_hiro_envs):
    assert module.__file__.startswith(venv), (module.__file__, "is not the installed wheel")
entries = yaml.safe_load((files("sb3_hiro") / "hyperparams" / "hiro.yml").read_text())
assert "AntMaze-v0" in entries and "PointMaze-v0" in entries, sorted(entries)
assert any(path.name.endswith(".xml") for path in (files("sb3_hiro_envs") / "assets").iterdir())
env = gym.make("AntMaze-v0")
env.reset(seed=0)
env.close()
import sb3_hiro.train  # the console script of the zoo extra imports
print("ok", sb3_hiro.__version__)
"""
    result = subprocess.run(
        [str(python), "-c", check, str(venv)],
        cwd=tmp_path,  # not the checkout: the import must find the installed copy
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": "", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert result.stdout.startswith("ok")
