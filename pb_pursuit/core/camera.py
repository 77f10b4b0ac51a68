"""Where `Simulator.render` looks from: a pinhole camera as plain configuration, and the default view of the room."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from pb_pursuit.common.checks import check_count
from pb_pursuit.core.arena import ArenaConfig

# How far inside the room's top corner the default camera sits [m]: PyBullet's TinyRenderer draws the room's
# translucent walls opaque, so a camera outside the room would see only a wall.
_CORNER_INSET = 0.05


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera: ``eye`` and ``target`` (3,) [m] in the world frame, ``up`` (3,) the image's up
    direction, ``fov`` the vertical field of view [rad], ``width`` x ``height`` the image size [px], ``near``
    and ``far`` the clipping distances [m]. `Camera.overlooking(arena)` is the default 3/4 view of the room."""

    eye: tuple
    target: tuple
    up: tuple = (0.0, 0.0, 1.0)
    fov: float = math.radians(70.0)
    width: int = 320
    height: int = 240
    near: float = 0.05
    far: float = 20.0

    def __post_init__(self):
        for name in ("eye", "target", "up"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"Camera.{name} must be three finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(value.tolist()))
        sight = np.subtract(self.target, self.eye)
        if np.linalg.norm(np.cross(sight, self.up)) < 1e-9 * max(np.linalg.norm(sight), 1e-9):
            raise ValueError(f"Camera.target must differ from eye and not lie along up; got eye {self.eye}, "
                             f"target {self.target}, up {self.up}")
        if not 0.0 < self.fov < math.pi:
            raise ValueError(f"Camera.fov must lie in (0, pi) rad, got {self.fov!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            check_count(f"Camera.{name} [px]", value, minimum=1, maximum=4096)
        if not 0.0 < self.near < self.far:
            raise ValueError(f"Camera clipping must satisfy 0 < near < far, got near={self.near!r}, far={self.far!r}")

    @classmethod
    def overlooking(cls, arena: ArenaConfig | None = None, width: int = 320, height: int = 240) -> Camera:
        """The room seen from just under the ceiling in its (-x, -y) corner, looking across to the far corner:
        the floor, the far walls and everything flying in between are in view."""
        arena = arena if arena is not None else ArenaConfig()
        sx, sy, sz = arena.size
        eye = (-sx / 2 + _CORNER_INSET, -sy / 2 + _CORNER_INSET, sz - _CORNER_INSET)
        return cls(eye=eye, target=(0.08 * sx, 0.08 * sy, sz / 6), width=width, height=height)
