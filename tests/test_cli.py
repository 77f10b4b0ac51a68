"""The command line: the demo's table, PNG and JSON; the benchmark's figures (not timed)."""
import json
from pathlib import Path

import pytest

from pb_pursuit.cli import main

FLOOR = Path(__file__).resolve().parents[2] / "shared/bench/pybullet_floor.py"


def test_demo_writes_plot_and_table(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--json", str(tmp_path / "demo.json")]) == 0
    png = (tmp_path / "trajectories.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000
    result = json.loads((tmp_path / "demo.json").read_text())
    assert [row["drone"] for row in result["drones"]] == ["runner", "chaser_0", "chaser_1"]
    for row in result["drones"]:
        assert 0.95 < row["vmax [m/s]"] < 1.1  # the onboard controller holds vmax = 1 m/s
        assert row["path [m]"] > 2.0
    out = capsys.readouterr().out
    assert "runner" in out and "contacts: none" in out


@pytest.mark.skipif(not FLOOR.is_file(), reason="needs ../shared/bench/pybullet_floor.py")
def test_bench_reports_floor_simulator_and_their_ratio(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--steps", "200", "--repeats", "1", "--floor", str(FLOOR), "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["floor_ctrl_steps_per_s"] > 0 and result["simulator_ctrl_steps_per_s"] > 0
    ratio = result["simulator_ctrl_steps_per_s"] / result["floor_ctrl_steps_per_s"]
    assert result["simulator_vs_floor"] == pytest.approx(ratio, abs=2e-3)
    assert result["env_steps_per_s"] > 0
    assert result["env_vs_simulator"] == pytest.approx(result["env_steps_per_s"] / result["simulator_ctrl_steps_per_s"],
                                                       abs=2e-3)


def test_bench_with_a_missing_floor_script_names_it(tmp_path, capsys):
    missing = tmp_path / "nope.py"
    assert main(["bench", "--floor", str(missing), "--repeats", "1"]) == 2
    assert "nope.py does not exist" in capsys.readouterr().out.replace("\n", "")
