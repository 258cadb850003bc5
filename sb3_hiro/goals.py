"""
Goals of the HIRO hierarchy: the goal specification and the paper's two goal equations.

Paper (Nachum et al., 2018, section 3.1):

- goal transition, eq. (1) ``h(s_t, g_t, s_{t+1}) = s_t + g_t - s_{t+1}``
- intrinsic reward, eq. (3) ``r(s_t, g_t, a_t, s_{t+1}) = -|| s_t + g_t - s_{t+1} ||_2``

Both act on the *goal dims* of the state only. They are written once, with plain
arithmetic, so the same function serves numpy arrays (collection) and torch tensors
(the off-policy correction).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces

ArrayT = TypeVar("ArrayT", np.ndarray, th.Tensor)

#: The release adds this under the square root of the intrinsic reward.
REWARD_EPS = 1e-10


def goal_transition(state: ArrayT, goal: ArrayT, next_state: ArrayT) -> ArrayT:
    """
    The goal transition function h, eq. (1) of the paper: ``h(s, g, s') = s + g - s'``.

    It keeps the absolute goal position ``s + g`` fixed while the agent moves.

    :param state: goal dims of s_t, shape (..., goal_dim)
    :param goal: the relative goal g_t, shape (..., goal_dim)
    :param next_state: goal dims of s_{t+1}, shape (..., goal_dim)
    :return: g_{t+1}, shape (..., goal_dim)
    """
    return state + goal - next_state


def intrinsic_reward(state: ArrayT, goal: ArrayT, next_state: ArrayT) -> ArrayT:
    """
    The low level's intrinsic reward, eq. (3) of the paper: ``r = -|| s + g - s' ||_2``.

    As in the release, ``1e-10`` is added under the square root (finite gradient at 0).

    :param state: goal dims of s_t, shape (..., goal_dim)
    :param goal: the relative goal g_t, shape (..., goal_dim)
    :param next_state: goal dims of s_{t+1}, shape (..., goal_dim)
    :return: the reward, shape (...)
    """
    return -(((goal_transition(state, goal, next_state) ** 2).sum(-1) + REWARD_EPS) ** 0.5)


def cosine_intrinsic_reward(state: ArrayT, goal: ArrayT, next_state: ArrayT) -> ArrayT:
    """
    FuN's directional reward (Vezhnevets et al., 2017), as the paper's FuN ablation replaces eq. (3)
    with it: the cosine similarity between the achieved change and the goal,
    ``r = cos(s' - s, g) = (s' - s) . g / (||s' - s|| ||g||)``, in [-1, 1].

    FuN averages ``cos(s_t - s_{t-i}, g_{t-i})`` over the last c steps; with HIRO's goal transition h,
    ``g_t`` already is the remaining change towards the window's subgoal, so the one-step form only
    needs ``(s_t, g_t, s_{t+1})`` like eq. (3). ``1e-10`` is added under each square root (0 when
    the state does not move or the goal is 0).

    :param state: goal dims of s_t, shape (..., goal_dim)
    :param goal: the relative goal g_t, shape (..., goal_dim)
    :param next_state: goal dims of s_{t+1}, shape (..., goal_dim)
    :return: the reward, shape (...)
    """
    change = next_state - state
    norms = (((change**2).sum(-1) + REWARD_EPS) ** 0.5) * (((goal**2).sum(-1) + REWARD_EPS) ** 0.5)
    return (change * goal).sum(-1) / norms


def sparse_intrinsic_reward(state: ArrayT, goal: ArrayT, next_state: ArrayT, radius: float = 1.0) -> ArrayT:
    """
    A thresholded version of eq. (3): ``r = 0`` if ``||s + g - s'||_2 < radius``, else ``-1``.

    :param state: goal dims of s_t, shape (..., goal_dim)
    :param goal: the relative goal g_t, shape (..., goal_dim)
    :param next_state: goal dims of s_{t+1}, shape (..., goal_dim)
    :param radius: the distance (goal units) within which the goal counts as reached
    :return: the reward, 0 or -1, shape (...)
    """
    distance = ((goal_transition(state, goal, next_state) ** 2).sum(-1)) ** 0.5
    return (distance >= radius) * -1.0


#: The low-level rewards of :class:`sb3_hiro.HIRO` (``intrinsic_reward=...``): the paper's eq. (3),
#: FuN's cosine similarity and a sparse (thresholded) one.
INTRINSIC_REWARDS = {"l2": intrinsic_reward, "cosine": cosine_intrinsic_reward, "sparse": sparse_intrinsic_reward}


def _as_int_tuple(values: Sequence[int] | np.ndarray, name: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in values)
    except (TypeError, ValueError) as error:
        raise ValueError(f"`{name}` must be a sequence of integers, got {values!r}") from error


@dataclass(frozen=True)
class GoalSpec:
    """
    Which observation dims the hierarchy's goals address and what the low level sees.

    Goals are *relative*: the high level proposes ``g`` in ``[-goal_half_range, goal_half_range]``,
    a desired change of ``obs[goal_indices]`` over the next c steps.

    :param goal_indices: observation dims that form the goal (the release: the ant's 15 qpos dims)
    :param goal_half_range: half-range of each goal dim (same length as ``goal_indices``)
    :param hidden_indices: observation dims removed from the low level's input
        (the task target: the low level must not see it)
    :param zeroed_indices: observation dims set to 0 in the low level's input
        (the release zeroes x, y so the low level is translation invariant)
    """

    goal_indices: tuple[int, ...]
    goal_half_range: tuple[float, ...]
    hidden_indices: tuple[int, ...] = ()
    zeroed_indices: tuple[int, ...] = ()
    presets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict, compare=False, repr=False)

    @property
    def goal_dim(self) -> int:
        return len(self.goal_indices)

    @property
    def half_range(self) -> np.ndarray:
        return np.asarray(self.goal_half_range, dtype=np.float32)

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], preset: str | None = None) -> GoalSpec:
        """
        Build a spec from the plain dict that ``sb3_hiro_envs`` publish as ``hiro_goal_spec``
        (keys ``goal_indices``, ``goal_half_range``, ``hidden_indices``, ``zeroed_indices``,
        optionally ``presets`` and ``default_preset``).

        :param spec: the dict
        :param preset: name of a preset in ``spec["presets"]`` that overrides the goal dims and ranges
        """
        allowed = {"goal_indices", "goal_half_range", "hidden_indices", "zeroed_indices", "presets", "default_preset"}
        unknown = set(spec) - allowed
        if unknown:
            raise ValueError(f"Unknown key(s) {sorted(unknown)} in goal_spec; allowed keys are {sorted(allowed)}")
        presets = dict(spec.get("presets", {}))
        goal_indices = spec.get("goal_indices")
        half_range = spec.get("goal_half_range")
        if preset is None:
            preset = spec.get("default_preset")
        if preset is not None:
            if preset not in presets:
                raise ValueError(f"Unknown goal_space={preset!r}: this environment offers {sorted(presets)}")
            goal_indices = presets[preset]["goal_indices"]
            half_range = presets[preset]["goal_half_range"]
        if goal_indices is None:
            raise ValueError("goal_spec needs `goal_indices` (the observation dims the goals address)")
        return cls(
            goal_indices=_as_int_tuple(goal_indices, "goal_indices"),
            goal_half_range=tuple(float(v) for v in half_range) if half_range is not None else (),
            hidden_indices=_as_int_tuple(spec.get("hidden_indices", ()), "hidden_indices"),
            zeroed_indices=_as_int_tuple(spec.get("zeroed_indices", ()), "zeroed_indices"),
            presets=presets,
        )

    def resolve(self, observation_space: spaces.Box) -> GoalSpec:
        """
        Check the spec against an observation space and fill in missing goal ranges.

        Missing ranges are taken from a bounded observation space: a relative goal may ask
        for any change up to ``high - low``.

        :param observation_space: the environment's observation space
        :return: a complete, validated spec
        """
        obs_dim = int(np.prod(observation_space.shape))
        for name in ("goal_indices", "hidden_indices", "zeroed_indices"):
            indices = getattr(self, name)
            bad = [i for i in indices if not 0 <= i < obs_dim]
            if bad:
                raise ValueError(
                    f"goal_spec.{name}={indices} has indices {bad} outside the observation's dims 0..{obs_dim - 1}"
                )
            if len(set(indices)) != len(indices):
                raise ValueError(f"goal_spec.{name}={indices} repeats an index")
        if self.goal_dim == 0:
            raise ValueError("goal_spec.goal_indices is empty: the goals need at least one observation dim")
        half_range = self.goal_half_range
        if len(half_range) == 0:
            low = observation_space.low.reshape(-1)[list(self.goal_indices)]
            high = observation_space.high.reshape(-1)[list(self.goal_indices)]
            if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
                raise ValueError(
                    f"goal_spec has no goal_half_range and the observation space is unbounded on the goal dims "
                    f"{self.goal_indices} (low={low}, high={high}): pass goal_half_range explicitly, "
                    "e.g. goal_spec={'goal_indices': (0, 1), 'goal_half_range': (10.0, 10.0)}"
                )
            half_range = tuple(float(v) for v in (high - low))
        if len(half_range) != self.goal_dim:
            raise ValueError(
                f"goal_spec.goal_half_range has {len(half_range)} values but goal_indices has {self.goal_dim} dims"
            )
        if not all(np.isfinite(v) and v > 0 for v in half_range):
            raise ValueError(f"goal_spec.goal_half_range={half_range} must be finite and positive")
        return GoalSpec(self.goal_indices, half_range, self.hidden_indices, self.zeroed_indices, self.presets)

    def low_level_state_indices(self, obs_dim: int) -> np.ndarray:
        """The observation dims the low level sees (all but the hidden ones), in order."""
        hidden = set(self.hidden_indices)
        return np.array([i for i in range(obs_dim) if i not in hidden], dtype=np.int64)

    def low_level_keep_mask(self, obs_dim: int) -> np.ndarray:
        """1 for the low-level state dims that are kept, 0 for the zeroed ones."""
        zeroed = set(self.zeroed_indices)
        return np.array([0.0 if i in zeroed else 1.0 for i in self.low_level_state_indices(obs_dim)], dtype=np.float32)

    def goal_space(self) -> spaces.Box:
        """The high level's action space: relative goals in ``[-half_range, half_range]``."""
        return spaces.Box(-self.half_range, self.half_range, dtype=np.float32)


class LowLevelInput:
    """
    Builds the low level's input ``[state with hidden dims removed and zeroed dims at 0, goal]``.

    Works on numpy arrays and torch tensors of any leading shape.

    :param goal_spec: the resolved goal spec
    :param obs_dim: the environment's observation size
    """

    def __init__(self, goal_spec: GoalSpec, obs_dim: int) -> None:
        self.goal_indices = np.asarray(goal_spec.goal_indices, dtype=np.int64)
        self.state_indices = goal_spec.low_level_state_indices(obs_dim)
        self.keep_mask = goal_spec.low_level_keep_mask(obs_dim)
        self.state_dim = len(self.state_indices)
        self.dim = self.state_dim + goal_spec.goal_dim
        self._torch_cache: dict[th.device, tuple[th.Tensor, th.Tensor, th.Tensor]] = {}

    def _torch(self, device: th.device) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        if device not in self._torch_cache:
            self._torch_cache[device] = (
                th.as_tensor(self.state_indices, device=device),
                th.as_tensor(self.keep_mask, device=device),
                th.as_tensor(self.goal_indices, device=device),
            )
        return self._torch_cache[device]

    def goal_dims(self, obs: ArrayT) -> ArrayT:
        """The goal dims of an observation, ``obs[..., goal_indices]``."""
        if isinstance(obs, th.Tensor):
            return obs.index_select(-1, self._torch(obs.device)[2])
        return obs[..., self.goal_indices]

    def state(self, obs: ArrayT) -> ArrayT:
        """The low level's view of the state (hidden dims removed, zeroed dims at 0)."""
        if isinstance(obs, th.Tensor):
            indices, keep, _ = self._torch(obs.device)
            return obs.index_select(-1, indices) * keep
        return obs[..., self.state_indices] * self.keep_mask

    def __call__(self, obs: ArrayT, goal: ArrayT) -> ArrayT:
        """``[state(obs), goal]`` along the last axis."""
        if isinstance(obs, th.Tensor):
            return th.cat([self.state(obs), goal], dim=-1)
        return np.concatenate([self.state(obs), goal], axis=-1).astype(np.float32, copy=False)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_torch_cache"] = {}
        return state
