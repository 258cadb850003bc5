"""The agents of the HIRO tasks: the release's ant and rllab's point.

An agent owns its MJCF (``assets/<name>.xml``), how it is reset and stepped, which qpos/qvel entries it
observes, and the goal space the HIRO high level uses for it. Layouts and tasks are composed with it in
:class:`sb3_hiro_envs.maze_env.MazeEnv` and :class:`sb3_hiro_envs.gather_env.GatherEnv`.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

#: The manual collision check ``blocked(x, y, new_x, new_y)`` that an env gives a kinematic agent.
CollisionCheck = Callable[[float, float, float, float], bool]

ASSETS_DIR = os.path.join(os.path.dirname(__file__), "assets")

#: The ant's goal half ranges of the release (``hiro_orig``): x, y 10; z 0.5; quaternion 1 x4;
#: the 8 joints in qpos order (hip_1, ankle_1, ..., hip_4, ankle_4) alternating 0.5 (hips), 0.3 (ankles).
ANT_GOAL_HALF_RANGE: tuple[float, ...] = (10.0, 10.0, 0.5, 1.0, 1.0, 1.0, 1.0) + (0.5, 0.3) * 4


def is_real(value: object) -> bool:
    """Whether ``value`` is a finite real number (not a bool): what the envs' numeric arguments must be."""
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, (bool, np.bool_))
        and bool(np.isfinite(value))
    )


def non_finite_action_message(action: np.ndarray) -> str:
    """The error of an action with a NaN or an infinite entry.

    Without it MuJoCo would only print a warning and step the ant with that control ignored (another action
    than the one given), and the point's move would fail in its collision check with an unrelated error.

    :param action: The action given to ``step``.
    """
    return f"action={np.asarray(action).tolist()} has a non-finite entry (NaN or inf); actions must be finite numbers"


class Agent:
    """Base class of the agents.

    :param name: Agent name, also the asset file ``assets/<name>.xml``.
    :param cell_size: Size of a maze cell for this agent (the release: 8 for the ant, 4 for the point).
    :param frame_skip: MuJoCo steps per env step.
    :param n_qpos_obs: Number of leading qpos entries observed.
    :param n_qvel_obs: Number of leading qvel entries observed.
    :param reset_noise_scale: Reset noise: qpos += U(-scale, scale), qvel += scale * N(0, 1) (the release: 0.1).
    """

    #: Height of the torso body above the floor at the start.
    start_height: float = 0.0
    #: Whether the agent moves without MuJoCo's dynamics (then renders need an explicit ``mj_forward``).
    kinematic: bool = False

    def __init__(
        self, name: str, cell_size: float, frame_skip: int, n_qpos_obs: int, n_qvel_obs: int, reset_noise_scale: float = 0.1
    ) -> None:
        if not is_real(reset_noise_scale) or reset_noise_scale < 0:
            raise ValueError(f"reset_noise_scale={reset_noise_scale!r} must be a finite number >= 0 (the release: 0.1)")
        self.name = name
        self.cell_size = cell_size
        self.frame_skip = frame_skip
        self.n_qpos_obs = n_qpos_obs
        self.n_qvel_obs = n_qvel_obs
        self.reset_noise_scale = reset_noise_scale
        #: Height of the surface the agent starts on (set by the env: 4 on the ant's Fall platform).
        self.floor_height = 0.0

    @property
    def scale(self) -> float:
        """Size of this agent's world relative to the ant's (``cell_size / 8``); targets and ranges scale by it."""
        return self.cell_size / 8.0

    @property
    def obs_dim(self) -> int:
        """Number of observed qpos and qvel entries."""
        return self.n_qpos_obs + self.n_qvel_obs

    def load_mjcf(self, floor_height: float) -> ET.ElementTree:
        """Parse the agent's MJCF and place its torso on a floor at ``floor_height``.

        :param floor_height: Height of the surface the agent starts on (4 on the ant's Fall platform).
        """
        tree = ET.parse(os.path.join(ASSETS_DIR, f"{self.name}.xml"))
        torso = tree.find(".//body[@name='torso']")
        assert torso is not None
        torso.set("pos", f"0 0 {self.start_height + floor_height:g}")
        return tree

    def goal_presets(self) -> dict[str, dict[str, tuple]]:
        """The goal spaces of the HIRO high level: ``{preset: {"goal_indices": ..., "goal_half_range": ...}}``."""
        raise NotImplementedError

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, init_qpos: np.ndarray, np_random: np.random.Generator) -> None:
        """Reset the agent's state with noise; everything else (blocks) goes back to its initial state.

        :param model: The MuJoCo model.
        :param data: The MuJoCo data, written in place.
        :param init_qpos: The initial qpos of the model.
        :param np_random: The env's random generator.
        """
        raise NotImplementedError

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray, blocked: CollisionCheck) -> None:
        """Advance the simulation by one env step.

        :param model: The MuJoCo model.
        :param data: The MuJoCo data, written in place.
        :param action: The action.
        :param blocked: The manual collision check ``blocked(x, y, new_x, new_y)`` of a kinematic agent:
            whether its move from (x, y) to (new_x, new_y) is stopped (it may push a movable block).
        """
        raise NotImplementedError

    def position(self, data: mujoco.MjData) -> tuple[float, float, float]:
        """(x, y, z) of the agent's torso.

        :param data: The MuJoCo data.
        """
        raise NotImplementedError

    def yaw(self, data: mujoco.MjData) -> float:
        """Heading of the agent in the xy plane (radians).

        :param data: The MuJoCo data.
        """
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """The agent's numbers, for docs and reprs."""
        return {"name": self.name, "cell_size": self.cell_size, "frame_skip": self.frame_skip}


