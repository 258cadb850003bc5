"""
Goal-conditioned Dict observations (``observation`` / ``achieved_goal`` / ``desired_goal``, the
convention of Gymnasium-Robotics and SB3's ``HerReplayBuffer``) for HIRO.

HIRO's windows, goal transition, intrinsic reward and correction work on one flat vector per
state. :class:`DictLayout` lays a Dict observation out as that vector (the keys in the space's
order, each flattened) and back; :func:`dict_goal_spec` turns a goal spec that names its dims by key
into the :class:`~sb3_hiro.goals.GoalSpec` of the flat vector. By default the goals live in the
space of ``achieved_goal`` (relative, as in the paper), the low level reads ``observation`` (with
chosen dims zeroed) and the goal, and ``desired_goal`` is hidden from it. The high level reads the
whole dict through SB3's ``MultiInputPolicy`` (``CombinedExtractor``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

from sb3_hiro.goals import GoalSpec

#: the keys of a goal-conditioned observation (SB3's HerReplayBuffer, Gymnasium-Robotics)
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")
#: the keys a Dict goal spec may have
DICT_SPEC_KEYS = ("goal_key", "goal_dims", "goal_half_range", "low_level_keys", "zeroed")


class DictLayout:
    """
    A Dict observation space of flat Box entries, laid out as one flat vector.

    :param space: the Dict observation space (each entry a Box)
    """

    def __init__(self, space: spaces.Dict) -> None:
        self.space = space
        self.keys = list(space.spaces)
        self.slices: dict[str, slice] = {}
        start = 0
        lows, highs = [], []
        for key, subspace in space.spaces.items():
            if not isinstance(subspace, spaces.Box):
                raise ValueError(f"HIRO's MultiInputPolicy needs Box entries in the Dict observation; {key!r} is {subspace}")
            size = int(np.prod(subspace.shape))
            self.slices[key] = slice(start, start + size)
            lows.append(np.broadcast_to(subspace.low, subspace.shape).reshape(-1))
            highs.append(np.broadcast_to(subspace.high, subspace.shape).reshape(-1))
            start += size
        self.dim = start
        self.flat_space = spaces.Box(
            np.concatenate(lows).astype(np.float32), np.concatenate(highs).astype(np.float32), dtype=np.float32
        )

    def indices(self, key: str, dims: Sequence[int] | None = None) -> tuple[int, ...]:
        """Flat indices of ``dims`` (default: all) of entry ``key``."""
        if key not in self.slices:
            raise ValueError(f"the Dict observation has no key {key!r}; its keys are {self.keys}")
        part = self.slices[key]
        size = part.stop - part.start
        chosen = range(size) if dims is None else dims
        bad = [d for d in chosen if not 0 <= int(d) < size]
        if bad:
            raise ValueError(f"dims {bad} of {key!r} do not exist: {key!r} has dims 0..{size - 1}")
        return tuple(part.start + int(d) for d in chosen)

    def flatten(self, obs: Mapping[str, Any]) -> np.ndarray:
        """A (batch of) Dict observation(s) as flat float32 vectors, shape (n, dim)."""
        missing = [key for key in self.keys if key not in obs]
        if missing:
            raise ValueError(f"the observation lacks the key(s) {missing} of the observation space ({self.keys})")
        parts = []
        for key in self.keys:
            value = np.asarray(obs[key], dtype=np.float32)
            size = self.slices[key].stop - self.slices[key].start
            parts.append(value.reshape(-1, size))
        return np.concatenate(parts, axis=-1)

    def unflatten(self, flat: th.Tensor) -> dict[str, th.Tensor]:
        """Flat vectors (..., dim) as the dict of tensors SB3's MultiInputPolicy reads."""
        return {key: flat[..., part].reshape(*flat.shape[:-1], *self.space[key].shape) for key, part in self.slices.items()}


def dict_goal_spec(layout: DictLayout, spec: Mapping[str, Any]) -> GoalSpec:
    """
    The flat :class:`~sb3_hiro.goals.GoalSpec` of a goal spec that names its dims by key.

    :param layout: the Dict observation's layout
    :param spec: ``goal_key`` (default ``"achieved_goal"``), ``goal_dims`` (dims of that entry; default
        all; or ``{key: dims}``, dims of several entries in that order, ``None`` for all of one, e.g.
        ``{"achieved_goal": None, "observation": (0, 1, 2, 3, 4)}``: x, y and then the torso's height and
        orientation of Gymnasium-Robotics' ant, without ``goal_key``), ``goal_half_range`` (one value per
        goal dim, or one for all), ``low_level_keys`` (the
        entries the low level reads besides the goal; default ``("observation",)``: every other
        entry, ``desired_goal`` first, is hidden from it) and ``zeroed`` (``{key: dims}`` set to 0 in
        the low level's input, e.g. the position in ``observation``)
    :return: the spec on the flat vector (its ranges still to be resolved)
    """
    unknown = set(spec) - set(DICT_SPEC_KEYS)
    if unknown:
        raise ValueError(
            f"Unknown key(s) {sorted(unknown)} in the goal_spec of a Dict observation; allowed keys are {list(DICT_SPEC_KEYS)}"
        )
    goal_indices = _goal_indices(layout, spec)
    low_keys = tuple(spec.get("low_level_keys", ("observation",)))
    for key in low_keys:
        layout.indices(key)  # names a key that exists
    hidden = tuple(i for key in layout.keys if key not in low_keys for i in layout.indices(key))
    zeroed: list[int] = []
    for key, dims in dict(spec.get("zeroed", {})).items():
        if key not in low_keys:
            raise ValueError(f"goal_spec zeroed={{{key!r}: ...}}: {key!r} is not read by the low level {low_keys}")
        zeroed.extend(layout.indices(key, dims))
    half_range = spec.get("goal_half_range")
    if half_range is None:
        half_range_tuple: tuple[float, ...] = ()
    else:
        values = np.broadcast_to(np.asarray(half_range, dtype=np.float64), (len(goal_indices),))
        half_range_tuple = tuple(float(v) for v in values)
    return GoalSpec(goal_indices, half_range_tuple, hidden, tuple(zeroed))


