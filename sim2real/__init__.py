"""Sim2Real, installed as ``pb_pursuit.sim2real``: the same policies fly the simulator and Tello EDU drones.

    from pb_pursuit.sim2real import TelloLink, MocapAdapter, TagLocalizer, TelloTwin

Modules: `protocol` (the SDK 2.0 text: sticks, state string), `tello_link` (one drone over UDP, with its
watchdog and keepalive), `mocap` (motion capture in the gym's frame), `tag_localizer` (the target box from its
AprilTags), `video` (the camera's H.264 stream, decoded with PyAV), `flight_day` (episodes on real drones,
safe whatever happens; `pb-pursuit fly`) and `twin` (simulated Tellos speaking SDK 2.0 on loopback;
`pb-pursuit twin`, `pb-pursuit fly --twin`). Only the twin's constructor imports the simulator (PyBullet);
nothing but the command line (lazily) imports this package.
"""
from pb_pursuit.sim2real.mocap import MocapAdapter, Pose
from pb_pursuit.sim2real.tag_localizer import TagLocalizer, tello_camera_matrix
from pb_pursuit.sim2real.tello_link import TelloError, TelloLink
from pb_pursuit.sim2real.twin import TelloTwin
from pb_pursuit.sim2real.video import TelloVideo

__all__ = ["MocapAdapter", "Pose", "TagLocalizer", "TelloError", "TelloLink", "TelloTwin", "TelloVideo",
           "tello_camera_matrix"]
