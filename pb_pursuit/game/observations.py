"""Observations: every drone's observation frame from the positions, in one compiled call, and the history of
frames an observation stacks."""
from __future__ import annotations

import numpy as np

from pb_pursuit.game.config import GameConfig
from pb_pursuit.game.kernels import advance_and_gather, write_frames, write_frames_from_rows


class ObservationLayout:
    """Every drone's observation frame from the positions, for one GameConfig, in one compiled call.

    runner: [p_g - p_r, p_c1 - p_r, ..., p_cN - p_r]; chaser i: [p_cj - p_ci for j != i in order, p_r - p_ci];
    then the drone's own velocity if ``velocities``; all in the world frame, or in each drone's yaw frame.
    Frames are padded with zeros to the longest (the runner's) width; `frame_width(role)` is each role's.
    Vector k of drone i is ``point[head[i, k]] - point[tail[i, k]]`` in the table of points [positions (n),
    target, zero, velocities (n)]; the tables (``tables``: head and tail stacked, (2, n, width / 3)) are fixed
    by the config, so a step costs one call whatever the number of drones.
    """

    def __init__(self, config: GameConfig):
        n = config.n_drones
        self.config = config
        self.width = config.frame_width("runner")  # the longest frame; the others are padded to it
        target, zero, velocity = n, n + 1, n + 2
        self.tables = np.full((2, n, self.width // 3), zero, dtype=np.int64)
        self._head, self._tail = self.tables
        heads = [[target] + list(range(1, n))] + [[j for j in range(1, n) if j != i] + [0] for i in range(1, n)]
        for i, rows in enumerate(heads):
            self._head[i, :len(rows)] = rows
            self._tail[i, :len(rows)] = i
            if config.velocities:
                self._head[i, len(rows)] = velocity + i
        self.rotates = config.frame == "yaw"
        self._no_yaws = np.zeros(n)

    def frames(self, target, pos, vel, yaws=None, out=None) -> np.ndarray:
        """(n, width) frames, runner first, from target (3,), positions and velocities (n, 3) [world frame] and
        yaws (n,) [rad] (needed with ``frame="yaw"`` only), written to ``out`` (n, width) if given, else to a
        fresh float64 array, which is returned."""
        if yaws is None:
            if self.rotates:
                raise ValueError("yaws (n,) [rad] are needed for observations in the yaw frame, got None")
            yaws = self._no_yaws
        if out is None:
            out = np.empty((self.config.n_drones, self.width))
        write_frames(self._head, self._tail, pos, vel, target, yaws, self.rotates, out)
        return out

    def frames_from_rows(self, target, rows, out) -> np.ndarray:
        """The same frames from the Simulator's state rows (n, 13) (`Simulator.rows`: position, quaternion,
        velocity, angular velocity), headings read from the quaternions in the same call: the env's hot path."""
        write_frames_from_rows(self._head, self._tail, rows, target, self.rotates, out)
        return out

    def advance_from_rows(self, target, rows, history: FrameHistory, gather) -> np.ndarray:
        """`history.advance()` with the new frames from the Simulator's state rows (n, 13) written into it, then
        the entries at the flat indices ``gather`` of the history, all in one compiled call (the env's hot path,
        where each separate call would start from cold caches after the physics step): a fresh float32 array."""
        out = np.empty(len(gather), dtype=history.frames.dtype)
        advance_and_gather(self._head, self._tail, rows, target, self.rotates, history.frames, gather, out)
        return out


class FrameHistory:
    """The last ``length`` observation frames of ``n`` drones, ``frames`` (n, length, width), newest last.

    `start` fills it with one frame (the first frame repeated, as after a reset), `advance` drops the oldest
    and returns the newest slot (n, width) to be written in place: the env and the pilots stack their frames
    the same way.
    """

    def __init__(self, n: int, length: int, width: int, dtype=np.float32):
        self.frames = np.zeros((n, length, width), dtype=dtype)
        self.started = False

    def start(self, frame) -> None:
        """A new episode: every slot holds ``frame`` (n, width)."""
        self.frames[:] = np.asarray(frame)[:, None, :]
        self.started = True

    def advance(self) -> np.ndarray:
        """Shift the history by one frame; the newest slot (a view, to write the new frame into)."""
        if self.frames.shape[1] > 1:
            self.frames[:, :-1] = self.frames[:, 1:]
        return self.frames[:, -1]

    def push(self, frame) -> None:
        """`start` with ``frame`` on the first call after `reset`, else `advance` and write it."""
        if self.started:
            self.advance()[:] = frame
        else:
            self.start(frame)

    def reset(self) -> None:
        """Forget the episode: the next `push` starts the history again."""
        self.started = False
