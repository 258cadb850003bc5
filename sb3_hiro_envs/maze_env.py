"""The HIRO navigation envs: an agent (ant, point) in a layout (maze, push, fall) with a navigation task."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import DEFAULT_SIZE

from sb3_hiro_envs.agents import Agent, make_agent
from sb3_hiro_envs.core import TARGET_RGBA, HIROMujocoEnv, add_markers, cached_model_path, mjcf_to_string
from sb3_hiro_envs.layouts import CHASM, MAZE_HEIGHT, WALL, Layout, get_layout
from sb3_hiro_envs.tasks import TASKS, NavigationTask, navigation_reward, target_distance

_FREE, _WALL, _CHASM = 0, 1, 2


def build_maze_mjcf(agent: Agent, layout: Layout) -> str:
    """The MJCF of ``agent`` in ``layout``: the agent's asset plus walls, platform, blocks, camera and markers.

    :param agent: The agent.
    :param layout: The layout.
    """
    size = agent.cell_size
    tree = agent.load_mjcf(layout.floor_height(size))
    if layout.blocks:
        # The release: better contact detection with movable blocks.
        default_geom = tree.find("./default/geom")
        assert default_geom is not None
        default_geom.set("solimp", ".995 .995 .01")
    worldbody = tree.find("./worldbody")
    assert worldbody is not None
    layout.add_to_mjcf(worldbody, size)
    add_markers(worldbody, layout.bounds(size), marker_size=0.1 * size)
    return mjcf_to_string(tree)


def _crossed_face_axis(center: tuple[float, float], half: float, start: tuple[float, float], end: tuple[float, float]) -> int:
    """The axis (0: x, 1: y) of the face of a square footprint that the move from ``start`` to ``end`` (inside it) crosses.

    The footprint is the intersection of an x slab and a y slab; the face crossed is that of the slab the move
    enters last. A push through a face moves the block along its normal, as a contact would: a point coming
    from below pushes the block up, whatever the share of its move along x. When ``start`` already lies in both
    slabs (no face crossed), the larger component of the move.
    """
    entry = []
    for axis in (0, 1):
        gap = start[axis] - center[axis]
        if abs(gap) < half:
            entry.append(-math.inf)  # inside this slab from the start
        else:
            face = center[axis] + math.copysign(half, gap)
            entry.append((face - start[axis]) / (end[axis] - start[axis]))
    if entry[0] == entry[1] == -math.inf:
        return 0 if abs(end[0] - start[0]) >= abs(end[1] - start[1]) else 1
    return 0 if entry[0] >= entry[1] else 1


class _KinematicBlock:
    """A movable block as the point's collision check sees it: its footprint and slide joints.

    :param x: x of the block's body at rest.
    :param y: y of the block's body at rest.
    :param half: Half width of the block.
    :param qpos_adr: qpos address of its x, y and z slides (-1 where it has none).
    :param ranges: (low, high) of each slide (infinite where unlimited).
    """

    def __init__(
        self, x: float, y: float, half: float, qpos_adr: tuple[int, int, int], ranges: tuple[tuple[float, float], ...]
    ) -> None:
        self.x, self.y, self.half, self.qpos_adr, self.ranges = x, y, half, qpos_adr, ranges

    @classmethod
    def from_model(cls, model: mujoco.MjModel, name: str) -> _KinematicBlock:
        """Read the block called ``name`` from the model.

        :param model: The MuJoCo model.
        :param name: Body name of the block.
        """
        adr, ranges = [-1, -1, -1], [(-math.inf, math.inf)] * 3
        for axis, letter in enumerate("xyz"):
            joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_{letter}")
            if joint >= 0:
                adr[axis] = int(model.jnt_qposadr[joint])
                if model.jnt_limited[joint]:
                    ranges[axis] = (float(model.jnt_range[joint, 0]), float(model.jnt_range[joint, 1]))
        body = model.body(name)
        half = float(model.geom(f"{name}_geom").size[0])
        return cls(float(body.pos[0]), float(body.pos[1]), half, (adr[0], adr[1], adr[2]), tuple(ranges))

    def center(self, qpos: np.ndarray) -> tuple[float, float]:
        """Current (x, y) of the block's centre."""
        x_adr, y_adr, _ = self.qpos_adr
        return self.x + (qpos[x_adr] if x_adr >= 0 else 0.0), self.y + (qpos[y_adr] if y_adr >= 0 else 0.0)

    def fallen(self, qpos: np.ndarray) -> bool:
        """Whether the block has dropped into the chasm."""
        z_adr = self.qpos_adr[2]
        return z_adr >= 0 and qpos[z_adr] < 0.9 * self.ranges[2][0]

    def covers(self, qpos: np.ndarray, x: float, y: float) -> bool:
        """Whether (x, y) lies on the block's footprint, widened to bridge the gaps left by its 0.99 shrink."""
        cx, cy = self.center(qpos)
        reach = self.half / 0.99 + 0.05
        return abs(x - cx) <= reach and abs(y - cy) <= reach


