"""`TelloVideo`: the Tello's camera stream (after ``streamon``: raw H.264 in UDP datagrams of up to 1460 bytes
to the client's port 11111), decoded with PyAV into the latest frame.

    video = TelloVideo(port=11111)          # start it, then send "streamon" on the link
    frame = video.wait_frame(timeout=5.0)   # (720, 960, 3) uint8 BGR, or None
    gray = video.latest_gray()              # for `pb_pursuit.sim2real.TagLocalizer.locate`

The datagrams are concatenated into an Annex B byte stream and parsed as it comes: a lost datagram costs the
frames up to the next key frame, never the stream. Decode errors are counted (``decode_errors``) and skipped.
The decoder lives and dies in the receiving thread, on that thread alone (no FFmpeg worker threads: one core
decodes the Tello's 960 x 720 at 30 frames/s with time to spare). A process once aborted while another thread
freed the slice-threaded decoder the receiving thread had used; the cause inside FFmpeg was not found, so
nothing is shared across threads.
"""
from __future__ import annotations

import socket
import threading
import time

import numpy as np

from pb_pursuit.common.checks import check_count


class TelloVideo:
    """The stream on ``host``:``port`` (module docstring); `close` stops it."""

    def __init__(self, port: int = 11111, host: str = ""):
        import av  # noqa: F401  (missing PyAV fails here, not in the thread)

        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.socket.bind((host, check_count("port", port, 0, 65535)))
        self.socket.settimeout(0.2)
        self.port = self.socket.getsockname()[1]
        self.frames = 0
        self.decode_errors = 0
        self._latest: np.ndarray | None = None
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)
        self._running = True
        self._thread = threading.Thread(target=self._receive, name=f"tello-video-{self.port}", daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        import av

        codec = av.CodecContext.create("h264", "r")  # a local: freed when this thread returns
        codec.thread_count = 1
        while self._running:
            try:
                data = self.socket.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                for packet in codec.parse(data):
                    for frame in codec.decode(packet):
                        image = frame.to_ndarray(format="bgr24")
                        with self._arrived:
                            self._latest = image
                            self.frames += 1
                            self._arrived.notify_all()
            except av.error.FFmpegError:
                self.decode_errors += 1

    def latest(self) -> np.ndarray | None:
        """The newest decoded frame (H, W, 3) uint8 BGR, or None before the first."""
        with self._lock:
            return None if self._latest is None else self._latest.copy()

    def latest_gray(self) -> np.ndarray | None:
        frame = self.latest()
        return None if frame is None else (frame @ np.array([0.114, 0.587, 0.299])).astype(np.uint8)

    def wait_frame(self, timeout: float = 5.0) -> np.ndarray | None:
        """The next frame decoded from now on, or None after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        with self._arrived:
            seen = self.frames
            while self.frames == seen:
                left = deadline - time.monotonic()
                if left <= 0 or not self._arrived.wait(left):
                    return None
            return self._latest.copy() if self._latest is not None else None

    def close(self) -> None:
        """Stops the receiving thread (it sees the flag within the socket's 0.2 s timeout) and waits for it to
        free its decoder, then closes the socket."""
        self._running = False
        self._thread.join()
        self.socket.close()

    def __enter__(self) -> TelloVideo:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
