"""The game's compiled functions, in one file: the observation frames, the too-close charges and the quiet step
that calls both.

They are together because numba's on-disk cache (``cache=True``) refreshes a function only when its own file
changes, not when a function it calls changes in another file: with the quiet step in a file of its own, an edit
of the referee's charges would have left the env's quiet steps on the old rules while `Referee.judge` ran the
new. Here an edit of any refreshes them all. (They still call `pb_pursuit.core.kernel`'s readouts: after an edit
there, remove the ``__pycache__`` folders.)
"""
from __future__ import annotations

import math

import numba
import numpy as np

from pb_pursuit.core.kernel import POS, VEL, yaw_readout


@numba.njit(cache=True)
def write_frames(head, tail, pos, vel, target, yaws, rotate, out):
    """Every drone's observation frame (`ObservationLayout`) from target (3,), positions and velocities (n, 3)
    and yaws (n,), written to ``out`` (n, width)."""
    n = pos.shape[0]
    points = np.zeros((2 * n + 2, 3))
    points[:n] = pos
    points[n] = target
    points[n + 2:] = vel
    for i in range(n):
        c, s = (math.cos(yaws[i]), math.sin(yaws[i])) if rotate else (1.0, 0.0)
        for k in range(head.shape[1]):
            x = points[head[i, k], 0] - points[tail[i, k], 0]
            y = points[head[i, k], 1] - points[tail[i, k], 1]
            out[i, 3 * k] = c * x + s * y
            out[i, 3 * k + 1] = c * y - s * x
            out[i, 3 * k + 2] = points[head[i, k], 2] - points[tail[i, k], 2]


@numba.njit(cache=True)
def write_frames_from_rows(head, tail, rows, target, rotate, out):
    """`write_frames` from the Simulator's state rows (n, 13), the yaws read from their quaternions."""
    n = rows.shape[0]
    pos, vel, yaws = np.empty((n, 3)), np.empty((n, 3)), np.zeros(n)
    for i in range(n):
        for a in range(3):
            pos[i, a] = rows[i, POS + a]
            vel[i, a] = rows[i, VEL + a]
    if rotate:
        yaw_readout(rows, yaws)
    write_frames(head, tail, pos, vel, target, yaws, rotate, out)


@numba.njit(cache=True)
def advance_and_gather(head, tail, rows, target, rotate, frames, gather, out):
    """Shift the history ``frames`` (n, length, width) by one frame, write the newest from the state rows, and
    copy the entries at the flat indices ``gather`` to ``out``."""
    n, length = frames.shape[0], frames.shape[1]
    for i in range(n):
        for k in range(length - 1):
            frames[i, k, :] = frames[i, k + 1, :]
    newest = np.empty((n, frames.shape[2]))
    write_frames_from_rows(head, tail, rows, target, rotate, newest)
    frames[:, length - 1, :] = newest
    flat = frames.ravel()
    for k in range(gather.shape[0]):
        out[k] = flat[gather[k]]


@numba.njit(cache=True)
def charge_too_close(pos, active, apart, rule, rewards):
    """Charge C2 to every chaser in the game now within d_eps of a teammate in the game (``rule``: d_eps, C2,
    per step): every such step if per step, else only when it was apart from all of them after the previous
    step (``apart``, updated)."""
    d_eps, c2, per_step = rule[0], rule[1], rule[2] != 0.0
    n = pos.shape[0]
    for i in range(1, n):
        close = False
        for j in range(1, n):
            if j != i and active[i] and active[j]:
                dx, dy, dz = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
                close = close or math.sqrt(dx * dx + dy * dy + dz * dz) < d_eps
        if close and (per_step or apart[i]):
            rewards[i] -= c2
        apart[i] = not close


@numba.njit(cache=True)
def quiet_step(rows, target, entries, points, constants, frames, ledger, memory, rewards):
    """A quiet step (`pb_pursuit.game.quiet.QuietStep` says what it takes and gives)."""
    n, vectors = rows.shape[0], frames.shape[2] // 3
    tables = constants[2:2 + 2 * n * vectors].reshape(2, n, vectors)
    gather = constants[2 + 2 * n * vectors:]
    advance_and_gather(tables[0], tables[1], rows, target, constants[1] != 0, frames, gather, entries)
    for a in range(3):
        for i in range(n):
            points[i, a] = rows[i, POS + a]
        points[n, a] = target[a]
    rewards[:] = ledger[3:]
    if constants[0] != 0:
        charge_too_close(points[:n], memory[0], memory[1], ledger[:3], rewards)