class AntAgent(Agent):
    """The ant of the HIRO release: Gymnasium's ``ant.xml`` with timestep 0.02 (RK4), motors +-30 with gear 1.

    ``frame_skip=5`` (dt 0.1). Hips range +-30 deg, ankles 30..70 or -70..-30 deg. Observed:
    ``qpos[:15]`` (x, y, z, quaternion w x y z, 8 joints) and ``qvel[:14]``.

    :param reset_noise_scale: Reset noise: qpos += U(-scale, scale), qvel += scale * N(0, 1).
    """

    start_height = 0.75

    def __init__(self, reset_noise_scale: float = 0.1) -> None:
        super().__init__("ant", cell_size=8.0, frame_skip=5, n_qpos_obs=15, n_qvel_obs=14, reset_noise_scale=reset_noise_scale)

    def goal_presets(self) -> dict[str, dict[str, tuple]]:
        return {
            "full": {"goal_indices": tuple(range(15)), "goal_half_range": ANT_GOAL_HALF_RANGE},
            "xy": {"goal_indices": (0, 1), "goal_half_range": (10.0, 10.0)},
        }

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, init_qpos: np.ndarray, np_random: np.random.Generator) -> None:
        # The release: noise on all of qpos/qvel, then everything other than the ant back to its initial state.
        scale = self.reset_noise_scale
        qpos = init_qpos.copy()
        qvel = np.zeros(model.nv)
        qpos[:15] += np_random.uniform(low=-scale, high=scale, size=15)
        qvel[:14] += scale * np_random.standard_normal(14)
        data.qpos[:] = qpos
        data.qvel[:] = qvel
        mujoco.mj_forward(model, data)

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray, blocked: CollisionCheck) -> None:
        # Walls stop the ant physically; ``blocked`` is not needed.
        if not np.isfinite(action).all():
            raise ValueError(non_finite_action_message(action))
        data.ctrl[:] = action
        mujoco.mj_step(model, data, nstep=self.frame_skip)

    def position(self, data: mujoco.MjData) -> tuple[float, float, float]:
        qpos = data.qpos
        return float(qpos[0]), float(qpos[1]), float(qpos[2])

    def yaw(self, data: mujoco.MjData) -> float:
        w, x, y, z = data.qpos[3:7]
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class PointAgent(Agent):
    """rllab's point as the HIRO release moves it: kinematically, with a manual collision check.

    Each step: ``yaw += turn``; ``(x, y) += 0.2 * speed * (cos yaw, sin yaw)`` (the release's ``PointEnv``
    scales the forward action by 0.2); the move of (x, y) is undone when it ends inside a wall cell (the
    release's ``manual_collision``). MuJoCo is never stepped (dt = timestep 0.02, ``frame_skip=1``): movable
    blocks are pushed kinematically by the env's collision check (see ``MazeEnv``), since a teleported
    point passes through a light block before MuJoCo's soft contacts move it. Observed: ``qpos[:3]`` (x, y, yaw) and
    ``qvel[:3]``, which here is the step's displacement over dt (the point has no dynamics of its own).

    :param reset_noise_scale: Reset noise: (x, y, yaw) += U(-scale, scale); the velocity starts at 0.
    """

    #: The release's scaling of the forward action.
    SPEED_SCALE = 0.2
    start_height = 0.0
    kinematic = True

    def __init__(self, reset_noise_scale: float = 0.1) -> None:
        super().__init__("point", cell_size=4.0, frame_skip=1, n_qpos_obs=3, n_qvel_obs=3, reset_noise_scale=reset_noise_scale)

    def load_mjcf(self, floor_height: float) -> ET.ElementTree:
        tree = super().load_mjcf(floor_height)
        # The point moves kinematically: its geoms take part in no MuJoCo collision.
        for geom in tree.findall(".//body[@name='torso']/geom"):
            geom.set("contype", "0")
            geom.set("conaffinity", "0")
        return tree

    def goal_presets(self) -> dict[str, dict[str, tuple]]:
        half = 10.0 * self.scale
        xy = {"goal_indices": (0, 1), "goal_half_range": (half, half)}
        return {"full": dict(xy), "xy": dict(xy)}

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, init_qpos: np.ndarray, np_random: np.random.Generator) -> None:
        scale = self.reset_noise_scale
        qpos = init_qpos.copy()
        qpos[:3] += np_random.uniform(low=-scale, high=scale, size=3)
        data.qpos[:] = qpos
        data.qvel[:] = 0.0

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray, blocked: CollisionCheck) -> None:
        qpos = data.qpos
        x, y, yaw = float(qpos[0]), float(qpos[1]), float(qpos[2])
        forward, rotation = float(action[0]), float(action[1])
        if not (math.isfinite(forward) and math.isfinite(rotation)):
            raise ValueError(non_finite_action_message(action))
        speed = self.SPEED_SCALE * min(max(forward, -1.0), 1.0)
        turn = min(max(rotation, -0.25), 0.25)
        new_yaw = yaw + turn
        new_x = min(max(x + speed * math.cos(new_yaw), -100.0), 100.0)
        new_y = min(max(y + speed * math.sin(new_yaw), -100.0), 100.0)
        if blocked(x, y, new_x, new_y):
            new_x, new_y = x, y
        qpos[0], qpos[1], qpos[2] = new_x, new_y, new_yaw
        dt = model.opt.timestep * self.frame_skip
        qvel = data.qvel
        qvel[0], qvel[1], qvel[2] = (new_x - x) / dt, (new_y - y) / dt, turn / dt

    def position(self, data: mujoco.MjData) -> tuple[float, float, float]:
        # z: height of the ball's centre (0.5 above the torso body's origin).
        qpos = data.qpos
        return float(qpos[0]), float(qpos[1]), self.floor_height + 0.5

    def yaw(self, data: mujoco.MjData) -> float:
        return float(data.qpos[2])


AGENTS: dict[str, type[Agent]] = {"ant": AntAgent, "point": PointAgent}


def make_agent(name: str, **kwargs: Any) -> Agent:
    """A new agent called ``name``.

    :param name: One of :data:`AGENTS`.
    :param kwargs: Passed to the agent's constructor.
    """
    if name not in AGENTS:
        raise ValueError(f"agent={name!r} is not a known agent; choose one of {sorted(AGENTS)}")
    return AGENTS[name](**kwargs)
