import os
import sys

# make tests/tiny_env.py importable as `tiny_env`
sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("MUJOCO_GL", "egl")
