"""The room the drones fly in, as configuration: a box of floor, four walls and ceiling, origin at the floor's
centre."""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class ArenaConfig:
    """A ``size`` = (width x, length y, height z) room [m] with walls ``wall_thickness`` thick, Z up.

    The target box, ``target_size`` (x, y, z) [m], starts at ``target_position`` (its centre);
    `Simulator.reset(..., target=...)` moves it. The defaults are the paper's 5 x 5 x 3 m room with the
    20 cm box resting in a corner.
    """

    size: tuple = (5.0, 5.0, 3.0)
    wall_thickness: float = 0.1
    target_position: tuple = (2.0, 2.0, 0.1)
    target_size: tuple = (0.2, 0.2, 0.2)

    @property
    def target_half_extents(self) -> np.ndarray:
        """Half sizes (3,) of the target box [m]."""
        return 0.5 * np.asarray(self.target_size, dtype=float)

    @property
    def target_half_extent(self) -> float:
        """The largest half size of the target box [m]: the margin that keeps it inside the room whatever
        its orientation."""
        return float(self.target_half_extents.max())

    def __post_init__(self):
        if len(self.target_size) != 3 or not all(np.isfinite(s) and s > 0 for s in self.target_size):
            raise ValueError(f"ArenaConfig.target_size must be three positive lengths [m], got {self.target_size!r}")
        if len(self.size) != 3 or not all(np.isfinite(s) and s > 0 for s in self.size):
            raise ValueError(f"ArenaConfig.size must be three positive lengths [m], got {self.size!r}")
        if not (np.isfinite(self.wall_thickness) and self.wall_thickness > 0):
            raise ValueError(f"ArenaConfig.wall_thickness must be > 0, got {self.wall_thickness!r}")
        if not self.contains(self.target_position, margin=self.target_half_extent):
            raise ValueError(f"ArenaConfig.target_position {self.target_position!r} is not inside the room "
                             f"{self.bounds().tolist()}")

    def bounds(self) -> np.ndarray:
        """[[x_min, y_min, z_min], [x_max, y_max, z_max]] of the free space inside the room."""
        sx, sy, sz = self.size
        return np.array([[-sx / 2, -sy / 2, 0.0], [sx / 2, sy / 2, sz]])

    def contains(self, points, margin: float | np.ndarray = 0.0) -> bool:
        """Whether every point (..., 3) lies inside the room with ``margin`` metres to spare (a number, or
        per axis and point, broadcast against ``points``)."""
        lo, hi = self.bounds()
        pts = np.asarray(points, dtype=float)
        return bool(np.all((pts >= lo + margin) & (pts <= hi - margin)))

    def slabs(self):
        """(label, centre, half_extents) of the six boxes that enclose the room."""
        sx, sy, sz = self.size
        t = self.wall_thickness
        return [
            ("floor", (0.0, 0.0, -t / 2), (sx / 2 + t, sy / 2 + t, t / 2)),
            ("ceiling", (0.0, 0.0, sz + t / 2), (sx / 2 + t, sy / 2 + t, t / 2)),
            ("wall", (sx / 2 + t / 2, 0.0, sz / 2), (t / 2, sy / 2 + t, sz / 2)),
            ("wall", (-sx / 2 - t / 2, 0.0, sz / 2), (t / 2, sy / 2 + t, sz / 2)),
            ("wall", (0.0, sy / 2 + t / 2, sz / 2), (sx / 2, t / 2, sz / 2)),
            ("wall", (0.0, -sy / 2 - t / 2, sz / 2), (sx / 2, t / 2, sz / 2)),
        ]
