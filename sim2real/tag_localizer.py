"""`TagLocalizer`: where the target box is, from a camera image of its AprilTags (pupil-apriltags).

    localizer = TagLocalizer(tello_camera_matrix(), tag_size=0.16)
    centre = localizer.locate(gray, cam_to_world)     # (3,) world position of the box centre, or None
    best = localizer.fused()                          # the robust estimate over the frames so far

The box carries one tag36h11 tag on each side face (``urdf/target_box.urdf``: 16 cm black square, box 20 cm).
Each detected tag gives the tag's pose in the camera (OpenCV axes: x right, y down, z forward); the box centre
lies ``target_offset`` (half the box) behind the tag, along the tag's inward normal (the tag frame's +z: it
points away from the camera); ``cam_to_world`` (4 x 4) takes that to the world. With several tags in view the
centres are averaged. Distortion: with ``dist_coeffs`` the image is undistorted first (OpenCV). `fused` is the
median of the recent estimates after dropping those farther than ``outlier_m`` from the median.

`tello_camera_matrix` is the pinhole model of the Tello's camera: 960 x 720 px, 82.6 deg diagonal field of view,
square pixels, centred.
"""
from __future__ import annotations

import collections
import math
import time

import numpy as np

from pb_pursuit.common.apriltag_detector import detector
from pb_pursuit.common.checks import check_array, check_count, check_positive

TELLO_IMAGE = (960, 720)  # px, width x height
TELLO_DIAGONAL_FOV = math.radians(82.6)


def tello_camera_matrix(width: int = TELLO_IMAGE[0], height: int = TELLO_IMAGE[1],
                        diagonal_fov: float = TELLO_DIAGONAL_FOV) -> np.ndarray:
    """The 3 x 3 intrinsic matrix of a centred pinhole camera with square pixels and that diagonal field of view."""
    focal = math.hypot(width, height) / 2 / math.tan(diagonal_fov / 2)
    return np.array([[focal, 0.0, width / 2], [0.0, focal, height / 2], [0.0, 0.0, 1.0]])


def vertical_fov(camera_matrix, height: int) -> float:
    """The vertical field of view [rad] of an intrinsic matrix for an image ``height`` px high."""
    return 2 * math.atan(height / 2 / camera_matrix[1][1])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """cam_to_world (4 x 4, OpenCV camera axes) of a camera at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([right, down, forward])
    pose[:3, 3] = eye
    return pose


class TagLocalizer:
    """See the module docstring. ``history``: how many recent estimates `fused` uses."""

    def __init__(self, camera_matrix, tag_size: float, dist_coeffs=None, family: str = "tag36h11",
                 target_offset: float = 0.1, tag_ids=None, outlier_m: float = 0.1, history: int = 30):
        self.camera_matrix = check_array("camera_matrix", camera_matrix, (3, 3))
        self.tag_size = check_positive("tag_size [m]", tag_size)
        self.target_offset = float(target_offset)
        self.dist_coeffs = None if dist_coeffs is None else np.asarray(dist_coeffs, dtype=float).ravel()
        self.tag_ids = None if tag_ids is None else set(tag_ids)
        self.outlier_m = check_positive("outlier_m [m]", outlier_m)
        self.estimates = collections.deque(maxlen=check_count("history", history, minimum=1))
        self.detector = detector(family)
        self.last_detection_s = float("nan")

    def locate(self, gray, cam_to_world) -> np.ndarray | None:
        """The box centre in the world from one image (uint8, H x W), or None when no tag is seen."""
        image = np.ascontiguousarray(gray, dtype=np.uint8)
        if image.ndim != 2:
            raise ValueError(f"locate needs a grayscale image (H, W) of uint8, got shape {np.shape(gray)}")
        pose = check_array("cam_to_world", cam_to_world, (4, 4))
        if self.dist_coeffs is not None:
            import cv2

            image = cv2.undistort(image, self.camera_matrix, self.dist_coeffs)
        k = self.camera_matrix
        started = time.perf_counter()
        detections = self.detector.detect(image, estimate_tag_pose=True, tag_size=self.tag_size,
                                          camera_params=(k[0, 0], k[1, 1], k[0, 2], k[1, 2]))
        self.last_detection_s = time.perf_counter() - started
        centres = []
        for detection in detections:
            if self.tag_ids is not None and detection.tag_id not in self.tag_ids:
                continue
            rotation, translation = np.asarray(detection.pose_R), np.asarray(detection.pose_t).ravel()
            in_camera = translation + rotation @ np.array([0.0, 0.0, self.target_offset])
            centres.append(pose[:3, :3] @ in_camera + pose[:3, 3])
        if not centres:
            return None
        centre = np.mean(centres, axis=0)
        self.estimates.append(centre)
        return centre

    def fused(self) -> np.ndarray | None:
        """The median of the recent estimates within ``outlier_m`` of their median, or None before any."""
        if not self.estimates:
            return None
        points = np.array(self.estimates)
        median = np.median(points, axis=0)
        kept = points[np.linalg.norm(points - median, axis=1) <= self.outlier_m]
        return np.median(kept, axis=0) if len(kept) else median
