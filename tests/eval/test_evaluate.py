"""`pb-pursuit eval` and `evaluate`: the interval, the same result wherever the episodes run, what the JSON
holds, and refusals before any work."""
import json

import pytest

from pb_pursuit.cli import main
from pb_pursuit.eval import evaluate, wilson_interval
from pb_pursuit.policies.released import find_released


def _released_present():
    try:
        find_released("runner")
    except FileNotFoundError:
        return False
    return True


@pytest.mark.parametrize("successes, trials, low, high", [(0, 10, 0.0, 0.2775), (5, 10, 0.2366, 0.7634),
                                                          (10, 10, 0.7225, 1.0), (335, 500, 0.6276, 0.7098)])
def test_wilson_interval(successes, trials, low, high):
    assert wilson_interval(successes, trials) == pytest.approx((low, high), abs=5e-5)


def test_the_wilson_bounds_are_exact_at_no_success_and_no_failure():
    assert [wilson_interval(0, n)[0] for n in (1, 10, 500, 7919)] == [0.0] * 4  # 500: 4e-19 by rounding
    assert [wilson_interval(n, n)[1] for n in (1, 10, 500, 7919)] == [1.0] * 4


def test_the_same_episodes_with_one_worker_two_workers_and_ray():
    # 12 episodes: batches of 5 go to both workers, and a worker flies a third batch on a game it already used
    settings = dict(runner="apf", chasers="random", episodes=12, seed=40, max_steps=120)
    here = evaluate(**settings)
    assert here == evaluate(**settings, workers=2)
    pytest.importorskip("ray")
    assert here == evaluate(**settings, workers=2, backend="ray")
    assert [row["seed"] for row in here["per_episode"]] == list(range(40, 52))


