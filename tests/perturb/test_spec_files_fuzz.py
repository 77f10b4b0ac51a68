"""Spec, calibration, recipe and flight-day files however damaged: a mutation fuzz of each kind of file the
project reads (a valid file, then a value replaced by a hostile token, a line deleted or repeated, the text cut
short, a byte flipped, a byte-order mark) shows that every reader either returns a checked object or raises one
ValueError naming the file, in bounded time and memory, with a bounded message (hypothesis, derandomized)."""
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pb_pursuit.core.params import TelloParams
from pb_pursuit.perturb.latency import PRESETS as LATENCY_PRESETS
from pb_pursuit.perturb.latency import Latency
from pb_pursuit.perturb.randomization import PRESETS as RANDOMIZATION_PRESETS
from pb_pursuit.perturb.randomization import Randomization
from pb_pursuit.sim2real.flight_day import load_flight_day
from pb_pursuit.sysid import calibrate, fly_commands, write_calibration
from pb_pursuit.training.recipe import load_recipe

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
HOSTILE = ["nan", ".inf", "-.inf", "-1", "0", "1e999", "-1e-300", "true", "''", "[", "]", "{", "&a x", "*a",
           "~", "[1, 2, 3]", "{a: 1}", "x" * 200_000, "0x10", "100000000000000000000000000000", "!!python/tuple []",
           "!!binary AAAA", "\t", "'", '"', "a: b: c", "- - -", "? x", "2026-12-15", "on", "no", "\x00"]


def calibration_text(tmp_path_factory) -> str:
    t = np.arange(0, 6, 1 / 48)
    commands = np.zeros((len(t), 4))
    commands[:, 0] = 0.5 * np.sign(np.sin(2 * t))
    path = tmp_path_factory.mktemp("calibration") / "tello.yaml"
    write_calibration(calibrate(fly_commands(TelloParams.from_urdf(), t, commands)), path)
    return path.read_text()


def read_calibration_twice(path):  # the two ways a calibration reaches the simulator
    Latency.from_spec({"preset": "tello", "calibration": str(path)})
    return TelloParams.from_calibration(path)


READERS = {"randomization": Randomization.from_spec, "latency": Latency.from_spec,
           "calibration": read_calibration_twice, "recipe": load_recipe, "flight-day": load_flight_day}


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    return {"randomization": yaml.safe_dump(RANDOMIZATION_PRESETS["tello"]),
            "latency": yaml.safe_dump(dict(LATENCY_PRESETS["tello"])),
            "calibration": calibration_text(tmp_path_factory),
            "recipe": (ROOT / "training" / "recipes" / "quick.yaml").read_text(),
            "flight-day": (ROOT / "sim2real" / "configs" / "flightday.yaml").read_text()}


def mutate(text: str, data) -> bytes:
    lines = text.splitlines(keepends=True)
    k = data.draw(st.integers(0, len(lines) - 1), label="line")
    kind = data.draw(st.sampled_from(["value", "value", "value", "delete", "repeat", "cut", "flip", "bom"]),
                     label="mutation")
    if kind == "value":
        key, colon, _ = lines[k].partition(":")
        token = data.draw(st.sampled_from(HOSTILE), label="token")
        lines[k] = f"{key}: {token}\n" if colon else f"{token}\n"
    elif kind == "delete":
        del lines[k]
    elif kind == "repeat":
        lines.insert(k, lines[k])
    raw = "".join(lines).encode()
    if kind == "cut":
        raw = raw[:data.draw(st.integers(0, len(raw)), label="cut at")]
    elif kind == "flip" and raw:
        at = data.draw(st.integers(0, len(raw) - 1), label="byte")
        raw = raw[:at] + bytes([raw[at] ^ data.draw(st.integers(1, 255), label="xor")]) + raw[at + 1:]
    elif kind == "bom":
        raw = "\ufeff".encode() + raw
    return raw


@pytest.mark.parametrize("kind", sorted(READERS))
def test_a_damaged_file_is_read_or_refused_naming_it(bounded_memory, tmp_path_factory, originals, kind):
    folder = tmp_path_factory.mktemp(kind)
    READERS[kind](_write(folder / "original.yaml", originals[kind].encode()))  # the undamaged file is read

    @settings(max_examples=80, deadline=2000, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(data=st.data())
    def damaged(data):
        path = _write(folder / "damaged.yaml", mutate(originals[kind], data))
        try:
            READERS[kind](path)
        except ValueError as exc:
            message = str(exc)
            assert str(path) in message and len(message) < 1000, message[:2000]

    damaged()


def _write(path, raw: bytes):
    path.write_bytes(raw)
    return path
