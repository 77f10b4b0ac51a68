"""The real-flight report: the geometry of every flight-geometry start read back from its positions, the table
per angle and the heatmap's groups of 8, results files read strictly, and `pb-pursuit report` end to end on a
simulated evaluation of the flights' scenario."""
import json

import numpy as np
import pytest

from pb_pursuit.cli import main
from pb_pursuit.eval.flight_report import angle_table, geometry, heatmap_cells, read_episodes
from pb_pursuit.eval.results import start_positions
from pb_pursuit.game import FLIGHT_ANGLES, FLIGHT_POINTS, FlightGeometry, GameConfig


@pytest.mark.parametrize("angle", FLIGHT_ANGLES)
def test_the_angle_and_distance_of_every_flight_start_are_read_back(angle):
    rng = np.random.default_rng(1)
    for point, distance in enumerate(FLIGHT_POINTS):
        scenario = FlightGeometry(angle=angle, point=point)
        spawn = scenario.spawn(rng, GameConfig(n_chasers=2, arena=scenario.settings[0][1]))
        for chasers in (spawn.chasers, spawn.chasers[::-1]):  # the mirrored chaser gives the same
            found = geometry(start_positions(spawn.target, spawn.runner, chasers))
            assert found["angle"] == pytest.approx(angle, abs=0.05)
            assert found["distance"] == pytest.approx(distance, abs=1e-3)
            assert found["y"] >= 0 and found["x"] == pytest.approx(distance * np.cos(np.radians(angle)), abs=2e-3)


def rows(outcomes, angle=40.0):
    return [{"outcome": o, "angle": angle, "distance": 1.0 + 0.1 * k, "x": float(k), "y": 1.0}
            for k, o in enumerate(outcomes)]


def test_the_table_counts_each_angle_widest_first():
    table = angle_table(rows(["reached", "captured", "captured", "timeout"], 30.0) + rows(["reached"] * 3, 60.0))
    assert [r["angle [deg]"] for r in table] == [60.0, 30.0]
    wide, narrow = table
    assert (wide["success"], wide["total"], wide["success rate"]) == (3, 3, 1.0)
    assert (narrow["success"], narrow["capture"], narrow["other"], narrow["total"]) == (1, 2, 1, 4)
    low, high = narrow["95% interval"]
    assert low < 0.25 < high


def test_heatmap_cells_take_the_nearest_eight_at_a_time():
    cells = heatmap_cells(rows(["reached"] * 8 + ["captured"] * 8 + ["reached"]))
    assert [c["episodes"] for c in cells] == [8, 8, 1]
    assert [c["success_rate"] for c in cells] == [1.0, 0.0, 1.0]
    assert cells[0]["x"] == pytest.approx(3.5) and cells[1]["distance"] == pytest.approx(1.0 + 0.1 * 11.5)


def summary(*episodes):
    return {"per_episode": list(episodes)}


START = start_positions([-2.0, 0.8, 1.0], [0.45, 1.3, 1.0], [[1.5, 2.5, 1.0], [1.5, 0.1, 1.0]])


def test_flight_day_tables_are_read_line_by_line_without_the_aborted_flights(tmp_path):
    path = tmp_path / "results.jsonl"
    lines = [summary({"seed": 0, "outcome": "reached", "starts": START}),
             summary({"seed": 1, "outcome": "aborted", "starts": START}, {"seed": 2, "outcome": "captured",
                                                                          "starts": START})]
    path.write_text("".join(json.dumps(line) + "\n" for line in lines) + "\n")
    found = read_episodes([path])
    assert [r["seed"] for r in found] == [0, 2] and {r["source"] for r in found} == {str(path)}


@pytest.mark.parametrize("content, match", [
    (b"{not json", "not JSON"),
    (b"\xff\xfe{}", "not UTF-8"),
    (json.dumps({"counts": {}}).encode(), "no per_episode list"),
    (json.dumps(summary({"seed": 3, "outcome": "reached"})).encode(), "episode 3 has no usable start positions"),
    (json.dumps(summary({"seed": 4, "outcome": "reached", "starts": {**START, "runner": START["target"]}})).encode(),
     "target apart from the runner"),
    (b"[" * 100_000, "not JSON"),
])
def test_a_file_that_is_not_a_results_file_is_refused_naming_it(tmp_path, content, match):
    path = tmp_path / "eval.json"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=match) as caught:
        read_episodes([path])
    assert str(path) in str(caught.value) and len(str(caught.value)) < 400


def test_report_draws_the_table_and_heatmap_of_a_simulated_flight_day(tmp_path, capsys):
    result = tmp_path / "eval.json"
    assert main(["eval", "--runner", "apf", "--chasers", "pid", "--scenario", "flight-geometry", "--episodes", "6",
                 "--max-steps", "60", "--json", str(result)]) == 0
    capsys.readouterr()
    out, table = tmp_path / "report", tmp_path / "report.json"
    assert main(["report", str(result), "--out", str(out), "--json", str(table)]) == 0
    assert "runner success per chaser angle, 6 episodes" in " ".join(capsys.readouterr().out.split())
    report = json.loads(table.read_text())
    assert sum(row["total"] for row in report["per_angle"]) == 6
    assert {row["angle [deg]"] for row in report["per_angle"]} <= set(FLIGHT_ANGLES)
    assert sum(cell["episodes"] for cell in report["heatmap_cells"]) == 6
    assert (out / "heatmap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["report", str(result), "--json", str(result)]) == 2  # never over its input
    assert json.loads(result.read_text())["episodes"] == 6
