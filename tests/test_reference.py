"""
The default path stays bit-identical for a fixed seed: a short training run's networks are compared
with a reference stored from an earlier version (``tests/data/reference_params_<cpu kind>.npz``).

Regenerate the references only where the arithmetic is meant to change, and say so in the commit:
``python tests/test_reference.py`` on each kind of CPU. torch's CPU kernels round differently by
instruction set and, through MKL, by vendor, so there is one reference per kind of CPU
(``cpu_kind.cpu_kind()``, e.g. ``GenuineIntel_AVX512``, ``AuthenticAMD_AVX2``), compared bit for bit. A
CPU of another kind is compared with the stored reference nearest to its run, to float32 rounding
(kernels that round differently move these weights by at most about 3e-7 over the run; any change of
what is computed moves them by orders of magnitude more), so a change of behaviour fails there too.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

sys.path.insert(0, str(Path(__file__).parent))
from cpu_kind import cpu_kind
from tiny_env import TinyPointEnv

from sb3_hiro import HIRO

DATA = Path(__file__).parent / "data"
KIND = cpu_kind()
REFERENCE = DATA / f"reference_params_{KIND}.npz"
SETTINGS = {
    "sequential": {"overlap_high_level": False},
    "overlapped": {"overlap_high_level": True},
}
RTOL, ATOL = 1e-4, 1e-5  # float32 rounding of other kernels, accumulated over the run


def reference_run(overlap_high_level: bool, **kwargs: Any) -> dict[str, np.ndarray]:
    """400 steps of HIRO on TinyPointEnv, seed 0, one torch thread: every parameter of both levels.

    :param kwargs: HIRO arguments other than the reference's (for the test that a change is caught)
    """
    threads = th.get_num_threads()
    th.set_num_threads(1)
    try:
        env = make_vec_env(TinyPointEnv, n_envs=1, seed=0)
        model = HIRO(
            "MlpPolicy",
            env,
            seed=0,
            c=5,
            policy_kwargs={"net_arch": [32, 32]},
            learning_starts=50,
            buffer_size=2000,
            high_buffer_size=500,
            overlap_high_level=overlap_high_level,
            device="cpu",
            **kwargs,
        )
        model.learn(400)
    finally:
        th.set_num_threads(threads)
    params = {}
    for level, policy in (("low", model.policy), ("high", model.high_policy)):
        for key, value in policy.state_dict().items():
            params[f"{level}.{key}"] = value.cpu().numpy()
    return params


def _largest_difference(params: dict[str, np.ndarray], stored: np.lib.npyio.NpzFile, setting: str) -> float:
    return max(float(np.max(np.abs(value - stored[f"{setting}/{key}"]))) for key, value in params.items())


def _references() -> dict[str, np.lib.npyio.NpzFile]:
    """The stored references of this torch version, by file name."""
    torch_version = th.__version__.split("+")[0]
    references = {path.name: np.load(path) for path in sorted(DATA.glob("reference_params_*.npz"))}
    return {name: stored for name, stored in references.items() if str(stored["torch_version"]) == torch_version}


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_training_matches_the_stored_reference(setting: str) -> None:
    references = _references()
    if not references:
        pytest.skip(f"no reference stored with this torch ({th.__version__}) in {DATA}")
    params = reference_run(**SETTINGS[setting])
    if REFERENCE.name in references:  # this kind of CPU's own: bit for bit
        stored = references[REFERENCE.name]
        for key, value in params.items():
            np.testing.assert_array_equal(value, stored[f"{setting}/{key}"], err_msg=f"{key} ({REFERENCE.name})")
        return
    # another kind of CPU: the nearest reference, to float32 rounding
    name = min(references, key=lambda name: _largest_difference(params, references[name], setting))
    for key, value in params.items():
        np.testing.assert_allclose(
            value, references[name][f"{setting}/{key}"], rtol=RTOL, atol=ATOL, err_msg=f"{key} ({name}; CPU {KIND})"
        )


def test_the_tolerance_holds_the_kinds_of_cpu_and_catches_a_change() -> None:
    """The stored references of different kinds of CPU agree within the tolerance; a small change of what is
    computed (tau 0.005 -> 0.0051) does not."""
    references = _references()
    if not references:
        pytest.skip(f"no reference stored with this torch ({th.__version__}) in {DATA}")
    first, *others = references.values()
    for stored in others:
        for key in first.files:
            if "/" in key:
                np.testing.assert_allclose(stored[key], first[key], rtol=RTOL, atol=ATOL, err_msg=key)
    changed = reference_run(overlap_high_level=False, tau=0.0051)
    assert _largest_difference(changed, first, "sequential") > 100 * ATOL


if __name__ == "__main__":
    arrays: dict[str, np.ndarray] = {"torch_version": np.array(th.__version__.split("+")[0]), "cpu_kind": np.array(KIND)}
    for name, kwargs in SETTINGS.items():
        arrays |= {f"{name}/{key}": value for key, value in reference_run(**kwargs).items()}
    DATA.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(REFERENCE, **arrays)
    print(f"wrote {REFERENCE} ({len(arrays)} arrays)")
