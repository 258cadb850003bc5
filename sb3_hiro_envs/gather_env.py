"""Ant Gather: rllab's Gather task with the HIRO release's ant."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import DEFAULT_SIZE

from sb3_hiro_envs.agents import Agent, is_real, make_agent
from sb3_hiro_envs.core import HIROMujocoEnv, add_markers, cached_model_path, mjcf_to_string

APPLE, BOMB = 0, 1
APPLE_RGBA = (0.9, 0.1, 0.1, 1.0)
BOMB_RGBA = (0.1, 0.1, 0.1, 1.0)


#: rllab's Gather values of the arguments checked by name
_RLLAB = {"catch_range": 1.0, "sensor_range": 6.0, "sensor_span": 2 * math.pi}


def build_gather_mjcf(agent: Agent, activity_range: float, n_objects: int) -> str:
    """The MJCF of rllab's Gather arena: the agent, four walls 1 high at ``activity_range + 1``, object sites.

    :param agent: The agent.
    :param activity_range: Objects lie in ``[-activity_range, activity_range]^2``.
    :param n_objects: Number of apple and bomb sites (placed at each reset).
    """
    tree = agent.load_mjcf(0.0)
    worldbody = tree.find("./worldbody")
    assert worldbody is not None
    wall = activity_range + 1
    for name, pos, size in (
        ("wall1", (0, -wall), (wall + 0.5, 0.5)),
        ("wall2", (0, wall), (wall + 0.5, 0.5)),
        ("wall3", (-wall, 0), (0.5, wall + 0.5)),
        ("wall4", (wall, 0), (0.5, wall + 0.5)),
    ):
        body = ET.SubElement(worldbody, "body", name=f"{name}_body", pos=f"{pos[0]:g} {pos[1]:g} 0")
        ET.SubElement(
            body,
            "geom",
            name=name,
            type="box",
            pos="0 0 0",
            size=f"{size[0]:g} {size[1]:g} 1",
            contype="1",
            conaffinity="1",
            condim="3",
            rgba="0.8 0.9 0.8 1",
        )
    for k in range(n_objects):
        ET.SubElement(worldbody, "site", name=f"object_{k}", type="sphere", pos="0 0 0.5", size="0.4", rgba="1 1 1 0")
    add_markers(worldbody, (-wall - 0.5, wall + 0.5, -wall - 0.5, wall + 0.5), marker_size=0.4)
    return mjcf_to_string(tree)


def sensor_readings(
    robot_xy: tuple[float, float],
    yaw: float,
    objects: np.ndarray,
    kinds: np.ndarray,
    n_bins: int,
    sensor_range: float,
    sensor_span: float,
) -> tuple[np.ndarray, np.ndarray]:
    """rllab's Gather range sensor: per angular bin, ``1 - distance / sensor_range`` of the closest object.

    :param robot_xy: (x, y) of the robot.
    :param yaw: Heading of the robot; bins are relative to it, from ``-span / 2`` to ``+span / 2``.
    :param objects: (n, 2) positions of the objects not collected yet.
    :param kinds: (n,) :data:`APPLE` or :data:`BOMB`.
    :param n_bins: Number of bins.
    :param sensor_range: Objects farther than this are not seen.
    :param sensor_span: Angular width of the sensor (radians).
    :return: (apple readings, bomb readings), ``n_bins`` each.
    """
    # A plain loop: for the 16 objects of Gather it is several times faster than numpy on such small arrays.
    readings = [[0.0] * n_bins, [0.0] * n_bins]
    robot_x, robot_y = robot_xy
    half_span = 0.5 * sensor_span
    bin_width = sensor_span / n_bins
    two_pi = 2 * math.pi
    for (ox, oy), kind in zip(objects.tolist(), kinds.tolist(), strict=True):
        dist = math.hypot(ox - robot_x, oy - robot_y)
        if dist > sensor_range:
            continue
        angle = (math.atan2(oy - robot_y, ox - robot_x) - yaw) % two_pi
        if angle > math.pi:
            angle -= two_pi
        if abs(angle) > half_span:
            continue
        k = min(int((angle + half_span) / bin_width), n_bins - 1)
        # rllab writes objects from far to near, so the closest one wins: the largest intensity.
        intensity = 1.0 - dist / sensor_range
        if intensity > readings[kind][k]:
            readings[kind][k] = intensity
    return np.array(readings[0]), np.array(readings[1])


class GatherEnv(HIROMujocoEnv):
    """Ant Gather (rllab's Gather, Duan et al. 2016, as used by HIRO): collect apples, avoid bombs.

    The HIRO release's ant (timestep 0.02, frame_skip 5, motors +-30 with gear 1) in a square arena
    walled at ``activity_range + 1`` (walls 1 high, as rllab). Each reset places ``n_apples`` apples and
    ``n_bombs`` bombs at distinct random points of the even-integer grid of
    ``[-activity_range, activity_range)^2``, none within ``robot_object_spacing`` of the start (rllab's
    rule). The ant collects an object by coming within ``catch_range`` of it.

    The paper's settings, which are this env's defaults: activity range 10 and sensor span 2 pi (rllab's
    own defaults: 6 and pi); rllab's defaults otherwise: 8 apples, 8 bombs, catch range 1, robot-object
    spacing 2, 10 bins, sensor range 6. rllab's ``dying_cost`` of -10 is not applied by default: the
    paper's reward is apples minus bombs.

    ## Action Space
    ``Box(-30, 30, (8,), float32)``: torques of the 8 motors, as in :class:`~sb3_hiro_envs.maze_env.MazeEnv`.

    ## Observation Space
    ``Box(-inf, inf, (30 + 2 * n_bins,), float64)`` (50 by default):

    | Num                  | Observation                                                | Unit         |
    |----------------------|------------------------------------------------------------|--------------|
    | 0-14                 | ant qpos: x, y, z, quaternion w x y z, 8 joint angles      | m, rad       |
    | 15-28                | ant qvel: torso velocity (6), 8 joint angular velocities   | m/s, rad/s   |
    | 29                   | time step t times 0.001                                    | -            |
    | 30 to 29 + n_bins    | apple readings, bin k covers heading-relative angles       | -            |
    |                      | [-span/2 + k span/n_bins, -span/2 + (k+1) span/n_bins)      |              |
    | 30 + n_bins to end   | bomb readings, same bins                                   | -            |

    A reading is ``1 - d / sensor_range`` for the closest object of that kind in the bin (d its distance),
    0 if none is within ``sensor_range``.

    ## Rewards
    +1 for each apple and -1 for each bomb collected in the step; ``dying_cost`` on the step the ant falls.
    ``info``: ``x_position``, ``y_position``, ``apples`` and ``bombs`` (collected so far this episode).
    No ``is_success``: the paper reports the reward (HIRO: 3.02).

    ## Starting State
    The ant at the origin, torso z 0.75, qpos += U(-0.1, 0.1), qvel += 0.1 N(0, 1).

    ## Episode End
    Terminated when the ant falls (torso z outside ``healthy_z_range``, (0.2, 1.0) as rllab's ant, or
    a non-finite state) or when every object has been collected; truncated at 500 steps (``TimeLimit``).

    ## Arguments
    :param agent: ``"ant"`` (the paper's); ``"point"`` also works (unscaled arena, never falls).
    :param n_apples: Number of apples.
    :param n_bombs: Number of bombs.
    :param activity_range: Objects are placed in ``[-activity_range, activity_range)^2``.
    :param robot_object_spacing: No object closer than this to the start.
    :param catch_range: An object is collected within this distance.
    :param n_bins: Number of sensor bins per object kind.
    :param sensor_range: Range of the sensor.
    :param sensor_span: Angular span of the sensor (radians).
    :param dying_cost: Reward of the step on which the ant falls (rllab: -10).
    :param healthy_z_range: The ant has fallen when its torso z leaves this range.
    :param reset_noise_scale: Scale of the reset noise (the release: 0.1).
    :param render_mode: None, ``"human"``, ``"rgb_array"`` or ``"depth_array"``.
    :param width: Width of rendered images.
    :param height: Height of rendered images.
    :param camera_name: Camera for renders; None: ``"top_down"``, showing the whole arena.
    """

    def __init__(
        self,
        agent: str = "ant",
        n_apples: int = 8,
        n_bombs: int = 8,
        activity_range: float = 10.0,
        robot_object_spacing: float = 2.0,
        catch_range: float = 1.0,
        n_bins: int = 10,
        sensor_range: float = 6.0,
        sensor_span: float = 2 * math.pi,
        dying_cost: float = 0.0,
        healthy_z_range: tuple[float, float] = (0.2, 1.0),
        reset_noise_scale: float = 0.1,
        render_mode: str | None = None,
        width: int = DEFAULT_SIZE,
        height: int = DEFAULT_SIZE,
        camera_name: str | None = None,
    ) -> None:
        agent_obj = make_agent(agent, reset_noise_scale=reset_noise_scale)
        # the arena holds (2 * (activity_range // 2))^2 - 1 object cells: at least 3
        if not is_real(activity_range) or activity_range < 2:
            raise ValueError(f"activity_range={activity_range!r} must be a number >= 2 (rllab's Gather: 10)")
        for name, value in (("catch_range", catch_range), ("sensor_range", sensor_range), ("sensor_span", sensor_span)):
            if not is_real(value) or not value > 0:
                raise ValueError(f"{name}={value!r} must be a number > 0 (rllab's Gather: {_RLLAB[name]:g})")
        if not is_real(robot_object_spacing) or robot_object_spacing < 0:
            raise ValueError(f"robot_object_spacing={robot_object_spacing!r} must be a number >= 0 (rllab's Gather: 2)")
        if not is_real(dying_cost):
            raise ValueError(f"dying_cost={dying_cost!r} must be a finite number")
        if not (len(healthy_z_range) == 2 and all(map(is_real, healthy_z_range)) and healthy_z_range[0] < healthy_z_range[1]):
            raise ValueError(f"healthy_z_range={healthy_z_range!r} must be (low, high) with low < high")
        half = int(activity_range // 2)
        n_cells = (2 * half) ** 2 - 1
        if n_apples < 0 or n_bombs < 0 or n_apples + n_bombs > n_cells:
            raise ValueError(
                f"n_apples={n_apples!r}, n_bombs={n_bombs!r}: need 0 <= n_apples + n_bombs <= {n_cells} for "
                f"activity_range={activity_range!r}"
            )
        if not isinstance(n_bins, (int, np.integer)) or isinstance(n_bins, bool) or n_bins < 1:
            raise ValueError(f"n_bins={n_bins!r} must be an integer >= 1")
        self.n_apples = n_apples
        self.n_bombs = n_bombs
        self.activity_range = activity_range
        self.robot_object_spacing = robot_object_spacing
        self.catch_range = catch_range
        self.n_bins = n_bins
        self.sensor_range = sensor_range
        self.sensor_span = sensor_span
        self.dying_cost = dying_cost
        self.healthy_z_range = healthy_z_range
        n_objects = n_apples + n_bombs
        self.objects = np.zeros((0, 2))
        self.kinds = np.zeros(0, dtype=int)
        self._alive = np.zeros(0, dtype=bool)
        self._collected = [0, 0]
        self._wall = activity_range + 1

        n_obs = agent_obj.obs_dim + 1 + 2 * n_bins
        observation_space = spaces.Box(low=-np.inf, high=np.inf, shape=(n_obs,), dtype=np.float64)
        model_path = cached_model_path(
            (agent, "gather", f"{activity_range:g}", n_objects),
            lambda: build_gather_mjcf(agent_obj, activity_range, n_objects),
        )
        super().__init__(agent_obj, model_path, observation_space, 0.05, render_mode, width, height, camera_name)
        self._object_sites = [self.model.site(f"object_{k}").id for k in range(n_objects)]

    @property
    def alive(self) -> np.ndarray:
        """Which of ``objects`` (kinds in ``kinds``) are still in the arena: a copy, True where not yet collected."""
        return self._alive.copy()

    def _hidden_indices(self) -> tuple[int, ...]:
        start = self.agent.obs_dim + 1
        return tuple(range(start, start + 2 * self.n_bins))

    def _blocked(self, x: float, y: float, new_x: float, new_y: float) -> bool:
        # The manual collision check of a kinematic agent: the inner faces of the walls.
        inner = self._wall - 0.5
        return not (-inner < new_x < inner and -inner < new_y < inner)

    def _place_objects(self) -> None:
        half = int(self.activity_range // 2)
        chosen: list[tuple[int, int]] = []
        while len(chosen) < self.n_apples + self.n_bombs:
            x, y = (int(v) * 2 for v in self.np_random.integers(-half, half, size=2))
            if x * x + y * y < self.robot_object_spacing**2 or (x, y) in chosen:
                continue
            chosen.append((x, y))
        self.objects = np.array(chosen, dtype=np.float64).reshape(-1, 2)
        self.kinds = np.array([APPLE] * self.n_apples + [BOMB] * self.n_bombs, dtype=int)
        self._alive = np.ones(len(chosen), dtype=bool)
        for k, site in enumerate(self._object_sites):
            self.model.site_pos[site, :2] = self.objects[k]
            self.model.site_rgba[site] = APPLE_RGBA if self.kinds[k] == APPLE else BOMB_RGBA

    def _get_obs(self) -> np.ndarray:
        data = self.data
        agent = self.agent
        x, y, _ = agent.position(data)
        alive = self._alive
        apples, bombs = sensor_readings(
            (x, y), agent.yaw(data), self.objects[alive], self.kinds[alive], self.n_bins, self.sensor_range, self.sensor_span
        )
        return np.concatenate(
            (data.qpos[: agent.n_qpos_obs], data.qvel[: agent.n_qvel_obs], (self._t * 0.001,), apples, bombs)
        )

    def _get_info(self) -> dict[str, Any]:
        x, y, _ = self.agent.position(self.data)
        return {"x_position": x, "y_position": y, "apples": self._collected[APPLE], "bombs": self._collected[BOMB]}

    def _fallen(self) -> bool:
        if self.agent.kinematic:
            return False
        z = self.data.qpos[2]
        low, high = self.healthy_z_range
        return not (low <= z <= high and np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._check_action(action)
        self.agent.step(self.model, self.data, action, self._blocked)
        self._t += 1
        if self._fallen():
            # rllab: the step on which the robot dies gets the dying cost, nothing is collected.
            reward, terminated = float(self.dying_cost), True
        else:
            x, y, _ = self.agent.position(self.data)
            d2 = (self.objects[:, 0] - x) ** 2 + (self.objects[:, 1] - y) ** 2
            caught = self._alive & (d2 < self.catch_range**2)
            reward = 0.0
            for k in np.flatnonzero(caught):
                self._collected[self.kinds[k]] += 1
                reward += 1.0 if self.kinds[k] == APPLE else -1.0
                self.model.site_rgba[self._object_sites[k], 3] = 0.0
            self._alive &= ~caught
            terminated = not self._alive.any()
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), reward, terminated, False, self._get_info()

    def reset_model(self) -> np.ndarray:
        self.agent.reset(self.model, self.data, self.init_qpos, self.np_random)
        self._place_objects()
        self._collected = [0, 0]
        self._t = 0
        return self._get_obs()

    def _get_reset_info(self) -> dict[str, Any]:
        return self._get_info()
