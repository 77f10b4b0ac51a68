"""The command line: the demo's table, PNG and JSON; the benchmark's figures (not timed)."""
import json

import numpy as np
import pytest

from pb_pursuit.cli import main
from pb_pursuit.cli.bench import find_floor_script


def _floor_script():
    try:
        return find_floor_script()
    except FileNotFoundError:
        return None


FLOOR = _floor_script()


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


@pytest.mark.skipif(FLOOR is None, reason="needs shared/bench/pybullet_floor.py (or $PB_PURSUIT_FLOOR)")
def test_bench_reports_floor_simulator_whole_episodes_and_their_ratios(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--drones", "2", "--physics", "drag", "--steps", "200", "--repeats", "1", "--episodes", "2",
                 "--floor", str(FLOOR), "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    # the run is the one asked for, against the floor script given
    assert (result["drones"], result["physics"], result["pyb_hz"], result["ctrl_hz"]) == (2, "drag", 240, 48)
    assert result["floor_script"] == str(FLOOR) and result["episodes"] == 2 and result["episode_steps"] > 20
    # every rate is a measurement, and the table shows the JSON's figures
    rates = [result[k] for k in ("floor_ctrl_steps_per_s", "simulator_ctrl_steps_per_s",
                                 "simulator_episode_steps_per_s", "env_episode_steps_per_s")]
    assert all(rate > 0 for rate in rates) and 0 < result["reset_ms"] < 100
    assert result["simulator_vs_floor"] == pytest.approx(rates[1] / rates[0], abs=2e-3)
    assert result["env_vs_simulator_episodes"] == pytest.approx(rates[3] / rates[2], abs=2e-2)
    printed = capsys.readouterr().out
    for figure in rates + [f"{result['simulator_vs_floor']:.3f}", f"{result['env_vs_simulator_episodes']:.3f}"]:
        assert str(figure) in printed
    assert "2 drones, physics=drag" in printed and f"{result['reset_ms']:.3f} ms" in printed


def test_recorded_episodes_replay_to_the_same_ends():
    """The replay is of the same episodes: the game replayed from a recorded start with the recorded actions
    ends at the same step, and the Simulator is given the commands the game sent."""
    from pb_pursuit.cli.bench import record_episodes
    from pb_pursuit.envs.pursuit_evasion import parallel_env
    from pb_pursuit.game import Spawn

    recorded = record_episodes(3, "full", 240, 48, episodes=2)
    for episode in recorded:
        spawn = Spawn(episode.target, episode.positions[0], episode.positions[1:], episode.yaws)
        env = parallel_env(n_chasers=2, scenario=lambda rng, config, spawn=spawn: spawn)
        env.reset(seed=0)
        for actions in episode.actions:
            assert env.agents and set(actions) == set(env.agents)
            env.step(actions)
        assert not env.agents and len(episode.commands) == len(episode.actions)
        assert np.abs(episode.commands).max() <= 1.0 + 1e-9 and not episode.commands[:, :, 3].any()  # no yaw flown
        env.close()


def test_the_help_lists_every_subcommand(capsys):
    from pb_pursuit import cli

    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    shown = " ".join(capsys.readouterr().out.split())
    assert all(name in shown for name in cli.SUBCOMMANDS) and "95% interval" in shown


def test_the_command_line_offers_what_the_library_accepts():
    from pb_pursuit import cli, game
    from pb_pursuit.common.vocabulary import PHYSICS
    from pb_pursuit.core import kernel

    assert list(kernel.PHYSICS_FLAGS) == list(PHYSICS)
    parser = cli.build_parser()
    for name in ("demo", "view", "bench"):
        physics = next(a for a in parser._subparsers._group_actions[0].choices[name]._actions if a.dest == "physics")
        assert list(physics.choices) == list(PHYSICS)
    view = parser._subparsers._group_actions[0].choices["view"]
    scenario = next(a for a in view._actions if a.dest == "scenario")
    assert sorted(scenario.choices) == sorted(game.SCENARIOS)


def test_bench_with_a_missing_floor_script_names_it(tmp_path, capsys, unwrapped):
    missing = tmp_path / "nope.py"
    assert main(["bench", "--floor", str(missing), "--repeats", "1"]) == 2
    assert unwrapped("nope.py does not exist") in unwrapped(capsys.readouterr().err)
