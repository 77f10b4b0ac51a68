"""The SDK 2.0 text protocol: velocities to sticks (axes, scale, clamp, refusal of NaN) and the state string."""
import math

import pytest

from pb_pursuit.sim2real import protocol


def test_sticks_follow_the_sdk_axes_and_the_half_stick_default():
    # forward 1 m/s is half stick forward (b); left 1 m/s is half stick LEFT, i.e. a = -50
    assert protocol.sticks(1.0, 0.0, 0.0, 0.0) == (0, 50, 0, 0)
    assert protocol.sticks(0.0, 1.0, 0.0, 0.0) == (-50, 0, 0, 0)
    assert protocol.sticks(0.0, 0.0, -0.5, 0.0) == (0, 0, -25, 0)
    # counter-clockwise yaw rate (FLU, positive) is the yaw stick to the left (d < 0)
    assert protocol.sticks(0.0, 0.0, 0.0, 0.875) == (0, 0, 0, -50)
    assert protocol.sticks(9.0, -9.0, 0.013, 0.0) == (100, 100, 1, 0)  # clamped, rounded
    assert protocol.rc_command(-50, 50, 0, 7) == b"rc -50 50 0 7"


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, "1", None, True])
def test_a_broken_number_is_refused(bad):
    with pytest.raises(ValueError, match="finite"):
        protocol.sticks(bad, 0.0, 0.0, 0.0)


def test_sticks_and_back():
    for command in [(0.3, -0.2, 0.1, 0.5), (-1.0, 1.0, -1.0, -1.0)]:
        back = protocol.velocities_from_sticks(*protocol.sticks(*command))
        assert back == pytest.approx(command, abs=0.02)
    assert protocol.parse_rc("rc 10 -20 30 -400") == (10, -20, 30, -100)
    assert protocol.parse_rc("rc 1 2 3") is None and protocol.parse_rc("rc a b c d") is None


REAL = ("mid:-1;x:-100;y:-100;z:-100;mpry:-1,-1,-1;pitch:0;roll:0;yaw:-3;vgx:0;vgy:0;vgz:1;templ:58;temph:60;"
        "tof:71;h:50;bat:82;baro:-57.14;time:14;agx:17.00;agy:-4.00;agz:-956.00;\r\n")


def test_a_real_state_string_parses_with_its_types():
    fields, errors = protocol.parse_state(REAL)
    assert errors == 0
    assert fields["yaw"] == -3 and fields["bat"] == 82 and fields["h"] == 50 and fields["mid"] == -1
    assert fields["baro"] == pytest.approx(-57.14) and fields["agz"] == pytest.approx(-956.0)
    assert fields["mpry"] == (-1.0, -1.0, -1.0)
    assert set(protocol.STATE_FIELDS) <= set(fields)


@pytest.mark.parametrize("garbage, errors", [("pitch:x;roll:2;", 1), ("\x00\xff;;", 1), ("ok", 1),
                                             ("h:nan;bat:5;", 1), ("a" * 5000, 1), ("", 0)])
def test_garbage_is_counted_never_raised(garbage, errors):
    fields, counted = protocol.parse_state(garbage)
    assert counted == errors
    assert all(isinstance(v, (int, float, tuple)) for v in fields.values())


def test_format_state_is_what_parse_state_reads():
    text = protocol.format_state(pitch=2, roll=-1, yaw=90, vgx=5, vgy=0, vgz=-1, h=80, bat=77, tof=90, baro=101.5,
                                 time_s=12).decode()
    fields, errors = protocol.parse_state(text)
    assert errors == 0 and fields["yaw"] == 90 and fields["vgx"] == 5 and fields["h"] == 80 and fields["bat"] == 77
