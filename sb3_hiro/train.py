"""
``python -m sb3_hiro.train --algo hiro --env AntMaze-v0 ...``: rl-zoo3's train with HIRO registered.

rl-zoo3's own ``python -m rl_zoo3.train`` refuses ``--algo hiro`` (it checks the name against its
built-in table before any plugin is imported); this is the same train with HIRO added to that
table first, as rl-zoo3's ``train_sbx.py`` does for SBX.

All flags are rl-zoo3's own (``python -m sb3_hiro.train --help``). With ``--algo hiro`` and no
``-conf``, the hyperparameters come from the packaged ``hyperparams/hiro.yml``; the paper's tasks
are registered on import (no ``--gym-packages`` needed). See docs/ZOO.md.
"""

import rl_zoo3.train

from sb3_hiro import zoo


def main() -> None:
    zoo.register()
    # rl-zoo3 builds its experiment from this name at call time: HIRO's defaults on top of its own
    rl_zoo3.train.ExperimentManager = zoo.HIROExperimentManager  # type: ignore[misc]
    rl_zoo3.train.train()


if __name__ == "__main__":
    main()
