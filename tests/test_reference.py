"""
The default path stays bit-identical for a fixed seed: a short training run's networks are compared
with a reference stored from an earlier version (``tests/data/reference_params_<capability>.npz``).

Regenerate the reference only where the arithmetic is meant to change, and say so in the commit:
``python tests/test_reference.py``. torch's CPU kernels round differently by instruction set, so there is
one reference per CPU capability (``torch.backends.cpu.get_cpu_capability()``, e.g. AVX512, AVX2); a CPU
without one skips the test.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

sys.path.insert(0, str(Path(__file__).parent))
from tiny_env import TinyPointEnv

from sb3_hiro import HIRO

CAPABILITY = th.backends.cpu.get_cpu_capability()
REFERENCE = Path(__file__).parent / "data" / f"reference_params_{CAPABILITY}.npz"
SETTINGS = {
    "sequential": {"overlap_high_level": False},
    "overlapped": {"overlap_high_level": True},
}


def reference_run(overlap_high_level: bool) -> dict[str, np.ndarray]:
    """400 steps of HIRO on TinyPointEnv, seed 0, one torch thread: every parameter of both levels."""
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
        )
        model.learn(400)
    finally:
        th.set_num_threads(threads)
    params = {}
    for level, policy in (("low", model.policy), ("high", model.high_policy)):
        for key, value in policy.state_dict().items():
            params[f"{level}.{key}"] = value.cpu().numpy()
    return params


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_training_matches_the_stored_reference(setting: str) -> None:
    if not REFERENCE.exists():
        pytest.skip(f"no reference stored for this CPU's capability {CAPABILITY} ({REFERENCE.name})")
    stored = np.load(REFERENCE)
    if str(stored["torch_version"]) != th.__version__.split("+")[0]:
        pytest.skip(f"the reference was stored with torch {stored['torch_version']}, this is {th.__version__}")
    params = reference_run(**SETTINGS[setting])
    for key, value in params.items():
        np.testing.assert_array_equal(value, stored[f"{setting}/{key}"], err_msg=key)


if __name__ == "__main__":
    arrays: dict[str, np.ndarray] = {"torch_version": np.array(th.__version__.split("+")[0])}
    for name, kwargs in SETTINGS.items():
        arrays |= {f"{name}/{key}": value for key, value in reference_run(**kwargs).items()}
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(REFERENCE, **arrays)
    print(f"wrote {REFERENCE} ({len(arrays)} arrays)")
