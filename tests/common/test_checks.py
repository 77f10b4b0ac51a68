"""One home for argument checks: a bool is not a count, a string is not a switch, and the public constructors
that take counts and switches refuse them the same way, naming the argument."""
import numpy as np
import pytest

from pb_pursuit import Simulator, pursuit_evasion_v0
from pb_pursuit.common.checks import check_array, check_choice, check_count, check_positive, check_switch
from pb_pursuit.core.camera import Camera


@pytest.mark.parametrize("value", [True, False, np.bool_(True), 2.0, "2", None, -1])
def test_a_count_is_an_integer_and_never_a_bool(value):
    with pytest.raises(ValueError, match=r"^n must be an integer >= 0, got"):
        check_count("n", value)


def test_counts_keep_their_range_and_come_back_as_int():
    assert check_count("n", np.int64(3), minimum=1, maximum=3) == 3 and type(check_count("n", np.int32(2))) is int
    with pytest.raises(ValueError, match=r"in \[1, 3\], got 4"):
        check_count("n", 4, minimum=1, maximum=3)


@pytest.mark.parametrize("value", ["no", "false", 0, 1, None])
def test_a_switch_is_true_or_false_only(value):
    with pytest.raises(ValueError, match="velocities must be True or False"):
        check_switch("velocities", value)
    assert check_switch("velocities", np.bool_(False)) is False


@pytest.mark.parametrize("value", [True, 0.0, -1.0, float("inf"), float("nan"), "1"])
def test_a_positive_number_is_finite_above_zero_and_not_a_bool(value):
    with pytest.raises(ValueError, match="vmax must be a finite number > 0"):
        check_positive("vmax", value)


def test_choices_and_arrays():
    assert check_choice("frame", "yaw", ("world", "yaw")) == "yaw"
    with pytest.raises(ValueError, match=r"action_dim must be one of \[3, 4\], got True"):
        check_choice("action_dim", True, (3, 4))
    assert check_array("x", [1, 2], (2,)).dtype == float
    for bad, match in (([1, np.inf], "finite"), ([1, 2, 3], "shape"), ("ab", "numeric")):
        with pytest.raises(ValueError, match=match):
            check_array("x", bad, (2,))


@pytest.mark.parametrize("setting, match", [
    ({"n_chasers": True}, "n_chasers must be an integer"),
    ({"max_steps": True}, "max_steps must be an integer"),
    ({"history": True}, "history must be an integer"),
    ({"velocities": "no"}, "velocities must be True or False"),
    ({"vmax": True}, "vmax must be a finite number"),
    ({"ctrl_hz": 0}, r"ctrl_hz \[Hz\] must be an integer >= 1"),
])
def test_the_game_refuses_bools_as_counts_and_strings_as_switches(setting, match):
    with pytest.raises(ValueError, match=match):
        pursuit_evasion_v0.parallel_env(**setting)


def test_the_simulator_and_camera_refuse_a_bool_count():
    with pytest.raises(ValueError, match="n_drones must be an integer >= 1"):
        Simulator(True)
    with pytest.raises(ValueError, match=r"Camera.width \[px\] must be an integer in \[1, 4096\]"):
        Camera(eye=(0, 0, 1), target=(1, 0, 1), width=True)
