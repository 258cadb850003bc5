"""
``python -m sb3_hiro.record_video --algo hiro --env AntMaze-v0 -f logs/ -n 500``: rl-zoo3's record_video
with HIRO registered.

All flags are rl-zoo3's own. The model is loaded without replay buffers, a task that takes
``evaluate`` runs on its evaluation target (``--env-kwargs evaluate:False`` for the training
targets), and the video shows the current subgoal marker. Without a display, MuJoCo renders with
EGL unless ``MUJOCO_GL`` is set (``MUJOCO_GL=osmesa`` for software rendering).
"""

import os
import runpy

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"  # before mujoco is imported: headless rendering

import rl_zoo3.utils

from sb3_hiro import zoo


def main() -> None:
    zoo.register(player=True)
    # rl-zoo3's record_video is a script (its code sits under ``if __name__ == "__main__"``) that
    # imports create_test_env from rl_zoo3.utils when it runs
    rl_zoo3.utils.create_test_env = zoo.playback_env_factory(rl_zoo3.utils.create_test_env)  # type: ignore[assignment]
    runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
