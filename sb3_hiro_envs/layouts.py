"""Maze layouts of the HIRO release (``maze_env_utils.construct_maze``) and their MJCF.

A layout is a grid of cells. Cell (row ``i``, column ``j``) has its centre at
``x = size * j - x0``, ``y = size * i - y0``, where ``(x0, y0) = (size * j_r, size * i_r)`` is the
start cell ``r``, so the agent starts at the origin; columns map to x and rows to y.
Walls are boxes filling their cell, ``0.5 * size`` tall (4 for the ant's 8-wide cells).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property

import numpy as np

# Cell legend of the release.
WALL = 1
FREE = 0
START = "r"
CHASM = -1
BLOCK_XY = "XY"  # movable block sliding in x and y
BLOCK_YZ = "YZ"  # movable block sliding in y and z (falls into a chasm)

#: Height of the walls (and of the Fall platform) in units of the cell size (the release's ``maze_height``).
MAZE_HEIGHT = 0.5


def _static_box(worldbody: ET.Element, name: str, pos: tuple[float, float, float], **attributes: str) -> None:
    """A fixed box in a body of its own (no joint, so welded to the world).

    Physically the same as a geom of the world body, but MuJoCo's broadphase then culls it per body, which
    makes a step of the ant in a maze cheaper than with all walls in the world body.
    """
    body = ET.SubElement(worldbody, "body", name=f"{name}_body", pos=f"{pos[0]:g} {pos[1]:g} {pos[2]:g}")
    ET.SubElement(body, "geom", name=name, type="box", pos="0 0 0", **attributes)


@dataclass(frozen=True)
class MovableBlock:
    """A movable block of a layout.

    :param name: Body name in the MJCF (``movable_<i>_<j>``).
    :param cell: Its (row, column) in the grid.
    :param axes: The axes of its slide joints, a subset of ``"xyz"``.
    """

    name: str
    cell: tuple[int, int]
    axes: str

    @property
    def falling(self) -> bool:
        """Whether it can drop along z (into a chasm)."""
        return "z" in self.axes


@dataclass(frozen=True)
class Layout:
    """A grid of cells, as in the release.

    :param name: Name of the layout (``"maze"``, ``"push"``, ``"fall"``).
    :param grid: Rows of cells: ``1`` wall, ``0`` free, ``"r"`` start, ``-1`` chasm, ``"XY"`` / ``"YZ"`` movable blocks.
    """

    name: str
    grid: tuple[tuple[int | str, ...], ...]

    def __post_init__(self) -> None:
        starts = [(i, j) for i, row in enumerate(self.grid) for j, cell in enumerate(row) if cell == START]
        if len(starts) != 1:
            raise ValueError(f"layout {self.name!r} must have exactly one start cell 'r', found {len(starts)}")
        if len({len(row) for row in self.grid}) != 1:
            raise ValueError(f"layout {self.name!r} has rows of different lengths")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return len(self.grid), len(self.grid[0])

    @cached_property
    def start_cell(self) -> tuple[int, int]:
        """(row, column) of the start cell."""
        return next((i, j) for i, row in enumerate(self.grid) for j, cell in enumerate(row) if cell == START)

    @property
    def elevated(self) -> bool:
        """Whether the layout has a chasm, hence a raised platform under every other cell."""
        return any(cell == CHASM for row in self.grid for cell in row)

    @cached_property
    def wall_mask(self) -> np.ndarray:
        """Boolean (rows, columns) array, True on wall cells."""
        return np.array([[cell == WALL for cell in row] for row in self.grid], dtype=bool)

    @cached_property
    def chasm_mask(self) -> np.ndarray:
        """Boolean (rows, columns) array, True on chasm cells."""
        return np.array([[cell == CHASM for cell in row] for row in self.grid], dtype=bool)

    @cached_property
    def blocks(self) -> tuple[MovableBlock, ...]:
        """The movable blocks, in grid order (the order of their joints in qpos)."""
        return tuple(
            MovableBlock(f"movable_{i}_{j}", (i, j), cell.lower())
            for i, row in enumerate(self.grid)
            for j, cell in enumerate(row)
            if cell in (BLOCK_XY, BLOCK_YZ)
        )

    def cell_center(self, i: int, j: int, size: float) -> tuple[float, float]:
        """Centre (x, y) of cell (i, j).

        :param i: Row.
        :param j: Column.
        :param size: Cell size (8 for the ant, 4 for the point).
        """
        i0, j0 = self.start_cell
        return size * (j - j0), size * (i - i0)

    def cell_of(self, x: float, y: float, size: float) -> tuple[int, int]:
        """(row, column) of the cell that contains (x, y); may lie outside the grid.

        :param x: Position x.
        :param y: Position y.
        :param size: Cell size.
        """
        i0, j0 = self.start_cell
        return int(np.floor(y / size + 0.5)) + i0, int(np.floor(x / size + 0.5)) + j0

    def bounds(self, size: float) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the whole grid, outer walls included.

        :param size: Cell size.
        """
        rows, cols = self.shape
        x_min, y_min = self.cell_center(0, 0, size)
        x_max, y_max = self.cell_center(rows - 1, cols - 1, size)
        return x_min - size / 2, x_max + size / 2, y_min - size / 2, y_max + size / 2

    def floor_height(self, size: float) -> float:
        """Height the agent walks on at the start: the platform top for Fall, else 0.

        :param size: Cell size.
        """
        return MAZE_HEIGHT * size if self.elevated else 0.0

    def add_to_mjcf(self, worldbody: ET.Element, size: float) -> None:
        """Add the walls, the platform and the movable blocks to an MJCF ``worldbody``, as the release does.

        :param worldbody: The ``worldbody`` element of the agent's MJCF.
        :param size: Cell size.
        """
        height = MAZE_HEIGHT * size
        offset = self.floor_height(size)
        half = 0.5 * size
        for i, row in enumerate(self.grid):
            for j, cell in enumerate(row):
                x, y = self.cell_center(i, j, size)
                if self.elevated and cell != CHASM:
                    _static_box(
                        worldbody,
                        name=f"elevated_{i}_{j}",
                        pos=(x, y, height / 2),
                        size=f"{half:g} {half:g} {height / 2:g}",
                        contype="1",
                        conaffinity="1",
                        rgba="0.9 0.9 0.9 1",
                    )
                if cell == WALL:
                    _static_box(
                        worldbody,
                        name=f"block_{i}_{j}",
                        pos=(x, y, offset + height / 2),
                        size=f"{half:g} {half:g} {height / 2:g}",
                        contype="1",
                        conaffinity="1",
                        rgba="0.4 0.4 0.4 1",
                    )
        for block in self.blocks:
            self._add_block(worldbody, block, size, height, offset)

    def _add_block(self, worldbody: ET.Element, block: MovableBlock, size: float, height: float, offset: float) -> None:
        # The release shrinks a falling block to 0.99 of the cell so that it drops through the gap.
        shrink = 0.99 if block.falling else 1.0
        x, y = self.cell_center(*block.cell, size)
        body = ET.SubElement(worldbody, "body", name=block.name, pos=f"{x:g} {y:g} {offset + height / 2:g}")
        ET.SubElement(
            body,
            "geom",
            name=f"{block.name}_geom",
            type="box",
            pos="0 0 0",
            size=f"{0.5 * size * shrink:g} {0.5 * size * shrink:g} {height / 2:g}",
            mass="0.001" if block.falling else "0.0002",
            contype="1",
            conaffinity="1",
            rgba="0.9 0.1 0.1 1",
        )
        for axis in block.axes:
            vector = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}[axis]
            if axis == "z":
                limited, joint_range = "true", f"{-offset:g} 0"
            else:
                limited, joint_range = ("true" if block.falling else "false"), f"{-size:g} {size:g}"
            ET.SubElement(
                body,
                "joint",
                name=f"{block.name}_{axis}",
                type="slide",
                axis=vector,
                pos="0 0 0",
                armature="0",
                damping="0",
                limited=limited,
                range=joint_range,
                margin="0.01",
            )


MAZE = Layout(
    "maze",
    (
        (1, 1, 1, 1, 1),
        (1, "r", 0, 0, 1),
        (1, 1, 1, 0, 1),
        (1, 0, 0, 0, 1),
        (1, 1, 1, 1, 1),
    ),
)
PUSH = Layout(
    "push",
    (
        (1, 1, 1, 1, 1),
        (1, 0, "r", 1, 1),
        (1, 0, "XY", 0, 1),
        (1, 1, 0, 1, 1),
        (1, 1, 1, 1, 1),
    ),
)
FALL = Layout(
    "fall",
    (
        (1, 1, 1, 1),
        (1, "r", 0, 1),
        (1, 0, "YZ", 1),
        (1, -1, -1, 1),
        (1, 0, 0, 1),
        (1, 1, 1, 1),
    ),
)

#: The layouts by name.
LAYOUTS: dict[str, Layout] = {layout.name: layout for layout in (MAZE, PUSH, FALL)}


def get_layout(name: str) -> Layout:
    """The layout called ``name``.

    :param name: One of :data:`LAYOUTS`.
    """
    if name not in LAYOUTS:
        raise ValueError(f"layout={name!r} is not a known layout; choose one of {sorted(LAYOUTS)}")
    return LAYOUTS[name]
