"""
The checks of :class:`sb3_hiro.HIRO`'s arguments and the resolution of its goal spec (Box and Dict observations).

Bad input gets a ``ValueError`` (or ``TypeError``) naming the argument, the value and what is allowed,
before anything is built.
"""

from __future__ import annotations

import dataclasses
import io
import json
import pathlib
import re
import zipfile
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from stable_baselines3.td3.policies import TD3Policy

from sb3_hiro.correction import CORRECTION_DTYPES, CORRECTIONS
from sb3_hiro.dict_obs import DictLayout, check_goal_keys, dict_goal_spec, env_dict_goal_spec, goal_keys_text
from sb3_hiro.goals import INTRINSIC_REWARDS, GoalSpec
from sb3_hiro.observations import flat_space
from sb3_hiro.policies import MultiInputPolicy
from sb3_hiro.representation import GOAL_REPRESENTATIONS, RepresentationReplayBuffer
from sb3_hiro.td3_learner import CRITIC_LOSSES
from sb3_hiro.variants import GoalRelabelReplayBuffer

#: saved parameters that only a HIRO model has
HIRO_SAVED_KEYS = ("c", "high_buffer_size", "high_train_freq")


def per_dim(value: Any, dims: int) -> np.ndarray | None:
    """A float or one value per dim as a float64 vector of ``dims`` values; ``None`` if it is neither."""
    if isinstance(value, (str, bool)) or value is None:
        return None
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):  # e.g. a list with a string in it
        return None
    if array.ndim > 1 or (array.ndim == 1 and array.shape[0] != dims):
        return None
    return np.broadcast_to(array, (dims,))


def noise_vector(name: str, value: Any, dims: int, units: str) -> np.ndarray:
    """A noise std or clip given as a float or one value per dim, as a float32 vector of ``dims`` values."""
    array = per_dim(value, dims)
    if array is None or not np.all(array >= 0):
        raise ValueError(f"`{name}` must be a float >= 0 or a list of {dims} floats >= 0 (one per {units} dim), got {value!r}")
    return array.astype(np.float32)


def is_number(value: Any, integer: bool = False) -> bool:
    """Whether ``value`` is a finite number (an integer if ``integer``), not a bool."""
    kinds = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    return isinstance(value, kinds) and not isinstance(value, (bool, np.bool_)) and bool(np.isfinite(value))


def check_positive(name: str, value: Any, integer: bool = False) -> None:
    """Raise a ValueError naming the argument unless ``value`` is a positive number (integer)."""
    if not is_number(value, integer) or not value > 0:
        kind = "a positive integer" if integer else "positive"
        raise ValueError(f"`{name}` must be {kind}, got {value!r}")


def check_in_range(name: str, value: Any, low: float, high: float, low_open: bool = False) -> None:
    """Raise a ValueError naming the argument unless ``value`` is a number in [low, high] (``(low, high]`` if ``low_open``)."""
    if not is_number(value) or not (low < value if low_open else low <= value) or not value <= high:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ValueError(f"`{name}` must be in {interval}, got {value!r}")


def check_learning_rate(name: str, value: Any) -> None:
    """Raise a ValueError naming the argument unless ``value`` is ``None``, a float >= 0 or a schedule."""
    if value is not None and not callable(value) and not (is_number(value) and value >= 0):
        raise ValueError(f"`{name}` must be a float >= 0 or a schedule (a callable of the remaining progress), got {value!r}")


def check_one_of(name: str, value: Any, allowed: Any) -> None:
    """Raise a ValueError naming the argument, its value and the allowed values if ``value`` is not one of them."""
    try:
        known = value in allowed
    except TypeError:  # an unhashable value (a list, say) is none of them
        known = False
    if not known:
        raise ValueError(f"Unknown {name}={value!r}; allowed values are {list(allowed)}")


def check_integer_at_least(name: str, value: Any, minimum: int) -> None:
    """Raise a ValueError naming the argument unless ``value`` is an integer >= ``minimum``."""
    if not is_number(value, integer=True) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}")


def check_policy_class(policy_class: Any, aliases: Mapping[str, Any]) -> None:
    """Raise a TypeError unless ``policy_class`` is an SB3 ``TD3Policy`` class (both levels are TD3 policies)."""
    if not (isinstance(policy_class, type) and issubclass(policy_class, TD3Policy)):
        raise TypeError(
            f"`policy` must be one of {list(aliases)} or a subclass of stable_baselines3's TD3Policy "
            f"(HIRO's two levels are TD3 policies), got {policy_class!r}"
        )


