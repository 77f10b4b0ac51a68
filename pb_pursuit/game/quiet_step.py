"""A quiet control step judged and observed in one compiled call: the game env's hot path.

Most steps of an episode are quiet: nothing touches (or only chasers that crashed earlier, lying where they
fell) and it is not the last step. The rules then come down to the step penalties and the too-close charges
(`Referee`), the observations to one more frame of history gathered into the agents' observation entries
(`ObservationLayout.advance_from_rows`), and the infos need a copy of the positions. Right after the physics
step every separate call starts from cold caches and pays its own dispatch, so these three are one call here,
made of the same compiled functions, and so giving the same numbers.
"""
from __future__ import annotations

import numba
import numpy as np

from pb_pursuit.core.kernel import POS
from pb_pursuit.game.observations import FrameHistory, ObservationLayout, _advance_and_gather
from pb_pursuit.game.referee import Referee, _charge_too_close


class QuietStep:
    """A quiet step's rewards, observation entries and positions, for one env's layout, referee and history.

    ``gather``: the flat indices of the agents' observation entries in the history (as for
    `ObservationLayout.advance_from_rows`). Use it only for a step up to `Referee.last_quiet_step` in which
    nothing touched or the touches were no event (`Referee.no_event`); it advances the history and the
    referee's too-close memory as their own calls would.
    """

    def __init__(self, layout: ObservationLayout, referee: Referee, history: FrameHistory, gather: np.ndarray):
        self._layout, self._referee, self._history, self._gather = layout, referee, history, gather
        n = layout.config.n_drones
        self._shapes = (len(gather), (n, 3))
        self._flags = np.array([referee.too_close_applies, layout.rotates])
        self._rewards = np.empty(n)

    def __call__(self, rows: np.ndarray, target: np.ndarray):
        """From the Simulator's state rows (n, 13) and the target (3,): the observation entries (a fresh float32
        array), the positions (a fresh (n, 3) array) and the rewards (n,) (a buffer the next call overwrites)."""
        entries, positions = np.empty(self._shapes[0], dtype=np.float32), np.empty(self._shapes[1])
        referee = self._referee
        _quiet_step(self._layout.tables, self._flags, rows, target, self._history.frames, self._gather, entries,
                    positions, referee.step_rewards, referee.active, referee.apart, referee.too_close_rule,
                    self._rewards)
        return entries, positions, self._rewards


@numba.njit(cache=True)
def _quiet_step(tables, flags, rows, target, frames, gather, entries, positions, step_rewards, active, apart, rule,
                rewards):
    _advance_and_gather(tables[0], tables[1], rows, target, flags[1], frames, gather, entries)
    for i in range(rows.shape[0]):
        for a in range(3):
            positions[i, a] = rows[i, POS + a]
    rewards[:] = step_rewards
    if flags[0]:
        _charge_too_close(positions, active, apart, rule, rewards)
