import os
import sys

import torch

# make the tests' helper modules (tests/tiny_env.py, tests/cpu_kind.py) importable
sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("MUJOCO_GL", "egl")

# Under pytest-xdist (the test command's `-n 2`), the workers share the cores: each keeps its
# share of PyTorch's threads rather than all of them, so that they do not oversubscribe the machine.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    torch.set_num_threads(max(1, (os.cpu_count() or 1) // _WORKERS))