def checked_train_freq(train_freq: Any) -> Any:
    """
    ``train_freq`` as SB3 reads it, after checking it: a list (as YAML and JSON spell the tuple) as its tuple.

    :param train_freq: an int, or a (frequency, "step" or "episode") tuple or list
    :return: the int or the tuple
    """
    if isinstance(train_freq, list):  # SB3's conversion would read a list as a step count
        train_freq = tuple(train_freq)
    # SB3 collects ``frequency`` steps or episodes per rollout: 0 (or less) would collect none, and learn() hang
    frequency = train_freq[0] if isinstance(train_freq, tuple) and train_freq else train_freq
    if not is_number(frequency, integer=True) or frequency < 1:
        raise ValueError(
            f"`train_freq` must be a positive integer or a (positive integer, 'step' or 'episode') tuple, got {train_freq!r}"
        )
    return train_freq


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space, policy_class: type) -> None:
    """Raise a ValueError unless the spaces are HIRO's: a Box action, a flat Box or a Dict observation (MultiInputPolicy)."""
    if not isinstance(action_space, spaces.Box):
        raise ValueError(
            f"HIRO needs a continuous action space: env action_space={action_space} is not a gymnasium.spaces.Box"
        )
    dict_policy = issubclass(policy_class, MultiInputPolicy)
    if isinstance(observation_space, spaces.Dict):
        if not dict_policy:
            raise ValueError(
                f"HIRO's policy {policy_class.__name__} needs a Box observation space; for this Dict observation "
                f"space ({list(observation_space.spaces)}) use policy='MultiInputPolicy'"
            )
    elif not isinstance(observation_space, spaces.Box):
        raise ValueError(
            f"HIRO needs a Box observation space (policy='MlpPolicy') or a goal-conditioned Dict one "
            f"(policy='MultiInputPolicy'), got observation_space={observation_space}; flatten it, e.g. with "
            "gymnasium.wrappers.FlattenObservation"
        )
    elif dict_policy:
        raise ValueError(
            f"policy='MultiInputPolicy' is for Dict observations; this env's is {observation_space}: use 'MlpPolicy'"
        )
    elif len(observation_space.shape) != 1:
        raise ValueError(f"HIRO needs a flat (1-D) Box observation space, got shape {observation_space.shape}")


def check_numbers(model: Any) -> None:
    """
    Check the numeric arguments of a HIRO model (sizes, rates, discounts, counts).

    :param model: the HIRO model whose arguments to check
    """
    check_positive("c", model.c, integer=True)
    check_positive("reward_scale", model.reward_scale)
    check_in_range("tau", model.tau, 0.0, 1.0, low_open=True)
    check_in_range("gamma", model.gamma, 0.0, 1.0)
    if model.high_gamma is not None:
        check_in_range("high_gamma", model.high_gamma, 0.0, 1.0)
    check_learning_rate("learning_rate", model.learning_rate)
    check_learning_rate("actor_learning_rate", model.actor_learning_rate)
    check_learning_rate("high_learning_rate", model.high_learning_rate)
    check_learning_rate("high_actor_learning_rate", model.high_actor_learning_rate)
    # a whole float (rl-zoo YAML's ``!!float 1e4``) counts as SB3's TD3 takes it
    starts = model.learning_starts
    if not is_number(starts) or starts < 0 or starts != int(starts):
        raise ValueError(f"`learning_starts` must be an integer >= 0, got {starts!r}")
    if not is_number(model.gradient_steps, integer=True) or model.gradient_steps < -1:
        raise ValueError(
            "`gradient_steps` must be an integer >= 0, or -1 (as many as the rollout's env steps), "
            f"got {model.gradient_steps!r}"
        )
    check_integer_at_least("high_gradient_steps", model.high_gradient_steps, 0)
    check_positive("correction_std_scale", model.correction_std_scale)
    for name in ("high_train_freq", "policy_delay", "buffer_size", "batch_size", "high_buffer_size"):
        check_positive(name, getattr(model, name), integer=True)
    if model.high_batch_size is not None:
        check_positive("high_batch_size", model.high_batch_size, integer=True)
    decay = model.critic_weight_decay
    if isinstance(decay, bool) or not (isinstance(decay, (int, float, np.floating, np.integer)) and decay >= 0):
        raise ValueError(f"`critic_weight_decay` must be a float >= 0, got {decay!r}")
    check_integer_at_least("n_correction_samples", model.n_correction_samples, 0)
    check_positive("sparse_reward_radius", model.sparse_reward_radius)
    check_positive("intrinsic_reward_scale", model.intrinsic_reward_scale)
    check_positive("pretrain_goal_std_scale", model.pretrain_goal_std_scale)
    check_in_range("low_relabel_fraction", model.low_relabel_fraction, 0.0, 1.0)
    if not isinstance(model.low_pretrain_steps, (int, np.integer)) or model.low_pretrain_steps < 0:
        raise ValueError(f"`low_pretrain_steps` must be an integer >= 0, got {model.low_pretrain_steps!r}")