def _goal_indices(layout: DictLayout, spec: Mapping[str, Any]) -> tuple[int, ...]:
    """The flat indices of a Dict goal spec's goal dims: ``goal_dims`` of ``goal_key``, or ``goal_dims`` by key."""
    goal_dims = spec.get("goal_dims")
    if not isinstance(goal_dims, Mapping):
        return layout.indices(spec.get("goal_key", "achieved_goal"), goal_dims)
    if "goal_key" in spec:
        raise ValueError(
            f"goal_spec goal_dims={dict(goal_dims)!r} names the goal's keys itself; leave out goal_key "
            f"(got goal_key={spec['goal_key']!r})"
        )
    if not goal_dims:
        raise ValueError("goal_spec goal_dims={} names no key: give {key: dims}, e.g. {'achieved_goal': None}")
    indices = tuple(i for key, dims in goal_dims.items() for i in layout.indices(key, dims))
    if len(set(indices)) != len(indices):
        raise ValueError(f"goal_spec goal_dims={dict(goal_dims)!r} names a dim twice")
    return indices


def goal_keys_text(spec: Mapping[str, Any]) -> str:
    """Where a Dict goal spec's goals live, for messages: ``'achieved_goal'``, or the keys of ``goal_dims``."""
    goal_dims = spec.get("goal_dims")
    if isinstance(goal_dims, Mapping):
        return " and ".join(repr(key) for key in goal_dims)
    return repr(spec.get("goal_key", "achieved_goal"))


def check_goal_keys(space: spaces.Dict, spec: Mapping[str, Any] | None) -> None:
    """A Dict observation without the goal keys needs a goal spec that names its own."""
    missing = [key for key in GOAL_KEYS if key not in space.spaces]
    if missing and spec is None:
        raise ValueError(
            f"HIRO's MultiInputPolicy expects a goal-conditioned Dict observation with the keys {list(GOAL_KEYS)}; "
            f"this one lacks {missing} (its keys: {list(space.spaces)}). Pass goal_spec={{'goal_key': ..., "
            "'low_level_keys': (...), 'goal_half_range': ...}} naming the keys of your env"
        )


def robotics_goal_spec(maze: Any, agent: str) -> dict[str, Any]:
    """
    Defaults for Gymnasium-Robotics' PointMaze and AntMaze: goals in ``achieved_goal`` (x, y) with a
    half-range of half the maze's size on each axis; the point's x, y (``observation[:2]``) zeroed for
    the low level (the ant's observation has no x, y).

    :param maze: the env's ``maze`` (``map_width``, ``map_length``, ``maze_size_scaling``)
    :param agent: ``"point"`` or ``"ant"``
    """
    half_range = (float(maze.map_width * maze.maze_size_scaling) / 2, float(maze.map_length * maze.maze_size_scaling) / 2)
    spec: dict[str, Any] = {"goal_key": "achieved_goal", "goal_half_range": half_range, "low_level_keys": ("observation",)}
    if agent == "point":
        spec["zeroed"] = {"observation": (0, 1)}
    return spec


def env_dict_goal_spec(venv: Any) -> dict[str, Any] | None:
    """
    The Dict goal spec a vectorised env offers: its ``hiro_goal_spec`` attribute (when it names dims by
    key, :data:`DICT_SPEC_KEYS`), else the
    Gymnasium-Robotics maze defaults (:func:`robotics_goal_spec`), else ``None``.

    :param venv: an SB3 VecEnv
    """

    def attr(name: str) -> Any:
        try:
            return venv.get_attr(name, indices=[0])[0]
        except AttributeError:
            return None

    published = attr("hiro_goal_spec")
    if isinstance(published, Mapping) and set(published) <= set(DICT_SPEC_KEYS):  # a spec by key, for this Dict
        return dict(published)
    maze = attr("maze")
    if maze is None or not all(hasattr(maze, key) for key in ("map_width", "map_length", "maze_size_scaling")):
        return None

    def has(name: str) -> bool:  # without fetching the value: a sub-env object may not pickle (SubprocVecEnv)
        has_attr = getattr(venv, "has_attr", None)
        return bool(has_attr(name)) if has_attr is not None else attr(name) is not None

    if has("point_env"):
        return robotics_goal_spec(maze, "point")
    if has("ant_env"):
        return robotics_goal_spec(maze, "ant")
    return None


def step_success(info: Mapping[str, Any]) -> bool | None:
    """
    The success a step's ``info`` reports: ``is_success`` (SB3's key, this package's mazes), else
    Gymnasium-Robotics' ``success``; None where the env reports neither (Gather, scored by its reward).

    :param info: a step's info
    """
    for key in ("is_success", "success"):
        if key in info:
            return bool(info[key])
    return None


class SuccessInfo(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Reports Gymnasium-Robotics' ``info["success"]`` as ``info["is_success"]``, the key SB3's
    ``EvalCallback`` and :func:`~stable_baselines3.common.evaluation.evaluate_policy` read.

    :param env: the env
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)  # env.spec can make the wrapped env again
        gym.Wrapper.__init__(self, env)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "is_success" not in info and (success := step_success(info)) is not None:
            info = {**info, "is_success": success}
        return obs, float(reward), terminated, truncated, info
