"""The project's YAML files are read strictly: a small alias bomb, duplicate keys, an empty file and malformed or
non-UTF-8 text each give one ValueError naming the file, quickly, through every reader of such files."""
import time

import pytest

from pb_pursuit.common.yaml_files import read_yaml
from pb_pursuit.core.calibration import read_calibration
from pb_pursuit.perturb.latency import Latency
from pb_pursuit.perturb.randomization import Randomization

BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + k)}: &{chr(98 + k)} [*{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, "
    f"*{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}, *{chr(97 + k)}]\n" for k in range(8))


@pytest.mark.parametrize("text, match", [
    (BOMB, r"line 2: aliases \(\*name\) are not accepted"),
    ("mass: {rel: 0.1}\nmass: {rel: 0.3}\n", "line 2: duplicate key 'mass'"),
    ("", "is empty"),
    ("mass: {rel: [0.1\n", "line 2"),
    (b"\xff\xfemass: 1", "is not UTF-8 text"),
])
def test_bad_yaml_is_one_line_naming_the_file(tmp_path, text, match):
    path = tmp_path / "spec.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    for read in (lambda: read_yaml(path, "randomization"), lambda: Randomization.from_spec(path),
                 lambda: Latency.from_spec(path), lambda: read_calibration(path)):
        start = time.perf_counter()
        with pytest.raises(ValueError, match=match) as caught:
            read()
        assert str(path) in str(caught.value) and len(str(caught.value)) < 300
        assert time.perf_counter() - start < 1.0


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_bytes("\ufeffmass: {rel: 0.1}\n".encode())
    assert read_yaml(path, "randomization") == {"mass": {"rel": 0.1}}
    assert Randomization.from_spec(path).names == ("mass",)