def test_the_cli_writes_the_result_and_every_episode(tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert main(["eval", "--runner", "apf", "--chasers", "pid", "--episodes", "5", "--max-steps", "200",
                 "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    rows = result["per_episode"]
    assert [r["seed"] for r in rows] == [0, 1, 2, 3, 4] and set(rows[0]) == {"seed", "outcome", "steps",
                                                                          "min_chaser_distance", "starts"}
    assert set(rows[0]["starts"]) == {"target", "runner", "chasers"} and len(rows[0]["starts"]["chasers"]) == 2
    reached = [r for r in rows if r["outcome"] == "reached"]
    assert result["success_rate"] == len(reached) / 5 and sum(result["counts"].values()) == 5
    assert result["success_interval"] == pytest.approx(list(wilson_interval(len(reached), 5)))
    if reached:
        assert result["mean_steps_to_reach"] == pytest.approx(sum(r["steps"] for r in reached) / len(reached))
    assert all(r["min_chaser_distance"] > 0 for r in rows)
    assert "paper-test, tello dynamics, seeds 0-4" in capsys.readouterr().out.replace("\n", " ")


def test_the_flight_geometry_and_both_dynamics_run(tmp_path):
    flights = evaluate("apf", "pid", episodes=2, scenario="flight-geometry", angle=30.0, max_steps=300)
    assert flights["scenario"] == "flight-geometry" and flights["angle"] == 30.0
    paper = evaluate("straight", "random", episodes=2, n_chasers=0, dynamics="paper", max_steps=300)
    assert paper["counts"]["reached"] == 2 and paper["per_episode"][0]["min_chaser_distance"] is None


@pytest.mark.parametrize("argv, message", [
    (["--runner", "teleport", "--chasers", "pid"], "unknown policy 'teleport'"),
    (["--runner", "apf", "--chasers", "nope.onnx"], "nope.onnx does not exist"),
    (["--runner", "pid", "--chasers", "pid"], "plays ('chaser',), not 'runner'"),
    (["--runner", "apf", "--chasers", "pid", "--angle", "30"], "angle picks a line of the flight-geometry"),
    (["--runner", "apf", "--chasers", "pid", "--episodes", "0"], "episodes must be an integer in [1, 1000000]"),
    (["--runner", "apf", "--chasers", "pid", "--n-chasers", "3", "--scenario", "flight-geometry"],
     "n_chasers must be 2, got 3"),
])
def test_bad_requests_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, unwrapped, argv, message):
    out = tmp_path / "eval.json"
    assert main(["eval", *argv, "--json", str(out)]) == 2
    assert unwrapped(message) in unwrapped(capsys.readouterr().err)
    assert not out.exists()


def test_an_output_under_a_file_is_refused_before_the_work(tmp_path, capsys, unwrapped):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["eval", "--runner", "apf", "--chasers", "pid", "--json", str(blocker / "eval.json")]) == 2
    assert unwrapped("is a file, not a folder") in unwrapped(capsys.readouterr().err)


@pytest.mark.skipif(not _released_present(), reason="needs the authors' released ONNX files")
def test_the_released_models_by_name_and_as_mlagents_paths(tmp_path):
    by_name = evaluate("released", "released", episodes=2, max_steps=200)
    by_path = evaluate(f"mlagents:{find_released('runner')}", f"mlagents:{find_released('chaser')}", episodes=2,
                       max_steps=200)
    assert by_name["per_episode"] == by_path["per_episode"]
    with pytest.raises(ValueError, match="released runner observes exactly two chasers|n_chasers must be 2"):
        evaluate("released", "pid", episodes=1, n_chasers=3)


def test_a_shipped_policy_name_is_a_spec_and_a_missing_one_says_so(monkeypatch, tmp_path):
    import pb_pursuit.common.assets as assets
    from pb_pursuit.eval.specs import policy_spec

    monkeypatch.setattr(assets.resources, "files", lambda package: tmp_path)  # an install with one shipped policy
    (tmp_path / "policies" / "ppo").mkdir(parents=True)
    (tmp_path / "policies" / "ppo" / "runner.onnx").write_bytes(b"")
    assert policy_spec("ppo", "runner") == str(tmp_path / "policies" / "ppo" / "runner.onnx")
    with pytest.raises(FileNotFoundError, match="no shipped 'ppo' chaser policy in this install"):
        policy_spec("ppo", "chaser")


def _spawn_at_the_test_start(rng, config):
    from pb_pursuit.game import paper_test_spawn

    return paper_test_spawn(rng, config)


def test_bad_python_requests_are_refused_before_any_episode():
    with pytest.raises(ValueError, match="progress must be a function"):
        evaluate("apf", "pid", 2, progress=5)
    with pytest.raises(ValueError, match="ray_address is for backend='ray'"):
        evaluate("apf", "pid", 2, ray_address="ray://10.0.0.1:10001")
    with pytest.raises(ValueError, match="runner_speed or the game setting runner_vmax, not both"):
        evaluate("apf", "pid", 2, runner_speed=2.0, runner_vmax=3.0)
    with pytest.raises(ValueError, match="cannot be sent there .*module-level function, or use workers=1"):
        evaluate("apf", "pid", 2, scenario=lambda rng, config: _spawn_at_the_test_start(rng, config), workers=2)
    result = evaluate("apf", "pid", 2, scenario=_spawn_at_the_test_start, max_steps=20)
    assert result["scenario"] == "custom" and result["episodes"] == 2


def test_sigterm_ends_an_eval_and_its_workers_and_writes_nothing(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "result.json"
    command = [sys.executable, "-m", "pb_pursuit.cli", "eval", "--runner", "apf", "--chasers", "pid", "--episodes",
               "400", "--workers", "2", "--json", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        workers, deadline = [], time.monotonic() + 60
        while len(workers) < 3 and time.monotonic() < deadline:  # the forkserver and the pool's processes
            time.sleep(0.5)
            workers = _descendants(process.pid)
        assert len(workers) >= 3, "the workers did not start"
        process.send_signal(signal.SIGTERM)  # to the command alone, as `kill PID` does
        assert process.wait(timeout=30) == 130
        assert "interrupted" in process.stderr.read()
    finally:
        if process.poll() is None:
            process.kill()
        process.stderr.close()
    deadline = time.monotonic() + 10
    alive = workers
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [pid for pid in alive if _running(pid)]
    assert not alive and not out.exists() and not list(tmp_path.iterdir())


def _descendants(pid: int) -> list[int]:
    import subprocess

    listed = subprocess.run(["ps", "-e", "-o", "pid=,ppid="], capture_output=True, text=True).stdout
    parents = {int(child): int(parent) for child, parent in (line.split() for line in listed.splitlines())}
    found, frontier = [], {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier}
        found.extend(frontier)
    return found


def _running(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as handle:  # a zombie has ended: it only waits to be reaped
        return handle.read().split(")")[-1].split()[0] != "Z"