def check_choices(model: Any) -> None:
    """
    Check the named choices of a HIRO model (correction, losses, rewards, the variants' buffer classes).

    :param model: the HIRO model whose arguments to check
    """
    check_one_of("correction", model.correction, CORRECTIONS)
    check_one_of("critic_loss", model.critic_loss, CRITIC_LOSSES)
    check_one_of("correction_dtype", model.correction_dtype, CORRECTION_DTYPES)
    check_one_of("intrinsic_reward", model.intrinsic_reward, INTRINSIC_REWARDS)
    check_one_of("goal_representation", model.goal_representation, GOAL_REPRESENTATIONS)
    if not isinstance(model.handle_timeout_termination, (bool, np.bool_)):
        raise ValueError(f"`handle_timeout_termination` must be True or False, got {model.handle_timeout_termination!r}")
    buffer_class = model.replay_buffer_class
    if model.low_relabel_fraction > 0 and not (buffer_class is None or issubclass(buffer_class, GoalRelabelReplayBuffer)):
        raise ValueError(
            f"low_relabel_fraction={model.low_relabel_fraction} needs replay_buffer_class=None or a "
            f"sb3_hiro.variants.GoalRelabelReplayBuffer, got {buffer_class.__name__}"
        )
    if model.goal_representation == "learned" and not (
        buffer_class is None or issubclass(buffer_class, RepresentationReplayBuffer)
    ):
        raise ValueError(
            f"goal_representation='learned' needs replay_buffer_class=None or a "
            f"sb3_hiro.representation.RepresentationReplayBuffer, got {buffer_class.__name__}"
        )


def check_normalizer(layout: DictLayout | None, goal_representation: str, normalizes_obs: bool) -> None:
    """Raise a ValueError where a VecNormalize env that normalises observations cannot be used."""
    if normalizes_obs and layout is not None:
        raise ValueError(
            "HIRO's MultiInputPolicy does not take a VecNormalize env that normalises observations (norm_obs=True): "
            "use VecNormalize(norm_obs=False), or normalise inside the env"
        )
    if normalizes_obs and goal_representation == "learned":
        raise ValueError(
            "goal_representation='learned' reads phi's inputs raw and cannot be combined with a VecNormalize env "
            "that normalises observations (norm_obs=True): use VecNormalize(norm_obs=False) or the raw goals"
        )


def _dict_goal_spec(layout: DictLayout, goal_spec: Any, goal_space: str | None, goal_half_range: Any, env: Any) -> GoalSpec:
    """The flat goal spec of a Dict observation: a GoalSpec as given, a spec by key, or the env's defaults."""
    if isinstance(goal_spec, GoalSpec):
        return goal_spec
    spec = goal_spec
    if spec is None and env is not None:
        spec = env_dict_goal_spec(env)
    if spec is None:
        check_goal_keys(layout.space, None)
        spec = {}
    if goal_space is not None:
        raise ValueError(
            f"goal_space={goal_space!r} names a preset of the sb3_hiro_envs tasks; a Dict observation's goals "
            "are set by goal_spec={'goal_key': ..., 'goal_dims': ...}"
        )
    flat = dict_goal_spec(layout, spec)
    if not flat.goal_half_range and goal_half_range is None:
        raise ValueError(
            f"the goals live in {goal_keys_text(spec)}, which is unbounded, and no range is given: "
            "pass goal_half_range=... (one value, or one per goal dim), or goal_spec={'goal_half_range': ...}"
        )
    if not flat.goal_half_range:
        half_range = per_dim(goal_half_range, flat.goal_dim)
        if half_range is not None:
            flat = dataclasses.replace(flat, goal_half_range=tuple(float(v) for v in half_range))
    return flat