class MazeEnv(HIROMujocoEnv):
    """The navigation tasks of HIRO (Nachum et al., 2018): Maze, Push and Fall, for the ant or the point.

    The world is generated from the release's grid (:mod:`sb3_hiro_envs.layouts`): cells 8 wide for the
    ant, 4 for the point, walls half a cell tall (4 for the ant); the agent starts at the origin.

    - **Maze**: a U-shaped corridor; the target at evaluation is its end, (0, 16).
    - **Push**: a light red block (slides in x and y) in the corridor; pushing it forward blocks the way
      to the target (0, 19); it must be pushed aside from the left.
    - **Fall**: the agent starts on a platform 4 high (top at z = 4), the target (0, 27, 4.5) lies beyond
      a chasm; the red block (slides in y and z) must be pushed into the chasm, where its top is flush
      with the platform, to walk across.

    Point versions: the world is half size (cell 4, walls 2), and so are all targets, the target ranges
    and the success distance (2.5): every number of the tables below times ``cell_size / 8 = 0.5``.

    ## Action Space
    Ant: ``Box(-30, 30, (8,), float32)``, torques of the 8 hip and ankle motors (gear 1) in the order
    hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3.
    Point: ``Box([-1, -0.25], [1, 0.25], (2,), float32)``: forward speed and turn; each step the heading
    changes by the turn, and the point moves ``0.2 * speed`` along its new heading (rllab's point, as the
    release moves it), unless that ends inside a wall cell (the move is then undone). The point collides as
    a point, with no radius, as in the release: it passes any gap, also the one beside a block pushed only
    part of the way aside (PointPush's block pushed right by 0.5 lets it by on the left).

    ## Observation Space
    ``Box(-inf, inf, (n,), float64)``; the movable blocks are not observed.

    Ant (n = 32; Fall: 33):

    | Num   | Observation                                           | Unit                     |
    |-------|-------------------------------------------------------|--------------------------|
    | 0     | x of the torso                                        | position (m)             |
    | 1     | y of the torso                                        | position (m)             |
    | 2     | z of the torso                                        | position (m)             |
    | 3-6   | orientation of the torso, quaternion w, x, y, z       | -                        |
    | 7-14  | angles of hip_1, ankle_1, hip_2, ..., hip_4, ankle_4  | angle (rad)              |
    | 15-17 | velocity of the torso, x, y, z                        | velocity (m/s)           |
    | 18-20 | angular velocity of the torso                         | angular velocity (rad/s) |
    | 21-28 | angular velocities of the 8 joints                    | angular velocity (rad/s) |
    | 29    | time step t times 0.001                               | -                        |
    | 30-31 | target x, y                                           | position (m)             |
    | 32    | target z (Fall only)                                  | position (m)             |

    Point (n = 9; Fall: 10):

    | Num | Observation                                   | Unit                     |
    |-----|-----------------------------------------------|--------------------------|
    | 0   | x of the point                                | position (m)             |
    | 1   | y of the point                                | position (m)             |
    | 2   | heading (yaw)                                 | angle (rad)              |
    | 3-4 | x, y velocity (the step's displacement / dt)  | velocity (m/s)           |
    | 5   | yaw rate (the step's turn / dt)               | angular velocity (rad/s) |
    | 6   | time step t times 0.001                       | -                        |
    | 7-8 | target x, y                                   | position (m)             |
    | 9   | target z (Fall only)                          | position (m)             |

    ## Rewards
    ``-||p - target||_2``, where p is the agent's (x, y) (Fall: (x, y, z)). The ant's z is its torso's
    centre; the point's is the centre of its ball (0.5 above the floor it moves on: 2.5 in PointFall).

    ``info``: ``distance`` (that L2 distance), ``is_success`` (``distance < 5``, the point: ``< 2.5``;
    read at the episode's last step this is the paper's success), ``x_position``, ``y_position``
    (and ``z_position`` for Fall).

    ## Starting State
    The agent at the origin (ant torso z 0.75, on the Fall platform 4.75). Ant: qpos += U(-0.1, 0.1),
    qvel += 0.1 N(0, 1), as in the release; point: (x, y, yaw) += U(-0.1, 0.1), velocity 0. Blocks at
    their cells at rest. The target, per episode:

    | task | training target (``evaluate=False``)     | ``multi_target=True`` (release)      | eval target   |
    |------|------------------------------------------|--------------------------------------|---------------|
    | Maze | uniform [-4, 20] x [-4, 20]              | same                                 | (0, 16)       |
    | Push | (0, 19)                                  | uniform [-16, 16] x [-4, 20]         | (0, 19)       |
    | Fall | (0, 27, 4.5)                             | uniform [-4, 12] x [-4, 28] x [0, 5] | (0, 27, 4.5)  |

    ## Episode End
    Never terminates (the paper: the episode does not end when the ant falls); truncated at 500 steps by
    the registered ``TimeLimit``.

    ## Arguments
    ``gymnasium.make("AntMaze-v0", evaluate=True)``; the IDs are ``{Ant,Point}{Maze,Push,Fall}-v0``
    (also registered as ``...HIRO-v0``).

    :param agent: ``"ant"`` or ``"point"``.
    :param layout: ``"maze"``, ``"push"`` or ``"fall"``.
    :param evaluate: Use the evaluation target every episode.
    :param target: A fixed target for every episode (overrides ``evaluate``); 2 values (Fall: 3) in the
        agent's units, inside the arena.
    :param multi_target: Draw training targets from the release's uniform "multi" range (Push, Fall)
        instead of the paper's fixed target.
    :param reset_noise_scale: Scale of the reset noise (the release: 0.1).
    :param render_mode: None, ``"human"``, ``"rgb_array"`` or ``"depth_array"``.
    :param width: Width of rendered images.
    :param height: Height of rendered images.
    :param camera_name: Camera for renders; None: ``"top_down"``, showing the whole arena.
    """

    def __init__(
        self,
        agent: str = "ant",
        layout: str = "maze",
        evaluate: bool = False,
        target: tuple[float, ...] | None = None,
        multi_target: bool = False,
        reset_noise_scale: float = 0.1,
        render_mode: str | None = None,
        width: int = DEFAULT_SIZE,
        height: int = DEFAULT_SIZE,
        camera_name: str | None = None,
    ) -> None:
        agent_obj = make_agent(agent, reset_noise_scale=reset_noise_scale)
        self.layout = get_layout(layout)
        self.task: NavigationTask = TASKS[self.layout.name].scaled(agent_obj.scale)
        for name, value in (("evaluate", evaluate), ("multi_target", multi_target)):
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name}={value!r} must be True or False")
        if evaluate and target is not None:
            raise ValueError(
                f"evaluate=True sets the task's evaluation target {tuple(self.task.eval_target)} and target={target!r} "
                "another one: give one of them"
            )
        self.evaluate = evaluate
        self.multi_target = multi_target
        self._fixed_target = None if target is None else self._check_target(target, agent_obj)
        self.target = np.array(self.task.eval_target, dtype=np.float64)

        n_obs = agent_obj.obs_dim + 1 + self.task.target_dim
        observation_space = spaces.Box(low=-np.inf, high=np.inf, shape=(n_obs,), dtype=np.float64)
        model_path = cached_model_path((agent, self.layout.name), lambda: build_maze_mjcf(agent_obj, self.layout))
        floor = self.layout.floor_height(agent_obj.cell_size)
        agent_obj.floor_height = floor
        super().__init__(agent_obj, model_path, observation_space, floor + 0.05, render_mode, width, height, camera_name)

        self._cells = [[_WALL if c == WALL else _CHASM if c == CHASM else _FREE for c in row] for row in self.layout.grid]
        self._blocks = [_KinematicBlock.from_model(self.model, block.name) for block in self.layout.blocks]

    # ----------------------------------------------------------------------------------------------
    def _check_target(self, target: tuple[float, ...], agent: Agent) -> np.ndarray:
        value = np.asarray(target, dtype=np.float64).ravel()
        dim = self.task.target_dim
        x_min, x_max, y_min, y_max = self.layout.bounds(agent.cell_size)
        z_max = 2 * MAZE_HEIGHT * agent.cell_size
        allowed = f"x in [{x_min:g}, {x_max:g}], y in [{y_min:g}, {y_max:g}]" + (f", z in [0, {z_max:g}]" if dim == 3 else "")
        if value.shape != (dim,) or not np.all(np.isfinite(value)):
            raise ValueError(f"target={target!r} must be {dim} finite numbers for layout {self.layout.name!r} ({allowed})")
        inside = x_min <= value[0] <= x_max and y_min <= value[1] <= y_max and (dim == 2 or 0.0 <= value[2] <= z_max)
        if not inside:
            raise ValueError(f"target={target!r} is outside the {agent.name} {self.layout.name!r} arena; allowed: {allowed}")
        i, j = self.layout.cell_of(float(value[0]), float(value[1]), agent.cell_size)
        i, j = min(max(i, 0), len(self.layout.grid) - 1), min(max(j, 0), len(self.layout.grid[0]) - 1)  # on the edge
        if self.layout.grid[i][j] == WALL:
            free = [
                self.layout.cell_center(r, c, agent.cell_size)
                for r, row in enumerate(self.layout.grid)
                for c, code in enumerate(row)
                if code != WALL
            ]
            raise ValueError(
                f"target={target!r} is inside a wall of the {agent.name} {self.layout.name!r} maze (cell row {i}, column "
                f"{j}), where the agent can never be; the centres of the cells it can reach are "
                + ", ".join(f"({x:g}, {y:g})" for x, y in free)
            )
        return value

    def _cell_code(self, x: float, y: float) -> int:
        """:data:`_FREE`, :data:`_WALL` or :data:`_CHASM` at (x, y); off the grid counts as wall."""
        size = self.agent.cell_size
        i0, j0 = self.layout.start_cell
        i = math.floor(y / size + 0.5) + i0
        j = math.floor(x / size + 0.5) + j0
        if i < 0 or j < 0 or i >= len(self._cells) or j >= len(self._cells[0]):
            return _WALL
        return self._cells[i][j]

    def _blocked(self, x: float, y: float, new_x: float, new_y: float) -> bool:
        """The manual collision check of a kinematic agent (the point), moving from (x, y) to (new_x, new_y).

        As the release: the move is stopped when it ends inside a wall cell. Movable blocks, which the
        point cannot push through MuJoCo, are pushed kinematically: a block the point walks into is moved
        along the normal of the face the point crossed (if it slides that way), as a contact pushes it, so
        that this face stays at the point's centre, without entering a wall or passing its joint range;
        when it cannot move (far enough), the point stops. A falling block whose footprint lies over the
        chasm drops into it (top flush with the platform) and is then floor. The point has no z joint and
        cannot fall: the chasm stops it like a wall, except where a fallen block fills it.
        """
        code = self._cell_code(new_x, new_y)
        if code == _WALL:
            return True
        qpos = self.data.qpos
        for block in self._blocks:
            if block.fallen(qpos):
                continue
            cx, cy = block.center(qpos)
            if abs(new_x - cx) < block.half and abs(new_y - cy) < block.half:
                axis = _crossed_face_axis((cx, cy), block.half, (x, y), (new_x, new_y))
                if not self._push(block, axis, (new_x - x, new_y - y)[axis], new_x, new_y):
                    return True
        if code == _CHASM:
            return not any(block.fallen(qpos) and block.covers(qpos, new_x, new_y) for block in self._blocks)
        return False

    def _push(self, block: _KinematicBlock, axis: int, move: float, new_x: float, new_y: float) -> bool:
        """Push ``block`` along ``axis`` (0: x, 1: y), the normal of the face the point crossed, so that face stays at
        the point's centre; whether the point may complete its move (``move`` along ``axis``, ending at ``new_x``,
        ``new_y``).
        """
        qpos = self.data.qpos
        adr = block.qpos_adr[axis]
        if adr < 0 or move == 0.0:
            return False
        center = block.center(qpos)
        face = center[axis] - math.copysign(block.half, move)
        wanted = qpos[adr] + (new_x, new_y)[axis] - face
        low, high = block.ranges[axis]
        offset = min(max(wanted, low), high)
        shifted = list(center)
        shifted[axis] += offset - qpos[adr]
        inner = block.half - 1e-6
        corners = [(shifted[0] + sx * inner, shifted[1] + sy * inner) for sx in (-1, 1) for sy in (-1, 1)]
        codes = [self._cell_code(cx, cy) for cx, cy in corners]
        if _WALL in codes:
            return False
        qpos[adr] = offset
        if block.qpos_adr[2] >= 0 and all(code == _CHASM for code in codes):
            qpos[block.qpos_adr[2]] = block.ranges[2][0]
        return offset == wanted

    def _hidden_indices(self) -> tuple[int, ...]:
        start = self.agent.obs_dim + 1
        return tuple(range(start, start + self.task.target_dim))

    # ----------------------------------------------------------------------------------------------
    def _get_obs(self) -> np.ndarray:
        data = self.data
        agent = self.agent
        return np.concatenate((data.qpos[: agent.n_qpos_obs], data.qvel[: agent.n_qvel_obs], (self._t * 0.001,), self.target))

    def _get_info(self) -> dict[str, Any]:
        position = self.agent.position(self.data)
        distance = target_distance(position, self.target)
        info = {
            "distance": distance,
            "is_success": distance < self.task.success_distance,
            "x_position": position[0],
            "y_position": position[1],
        }
        if self.task.target_dim == 3:
            info["z_position"] = position[2]
        return info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._check_action(action)
        self.agent.step(self.model, self.data, action, self._blocked)
        self._t += 1
        info = self._get_info()
        reward = navigation_reward(info["distance"])
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), reward, False, False, info

    def reset_model(self) -> np.ndarray:
        self.agent.reset(self.model, self.data, self.init_qpos, self.np_random)
        if self._fixed_target is not None:
            self.target = self._fixed_target.copy()
        else:
            self.target = self.task.sample_target(self.np_random, evaluate=self.evaluate, multi_target=self.multi_target)
        self._place_site(self._target_site, self.target, TARGET_RGBA)
        self._t = 0
        return self._get_obs()

    def _get_reset_info(self) -> dict[str, Any]:
        return self._get_info()
