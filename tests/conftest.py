import multiprocessing.util
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator

import pytest
import torch

# make the tests' helper modules (tests/tiny_env.py, tests/cpu_kind.py) importable
sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("MUJOCO_GL", "egl")

# Under pytest-xdist (the test command's `-n 2`), the workers share the cores: each keeps its
# share of PyTorch's threads rather than all of them, so that they do not oversubscribe the machine.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    torch.set_num_threads(max(1, (os.cpu_count() or 1) // _WORKERS))


@pytest.fixture(autouse=True, scope="session")
def _temp_files_in_a_folder_of_the_tests() -> Iterator[None]:
    """
    Temporary files of the tests and of the commands they start go in a folder of their own, removed when the
    process exits, not in the system's: SB3 makes an empty ``SB3-<date>`` log folder under
    ``tempfile.gettempdir()`` for every model built with ``verbose=0`` and no log path. The folder's path stays
    short: Ray puts its sockets under ``TMPDIR``, and a socket's path has at most 107 characters.
    """
    folder = tempfile.mkdtemp(prefix="sb3hiro-tests-")
    # removed at exit after multiprocessing's own temporary folder in it (its exit priority is -100)
    multiprocessing.util.Finalize(None, shutil.rmtree, args=(folder, True), exitpriority=-200)
    saved_tempdir, saved_env = tempfile.tempdir, os.environ.get("TMPDIR")
    tempfile.tempdir = os.environ["TMPDIR"] = folder
    yield
    tempfile.tempdir = saved_tempdir
    if saved_env is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = saved_env
