"""The Tello's video path: frames rendered through the Tello-like camera, encoded to H.264 with PyAV, sent in
1460-byte datagrams to a loopback port, decoded by TelloVideo, and the box found from the decoded frame."""
import socket
import threading
import time

import numpy as np
import pytest

from pb_pursuit import Simulator
from pb_pursuit.core.camera import Camera
from pb_pursuit.sim2real.tag_localizer import TagLocalizer, look_at, tello_camera_matrix, vertical_fov
from pb_pursuit.sim2real.video import TelloVideo

av = pytest.importorskip("av")
TARGET = np.array([1.5, 0.3, 0.1])


def h264_stream(frames_bgr) -> bytes:
    encoder = av.CodecContext.create("libx264", "w")
    encoder.width, encoder.height, encoder.pix_fmt = 960, 720, "yuv420p"
    encoder.options = {"preset": "ultrafast", "tune": "zerolatency", "crf": "18"}
    encoder.framerate = 30
    stream = b""
    for image in frames_bgr:
        frame = av.VideoFrame.from_ndarray(image, format="bgr24")
        stream += b"".join(bytes(p) for p in encoder.encode(frame))
    return stream + b"".join(bytes(p) for p in encoder.encode(None))


def test_an_h264_stream_over_udp_is_decoded_and_the_box_found():
    K = tello_camera_matrix()
    eye = TARGET + np.array([-1.5, 0.2, 0.6])
    with Simulator(n_drones=1) as sim:
        sim.reset([[-1.5, -1.5, 1.0]], target=TARGET)
        rgb = sim.render(Camera(eye=tuple(eye), target=tuple(TARGET), fov=vertical_fov(K, 720), width=960,
                                height=720))
    stream = h264_stream([rgb[:, :, ::-1].copy()] * 5)
    with TelloVideo(port=0, host="127.0.0.1") as video, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        def send():
            time.sleep(0.2)  # lets the main thread enter wait_frame first, so it returns the first frame decoded
            for start in range(0, len(stream), 1460):  # the Tello's datagram size
                sender.sendto(stream[start:start + 1460], ("127.0.0.1", video.port))

        sending = threading.Thread(target=send)
        sending.start()
        frame = video.wait_frame(timeout=5.0)
        sending.join()
        assert frame is not None and frame.shape == (720, 960, 3)
        assert np.abs(frame.astype(int) - rgb[:, :, ::-1]).mean() < 6  # what was sent, up to compression
        centre = TagLocalizer(K, tag_size=0.16).locate(video.latest_gray(), look_at(eye, TARGET))
        assert centre is not None and np.linalg.norm(centre - TARGET) < 0.05


def test_garbage_datagrams_are_counted_not_fatal():
    with TelloVideo(port=0, host="127.0.0.1") as video:
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for k in range(20):
                sender.sendto(bytes([0, 0, 0, 1, 0x65]) + bytes(range(k, k + 200)), ("127.0.0.1", video.port))
        finally:
            sender.close()
        assert video.wait_frame(timeout=0.5) is None and video.latest() is None
    assert not video._thread.is_alive()  # close waited for the thread, which freed its decoder itself