def _box_goal_spec(goal_spec: Any, goal_space: str | None, env: Any) -> GoalSpec:
    """The goal spec of a Box observation: as given (a preset applied), or the env's published defaults."""
    if isinstance(goal_spec, GoalSpec):
        if goal_space is None:
            return goal_spec
        return GoalSpec.from_dict({**goal_spec.__dict__, "presets": goal_spec.presets}, preset=goal_space)
    if goal_spec is not None:
        return GoalSpec.from_dict(goal_spec, preset=goal_space)
    defaults = None
    if env is not None:
        try:
            defaults = env.get_attr("hiro_goal_spec", indices=[0])[0]
        except AttributeError:
            defaults = None
    if defaults is None:
        raise ValueError(
            "goal_spec=None and the env publishes no HIRO defaults (no `hiro_goal_spec` attribute): "
            "pass goal_spec={'goal_indices': ..., 'goal_half_range': ...} (see sb3_hiro.GoalSpec)"
        )
    return GoalSpec.from_dict(defaults, preset=goal_space)


def resolve_goal_spec(model: Any, flat_space: spaces.Box, layout: DictLayout | None) -> GoalSpec:
    """
    The resolved goal spec of a HIRO model: which flat observation dims are goals, their ranges, and the low level's view.

    It reads the model's ``goal_spec`` (a GoalSpec, a dict of its fields or, for a Dict observation, of
    :data:`sb3_hiro.dict_obs.DICT_SPEC_KEYS`, or ``None``: the env's published defaults), ``goal_space`` (a
    preset's name), ``goal_half_range`` (replaces the spec's), ``goal_representation`` and ``env``.

    :param model: the HIRO model
    :param flat_space: the observation as a flat Box
    :param layout: the Dict observation's layout, or ``None`` for a Box
    :return: the spec, resolved against ``flat_space``
    """
    goal_spec, goal_space, goal_half_range, env = model.goal_spec, model.goal_space, model.goal_half_range, model.env
    if goal_spec is not None and not isinstance(goal_spec, (GoalSpec, Mapping)):
        raise TypeError(
            f"goal_spec={goal_spec!r} must be a sb3_hiro.GoalSpec, a dict (e.g. {{'goal_indices': [0, 1], "
            "'goal_half_range': [10.0, 10.0]}) or None (the env's published defaults), "
            f"not a {type(goal_spec).__name__}"
            + ("; a preset's name goes to goal_space=..." if isinstance(goal_spec, str) else "")
        )
    if layout is not None:
        spec = _dict_goal_spec(layout, goal_spec, goal_space, goal_half_range, env)
    else:
        spec = _box_goal_spec(goal_spec, goal_space, env)
    spec = spec.resolve(flat_space)
    if goal_half_range is None:
        return spec
    if model.goal_representation != "raw":
        raise ValueError(
            f"goal_half_range={goal_half_range!r} sets the range of raw goals, but "
            f"goal_representation={model.goal_representation!r}: learned goals live in [-1, 1]^d; leave it None"
        )
    half_range = per_dim(goal_half_range, spec.goal_dim)
    if half_range is None or not np.all(np.isfinite(half_range) & (half_range > 0)):
        raise ValueError(
            f"goal_half_range={goal_half_range!r} must be one positive number or {spec.goal_dim} of them "
            f"(one per goal dim {spec.goal_indices}), all finite"
        )
    return dataclasses.replace(spec, goal_half_range=tuple(float(v) for v in half_range))


