"""Flight logs however wrong: a byte-order mark is fine; non-UTF-8 bytes, a 200 kB field and random mutations
of a good log give one ValueError naming the file, never another exception."""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pb_pursuit.sysid.flight_log import make_log, read_log, write_log


def good_log(tmp_path):
    n = 20
    t = np.arange(n) * 0.02
    flight = make_log(t, rc=np.zeros((n, 4), int), cmd=np.zeros((n, 4)), pos=np.tile([0.0, 0.0, 1.0], (n, 1)),
                      quat=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    return write_log(tmp_path / "good.csv", flight)


def test_a_byte_order_mark_is_read(tmp_path):
    path = good_log(tmp_path)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert len(read_log(bom).t) == len(read_log(path).t) == 20


def test_non_utf8_bytes_and_a_huge_field_are_named(tmp_path):
    path = good_log(tmp_path)
    latin = tmp_path / "latin.csv"
    latin.write_bytes(path.read_bytes().replace(b"\n", b"\xe9\n", 3))
    try:
        read_log(latin)
        raise AssertionError("accepted")
    except ValueError as exc:
        assert "latin.csv is not UTF-8" in str(exc)
    huge = tmp_path / "huge.csv"
    lines = path.read_text().splitlines()
    lines[3] = lines[3].replace(",", "," + "9" * 200_000, 1)
    huge.write_text("\n".join(lines) + "\n")
    try:
        read_log(huge)
        raise AssertionError("accepted")
    except ValueError as exc:
        assert "huge.csv" in str(exc) and len(str(exc)) < 300  # named, and the message stays short


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_logs_raise_only_a_value_error_naming_the_file(bounded_memory, mutate_bytes, tmp_path, data):
    path = tmp_path / "mutated.csv"
    path.write_bytes(mutate_bytes(data, good_log(tmp_path).read_bytes(), edits=8, span=40))
    try:
        flight = read_log(path)
    except ValueError as exc:
        assert "mutated.csv" in str(exc) and len(str(exc)) < 600
    else:  # a mutation that left a readable log: what was read is finite numbers, as validate promises
        for values in (flight.t, flight.cmd, flight.pos, flight.quat):
            assert np.all(np.isfinite(values))
