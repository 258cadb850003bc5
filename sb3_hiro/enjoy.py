"""
``python -m sb3_hiro.enjoy --algo hiro --env AntMaze-v0 -f logs/``: rl-zoo3's enjoy with HIRO registered.

All flags are rl-zoo3's own. The model is loaded without replay buffers; a task that takes
``evaluate`` runs on its evaluation target (``--env-kwargs evaluate:False`` for the training
targets), and renders show the current subgoal when the env has a marker (``set_subgoal``).
"""

import rl_zoo3.enjoy

from sb3_hiro import zoo


def main() -> None:
    zoo.register(player=True)
    rl_zoo3.enjoy.create_test_env = zoo.playback_env_factory(rl_zoo3.enjoy.create_test_env)  # type: ignore[assignment]
    rl_zoo3.enjoy.enjoy()


if __name__ == "__main__":
    main()