def _read_saved_data(path: str | pathlib.Path | io.BufferedIOBase) -> dict[str, Any] | None:
    """The ``data`` entry of the SB3 zip at ``path`` (``.zip`` may be left out), or ``None`` if it cannot be read."""
    try:
        if isinstance(path, (str, pathlib.Path)):
            candidates = [pathlib.Path(path), pathlib.Path(f"{path}.zip")]
            file = next((candidate for candidate in candidates if candidate.is_file()), None)
            if file is None:
                return None
            with zipfile.ZipFile(file) as archive:
                return json.loads(archive.read("data"))
        position = path.tell()
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        path.seek(position)
        return data
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def saved_by_other_algorithm(path: str | pathlib.Path | io.BufferedIOBase) -> str | None:
    """
    Which algorithm saved the SB3 zip at ``path``, if it was not HIRO (``None``: HIRO's, or not readable here,
    in which case SB3's own load reports the problem).

    :param path: the saved model, or a file object
    """
    data = _read_saved_data(path)
    if data is None or all(key in data for key in HIRO_SAVED_KEYS):
        return None
    policy = data.get("policy_class", {})
    module = str(policy.get("__module__", "an unknown module")) if isinstance(policy, dict) else "an unknown module"
    found = re.search(r"<function (\w+)\.__init__", str(policy.get("__init__", ""))) if isinstance(policy, dict) else None
    policy_name = f"{module}.{found.group(1)}" if found else module
    parts = module.split(".")
    library = parts[0] if parts else module
    algo = parts[1].upper() if len(parts) > 2 and parts[-1] == "policies" else None
    who = f"{library}'s {algo}" if algo else "another algorithm"
    return f"{who} (policy {policy_name}; HIRO's saved settings {list(HIRO_SAVED_KEYS)} are missing)"


class LevelNoise(NamedTuple):
    """A level's noises in its own units (env action or goal units), one value per action dim."""

    target_policy_noise: np.ndarray
    target_noise_clip: np.ndarray
    exploration_noise: np.ndarray


def level_noises(model: Any, action_dim: int, goal_dim: int) -> tuple[LevelNoise, LevelNoise]:
    """
    Both levels' noises from a HIRO model's arguments: the low level's in env action units, the high level's
    in goal units (its ``high_target_*`` ``None``: the low level's value, which must then be one float).

    :param model: the HIRO model
    :param action_dim: the env action's size
    :param goal_dim: the goal's size
    :return: the low level's noises and the high level's
    """
    for name, value, high_value in (
        ("target_policy_noise", model.target_policy_noise, model.high_target_policy_noise),
        ("target_noise_clip", model.target_noise_clip, model.high_target_noise_clip),
    ):
        if high_value is None and np.ndim(value) != 0:
            raise ValueError(
                f"`{name}` is given per action dim ({value!r}), so the high level cannot use it: "
                f"set `high_{name}` too (a float or {goal_dim} values in goal units)"
            )
    low = LevelNoise(
        noise_vector("target_policy_noise", model.target_policy_noise, action_dim, "action"),
        noise_vector("target_noise_clip", model.target_noise_clip, action_dim, "action"),
        noise_vector("exploration_noise", model.exploration_noise, action_dim, "action"),
    )
    high_target = model.target_policy_noise if model.high_target_policy_noise is None else model.high_target_policy_noise
    high_clip = model.target_noise_clip if model.high_target_noise_clip is None else model.high_target_noise_clip
    high_exploration = model.exploration_noise if model.high_exploration_noise is None else model.high_exploration_noise
    high = LevelNoise(
        noise_vector("high_target_policy_noise", high_target, goal_dim, "goal"),
        noise_vector("high_target_noise_clip", high_clip, goal_dim, "goal"),
        noise_vector("high_exploration_noise", high_exploration, goal_dim, "goal"),
    )
    return low, high


def checked_buffers(buffers: Any, path: Any, model: Any) -> tuple[Any, Any]:
    """
    The low- and high-level buffers that ``HIRO.save_replay_buffer`` wrote, checked against the model's spaces and c.

    :param buffers: what the pickle file held
    :param path: the file (for the error messages)
    :param model: the HIRO model that loads them
    :return: the low-level buffer and the high-level one
    """
    if not (isinstance(buffers, dict) and set(buffers) == {"low", "high"}):
        raise ValueError(
            f"{path} does not hold HIRO replay buffers (expected the dict written by HIRO.save_replay_buffer, "
            f"got {type(buffers).__name__})"
        )
    low, high = buffers["low"], buffers["high"]
    if low.observation_space != model.low_observation_space or low.action_space != model.action_space:
        raise ValueError(
            f"The low-level replay buffer in {path} was saved for observation space {low.observation_space} and "
            f"action space {low.action_space}, but this model has {model.low_observation_space} and {model.action_space}"
        )
    if high.observation_space.shape != flat_space(model.observation_space).shape or high.c != model.c:
        raise ValueError(
            f"The high-level replay buffer in {path} was saved for observation space {high.observation_space} "
            f"and c={high.c}, but this model has {model.observation_space} and c={model.c}"
        )
    return low, high
