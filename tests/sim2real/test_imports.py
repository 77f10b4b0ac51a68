"""A flight laptop flies a policy over motion capture without PyBullet: only the twin imports the simulator."""
import subprocess
import sys


def test_the_flight_stack_imports_without_pybullet():
    code = ("import sys\n"
            "import pb_pursuit.sim2real.flight_day, pb_pursuit.sim2real.tello_link, pb_pursuit.sim2real.mocap\n"
            "import pb_pursuit.sim2real.tag_localizer, pb_pursuit.policies\n"
            "print(sorted(m for m in ('pybullet', 'pettingzoo', 'torch') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    twin = subprocess.run([sys.executable, "-c", "import sys, pb_pursuit.sim2real.twin as t; "
                           "t.TelloTwin(1).close(); print('pybullet' in sys.modules)"],
                          capture_output=True, text=True, check=True).stdout
    assert twin.strip().endswith("True")
