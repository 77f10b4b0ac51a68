"""A quiet control step judged and observed in one compiled call: the game env's hot path.

Most steps of an episode are quiet: nothing touches (or only chasers that crashed earlier, lying where they
fell) and it is not the last step. The rules then come down to the step penalties and the too-close charges
(`Referee`), the observations to one more frame of history gathered into the agents' observation entries
(`ObservationLayout.advance_from_rows`), and the infos need a copy of the positions. Right after the physics
step every separate call starts from cold caches and pays its own dispatch, so these three are one call
(`pb_pursuit.game.kernels.quiet_step`), made of the same compiled functions, and so giving the same numbers.
"""
from __future__ import annotations

import numpy as np

from pb_pursuit.game.observations import FrameHistory, ObservationLayout
from pb_pursuit.game.referee import Referee


class QuietStep:
    """What one env's quiet steps need besides the rows and the target: its layout's, referee's and history's
    arrays, and the outputs' sizes.

    A quiet step is ``quiet_step(rows, target, entries, points, *held)``, with the Simulator's state rows
    (n, 13), the target (3,) and two fresh outputs: ``entries`` (float32, ``entries_size``) gets the agents'
    observation entries, at the flat indices ``gather`` of the history (as `ObservationLayout.advance_from_rows`
    gathers them), ``points`` (``points_shape``: (n + 1, 3)) the drones' positions and then a copy of the target,
    and ``rewards`` (n,) the step's rewards (overwritten by the next step). The env makes that call itself: a
    method around it would cost more than it does, and so would more arguments (each costs about what the
    arithmetic does), which is why the constant tables travel packed in one array (``held[0]``: whether the
    too-close rule applies, whether frames rotate, the layout's tables, ``gather``). Use it only for a step up
    to `Referee.last_quiet_step` in which nothing touched or the touches were no event (`Referee.no_event`); it
    advances the history and the referee's too-close memory as their own calls would.
    """

    def __init__(self, layout: ObservationLayout, referee: Referee, history: FrameHistory, gather: np.ndarray):
        n = layout.config.n_drones
        self.entries_size, self.points_shape = len(gather), (n + 1, 3)
        self.rewards = np.empty(n)
        constants = np.concatenate([[referee.too_close_applies, layout.rotates], layout.tables.ravel(), gather])
        # the same objects for the env's lifetime, changed only in place
        self.held = (constants.astype(np.int64), history.frames, referee.ledger, referee.memory, self.rewards)
