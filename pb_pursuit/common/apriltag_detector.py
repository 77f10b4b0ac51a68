"""pupil-apriltags' `Detector`, freed in the order the AprilTag C library needs.

pupil-apriltags (1.0.4) frees a Detector's tag families before the detector itself, and the detector's teardown
then reads the families it holds (pupil-labs/apriltags pull request 65, open): a use after free, which now and
then aborts the whole process when a Detector is collected (with glibc's ``MALLOC_PERTURB_`` set, every time).
`detector` gives a Detector that frees the detector first, then its families, as the library's own examples do.
It detects on one thread: the AprilTag C library's worker pool races (AprilRobotics/apriltag issues 184 and
387, open), and a Detector with ``nthreads=2`` kills its process with SIGSEGV now and then on its very first
detection (docs/sim2real.md says how often here). On a flight laptop that would be the flight loop.
Everything in the project that detects tags builds its Detector here.
"""
from __future__ import annotations

import functools


def detector(families: str = "tag36h11"):
    """A pupil-apriltags Detector of ``families`` on one thread (the same `detect`) that is freed safely."""
    return _ordered_detector_class()(families=families, nthreads=1)


@functools.cache
def _ordered_detector_class() -> type:
    from pupil_apriltags import Detector

    class OrderedDetector(Detector):
        def __del__(self):
            pointer = getattr(self, "tag_detector_ptr", None)  # absent when the constructor failed early
            if pointer is None:
                return
            self.tag_detector_ptr = None
            for name, freed in [("apriltag_detector", pointer)] + list(self.tag_families.items()):
                destroy = getattr(self.libc, f"{name}_destroy")  # the detector first, then tag36h11_destroy, ...
                destroy.restype = None
                destroy(freed)

    return OrderedDetector
