"""Checks of command-line arguments shared by the benchmark scripts: a usage error that names the flag, its
value and what is allowed, before any run starts, instead of a traceback from deep inside a run."""

from __future__ import annotations

import argparse
import ast
import importlib
import os
from collections.abc import Iterable
from typing import Any


def check_model_file(parser: argparse.ArgumentParser, flag: str, path: str | None) -> None:
    """Stop unless ``path`` (if given) names a saved model, as SB3's ``load`` finds it (with or without ``.zip``).

    :param parser: The script's parser (its ``error`` prints the usage and exits with status 2).
    :param flag: The flag's name, e.g. ``"--model"``.
    :param path: Its value.
    """
    if path is not None and not (os.path.isfile(path) or os.path.isfile(f"{path}.zip")):
        parser.error(f"{flag} {path}: no such model file")


def import_gym_packages(packages: Iterable[str]) -> None:
    """Import the modules that register the envs (``--gym-packages``, as rl-zoo3's), in this process.

    :param packages: Module names, e.g. ``["gymnasium_robotics"]``.
    """
    import gymnasium as gym

    for name in packages:
        module = importlib.import_module(name)
        if hasattr(gym, "register_envs"):
            gym.register_envs(module)


def check_env_id(parser: argparse.ArgumentParser, flag: str, env_id: str, gym_packages: Iterable[str] = ()) -> None:
    """Stop unless ``env_id`` is a registered Gymnasium ID once ``gym_packages`` are imported.

    :param parser: The script's parser.
    :param flag: The flag's name, e.g. ``"--env"``.
    :param env_id: Its value (``module:ID`` imports the module, as ``gymnasium.make`` does).
    :param gym_packages: Modules to import first, to register their envs.
    """
    import gymnasium as gym

    import sb3_hiro_envs  # noqa: F401  (the paper's tasks)

    import_gym_packages(gym_packages)
    module, _, name = env_id.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        gym.spec(name)
    except ImportError as error:
        parser.error(f"{flag} {env_id}: {error}")
    except gym.error.Error as error:
        hint = "an env of another package needs its module imported: --gym-packages where the script has it"
        parser.error(f"{flag} {env_id}: {error} ({hint})")


def check_positive(parser: argparse.ArgumentParser, **flags: float | None) -> None:
    """Stop unless every given value is positive; keywords name the flags (``eval_freq`` is ``--eval-freq``).

    :param parser: The script's parser.
    :param flags: The values, None for a flag not given.
    """
    for name, value in flags.items():
        if value is not None and not value > 0:
            parser.error(f"--{name.replace('_', '-')} must be a positive number, got {value}")


def parse_key_values(pairs: Iterable[str], flag: str = "--set", of: str = "a HIRO argument") -> dict[str, Any]:
    """
    ``KEY=VALUE`` pairs (``--set``, ``--env-kwargs``) as keyword arguments.

    A value is a Python literal (``0.1``, ``None``, ``(0, 1)``) where it parses as one, else the string as written
    (a path, a function's name).

    :param pairs: the flag's ``KEY=VALUE`` words
    :param flag: the flag, for the error
    :param of: what a key names, for the error
    :raises ValueError: for a word without ``=`` or whose key is not an identifier
    """
    values = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.isidentifier():
            raise ValueError(f"{flag} expects KEY=VALUE with KEY {of}, got {pair!r}")
        try:
            values[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            values[key] = value
    return values
