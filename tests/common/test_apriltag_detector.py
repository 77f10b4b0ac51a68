"""pupil-apriltags' Detector frees its tag families before the detector, whose teardown then reads them; with
glibc's MALLOC_PERTURB_ the freed memory is overwritten, so that use after free crashes at once instead of now
and then. The project's detector frees them in the right order."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pb_pursuit.common.apriltag_detector import detector

BUILD_AND_DROP = textwrap.dedent("""
    import numpy as np
    from {module} import {name} as make
    for _ in range(20):
        found = make({args}).detect(np.zeros((64, 64), np.uint8))  # built, used and dropped at once
    print("survived", len(found))
""")


def _run(module: str, name: str, args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MALLOC_PERTURB_="90")
    return subprocess.run([sys.executable, "-c", BUILD_AND_DROP.format(module=module, name=name, args=args)],
                          capture_output=True, text=True, timeout=120, env=env)


def test_detectors_are_freed_without_touching_freed_memory():
    done = _run("pb_pursuit.common.apriltag_detector", "detector", "'tag36h11'")
    assert done.returncode == 0 and done.stdout.strip() == "survived 0", done.stderr[-2000:]


def test_the_library_order_is_what_crashes_here():
    """The same loop with pupil-apriltags' own Detector dies of a signal, so the test above can fail."""
    done = _run("pupil_apriltags", "Detector", "families='tag36h11'")
    if done.returncode == 0:
        pytest.skip("pupil-apriltags' own Detector survives now: a release of it frees in order, and "
                    "pb_pursuit.common.apriltag_detector can go")
    assert done.returncode < 0, done.stderr[-2000:]  # killed by the signal, not a Python error


def test_it_is_the_libraries_detector_otherwise_on_one_thread():
    from pupil_apriltags import Detector

    made = detector("tag25h9")
    assert isinstance(made, Detector) and made.params == dict(made.params, families=["tag25h9"], nthreads=1)
    assert made.detect(np.zeros((32, 32), np.uint8)) == []
