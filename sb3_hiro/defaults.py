"""
The packaged hyperparameters file and the evaluation protocol's env check, without rl-zoo3.

:mod:`sb3_hiro.zoo` imports rl-zoo3 (and through it Optuna's plotting and matplotlib, about 2 s);
scripts that only need these two facts (``benchmarks/learning.py``, in each of its run processes)
import them from here. :mod:`sb3_hiro.zoo` re-exports both.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator

#: rl-zoo3's name of the algorithm
ALGO = "hiro"
#: the packaged hyperparameters (one entry per registered task), rl-zoo3's default ``-conf`` for ``--algo hiro``
DEFAULT_HYPERPARAMS = Path(__file__).parent / "hyperparams" / f"{ALGO}.yml"


def accepts_evaluate(env_id: str) -> bool:
    """Whether the registered env ``env_id`` takes the ``evaluate`` keyword (the paper's evaluation target).

    :param env_id: A registered Gymnasium ID.
    """
    entry_point = gym.spec(env_id).entry_point
    creator = load_env_creator(entry_point) if isinstance(entry_point, str) else entry_point
    try:
        return "evaluate" in inspect.signature(creator).parameters  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
