"""Where the episodes run: in this process, on a local process pool (a worker per process, each keeping its
game between episodes), or on Ray (an actor per worker, episodes sent in batches so that Ray's per-task
overhead stays small). Every backend returns the same rows for the same seeds."""
from __future__ import annotations

import concurrent.futures
import os

from pb_pursuit.common.processes import worker_context
from pb_pursuit.eval.episodes import EpisodeWorker, EvalJob

BATCH = 5  # episodes per task: small enough to balance the workers and move the progress bar
IN_FLIGHT = 2  # Ray calls queued on each actor, so that it never idles for the round trip to the driver

_worker: EpisodeWorker | None = None  # the pool process's own worker


def batches(seeds: list[int], size: int = BATCH) -> list[list[int]]:
    return [seeds[k:k + size] for k in range(0, len(seeds), size)]


def run_here(worker: EpisodeWorker, seeds: list[int], progress=None) -> list[dict]:
    """The episodes in this process, on ``worker`` (closed afterwards)."""
    try:
        rows = []
        for seed in seeds:
            rows.append(worker.run(seed))
            if progress:
                progress(1)
        return rows
    finally:
        worker.close()


def _start_pool_worker(job: EvalJob) -> None:
    global _worker
    _worker = EpisodeWorker(job)


def _run_pool_batch(seeds: list[int]) -> list[dict]:
    assert _worker is not None, "the pool's initializer builds the worker"
    return _worker.run_many(seeds)


def run_pool(job: EvalJob, seeds: list[int], workers: int, progress=None) -> list[dict]:
    """``workers`` processes (forkserver where available), each building the game once."""
    context = worker_context(EpisodeWorker.__module__)  # the server imports the game once; workers fork warm
    rows = []
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context, initializer=_start_pool_worker,
                                                initargs=(job,)) as pool:
        pending = {pool.submit(_run_pool_batch, batch): len(batch) for batch in batches(seeds)}
        try:
            for done in concurrent.futures.as_completed(pending):
                rows.extend(done.result())
                if progress:
                    progress(pending[done])
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)  # a failed batch stops the rest, not after them
            raise
    return rows


def run_ray(job: EvalJob, seeds: list[int], workers: int, address: str | None = None, progress=None) -> list[dict]:
    """``workers`` Ray actors on the cluster at ``address`` (else $RAY_ADDRESS, else a local Ray started for
    this call and stopped after it)."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("the Ray backend needs Ray: pip install 'pb_pursuit[ray]'") from None
    address = address or os.environ.get("RAY_ADDRESS") or None
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    actors = []
    try:
        actor = ray.remote(num_cpus=1)(EpisodeWorker)
        queue, rows, running = batches(seeds), [], {}
        actors = [actor.remote(job) for _ in range(min(workers, len(queue)))]

        def submit(handle) -> None:
            if queue:
                batch = queue.pop(0)
                running[handle.run_many.remote(batch)] = (handle, len(batch))

        for _ in range(IN_FLIGHT):  # an actor runs its calls in order: the next batch waits there, not here
            for handle in actors:
                submit(handle)
        while running:
            [done], _ = ray.wait(list(running), num_returns=1)
            handle, size = running.pop(done)
            rows.extend(ray.get(done))
            if progress:
                progress(size)
            submit(handle)
        return rows
    finally:
        for handle in actors:  # on a cluster that outlives this call, a failed batch leaves none of them working
            ray.kill(handle)
        if started:
            ray.shutdown()
