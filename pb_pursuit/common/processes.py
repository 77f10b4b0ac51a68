"""Worker processes that start warm: one forkserver for the whole program, which imports once the modules its
workers need, so that each worker forks with them loaded instead of importing them again (a worker of SB3's
SubprocVecEnv imports torch, which alone takes seconds).

Every part that starts workers asks for its context here, naming the modules its workers run. The forkserver
imports what had been named when it starts (at the first worker); modules named after that are imported by
each worker itself, which is only slower.
"""
from __future__ import annotations

import multiprocessing

_PRELOAD = {"__main__"}  # multiprocessing's own default: the main script, imported as the workers will


def worker_context(*preload: str, start_method: str | None = None):
    """The multiprocessing context for worker processes: ``start_method``, else forkserver where the platform
    has one (else spawn), with the modules ``preload`` added to those the forkserver imports when it starts."""
    if start_method is None:
        start_method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(start_method)
    if start_method == "forkserver":
        _PRELOAD.update(preload)
        context.set_forkserver_preload(sorted(_PRELOAD))
    return context
