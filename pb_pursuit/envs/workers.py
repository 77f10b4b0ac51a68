"""The chaser VecEnv's worker protocol: an ArenaBatch in a worker process behind a pipe (`RemoteBatch`), or in
this process behind the same interface (`LocalBatch`). Messages are (command, payload) tuples; a worker
answers each with ("ok", result) or ("error", "Type: message") and survives a failed call."""
from __future__ import annotations

import signal

from pb_pursuit.envs.arena_batch import ArenaBatch


def serve(remote, parent_remote, batch_args):
    """A worker process's loop: build an ArenaBatch from ``batch_args``, answer "ready" (or "error" and stop),
    then run each (command, payload) received as ``batch.command(*payload)`` and answer ("ok", result) or
    ("error", message) until "close" or the pipe closes. Ctrl-C, which a terminal sends to the whole process
    group, is left to the parent: it closes its workers when it stops (a worker dying mid-step would break it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_remote.close()
    batch = None
    try:
        try:
            batch = ArenaBatch(*batch_args)
        except Exception as exc:
            remote.send(("error", f"{type(exc).__name__}: {exc}"))
            return
        remote.send(("ready", None))
        while True:
            command, payload = remote.recv()
            if command == "close":
                break
            try:
                remote.send(("ok", getattr(batch, command)(*payload)))
            except Exception as exc:  # report it to the parent and keep serving
                remote.send(("error", f"{type(exc).__name__}: {exc}"))
    except EOFError:
        pass
    finally:
        if batch is not None:
            batch.close()
        remote.close()


class RemoteBatch:
    """An ArenaBatch in a worker process, called through a pipe."""

    def __init__(self, context, batch_args):
        self.remote, worker_remote = context.Pipe()
        self.process = context.Process(target=serve, args=(worker_remote, self.remote, batch_args), daemon=True)
        self.process.start()
        worker_remote.close()
        try:
            self.receive()
        except BaseException:
            self.close()
            raise

    def send(self, command, *payload):
        self.remote.send((command, payload))

    def receive(self):
        status, value = self.remote.recv()
        if status == "error":
            raise RuntimeError(f"chaser VecEnv worker failed: {value}")
        return value

    def call(self, command, *payload):
        self.send(command, *payload)
        return self.receive()

    def close(self):
        if self.process.is_alive():
            try:
                self.remote.send(("close", ()))
            except (BrokenPipeError, OSError):
                pass
        self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.terminate()
        self.remote.close()


class LocalBatch:
    """An ArenaBatch in this process, behind the same call interface as `RemoteBatch`."""

    def __init__(self, batch_args):
        self.batch = ArenaBatch(*batch_args)
        self._result = None

    def send(self, command, *payload):
        self._result = getattr(self.batch, command)(*payload)

    def receive(self):
        result, self._result = self._result, None
        return result

    def call(self, command, *payload):
        return getattr(self.batch, command)(*payload)

    def close(self):
        self.batch.close()
