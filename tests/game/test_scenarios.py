"""The flight-geometry scenario: the flights' room, box and judging rule, the runner where the flights put it,
the chasers mirrored about the line of sight on the chosen (or drawn) line and point."""
import numpy as np
import pybullet as p
import pytest

from pb_pursuit import game, pursuit_evasion_v0
from pb_pursuit.common.vocabulary import SCENARIO_NAMES
from pb_pursuit.policies import load


def test_every_scenario_name_is_known_to_the_vocabulary():
    assert tuple(game.SCENARIOS) == SCENARIO_NAMES


@pytest.mark.parametrize("angle, point", [(30.0, 1), (10.0, 0), (60.0, 3)])
def test_the_chasers_start_mirrored_about_the_line_of_sight(make_game, angle, point):
    env = make_game(scenario=game.FlightGeometry(angle=angle, point=point))
    _, infos = env.reset(seed=2)
    runner, target = infos["runner"]["pos"], infos["runner"]["target"]
    assert np.linalg.norm(runner - game.scenarios.FLIGHT_RUNNER) <= 0.1 + 1e-9
    assert target == pytest.approx([-2.0, 0.8, 1.0])
    sight = (target - runner)[:2] / np.linalg.norm((target - runner)[:2])
    for agent in ("chaser_0", "chaser_1"):
        offset = (infos[agent]["pos"] - runner)[:2]
        assert np.linalg.norm(offset) == pytest.approx(game.FLIGHT_POINTS[point], abs=1e-3)
        assert np.degrees(np.arccos(offset @ sight / np.linalg.norm(offset))) == pytest.approx(angle, abs=0.1)
    offsets = [(infos[a]["pos"] - runner)[:2] for a in ("chaser_0", "chaser_1")]
    cross = [sight[0] * o[1] - sight[1] * o[0] for o in offsets]
    assert cross[0] > 0 > cross[1]  # one on each side


def test_the_scenario_brings_the_flights_room_box_and_rule(make_game):
    env = make_game(scenario="flight-geometry")
    assert env.config.arena.size == (8.0, 7.0, 4.0) and env.config.judge == "distance"
    low, high = p.getAABB(env.sim.target_id, physicsClientId=env.sim.client)
    assert np.subtract(high, low) == pytest.approx([0.2, 0.3, 0.2], abs=0.01)
    assert env.observation_space("runner").high[0] > 5.0  # bounded by the larger room
    explicit = make_game(scenario="flight-geometry", judge="contact")
    assert explicit.config.judge == "contact"  # what is given explicitly wins


def test_drawn_lines_and_points_cover_the_flights(make_game):
    env = make_game(scenario="flight-geometry")
    angles = set()
    for seed in range(40):
        _, infos = env.reset(seed=seed)
        runner = infos["runner"]["pos"]
        sight = (infos["runner"]["target"] - runner)[:2]
        offset = (infos["chaser_0"]["pos"] - runner)[:2]
        cos = offset @ sight / np.linalg.norm(offset) / np.linalg.norm(sight)
        angles.add(round(float(np.degrees(np.arccos(cos))), 1))
    assert angles == set(game.FLIGHT_ANGLES)


def test_a_flight_episode_is_judged_by_distance(make_game):
    env = make_game(scenario=game.FlightGeometry(angle=15.0, point=0))
    runner, chasers = load("apf", role="runner"), load("pid", role="chaser")
    outcomes = []
    for seed in range(3):
        obs, infos = env.reset(seed=seed)
        while env.agents:
            actions = {"runner": runner.act(obs["runner"][None])[0]}
            actions.update(zip(["chaser_0", "chaser_1"], chasers.act(np.stack([obs["chaser_0"], obs["chaser_1"]]))))
            obs, _, _, _, infos = env.step(actions)
        gaps = [np.linalg.norm(infos[a]["pos"] - infos["runner"]["pos"]) for a in ("chaser_0", "chaser_1")]
        outcome = infos["runner"]["outcome"]
        outcomes.append(outcome)
        if outcome == "captured":  # within 0.35 m, or touching first (30 cm colliders, corner to corner)
            assert min(gaps) < 0.45
        if outcome == "reached":
            assert np.linalg.norm(infos["runner"]["target"] - infos["runner"]["pos"]) < 0.35
    assert set(outcomes) <= {"captured", "reached", "timeout", "runner_crash"}


def test_bad_flight_settings_are_refused():
    for kwargs, match in (({"angle": 90}, "angle must be in"), ({"angle": True}, "angle must be in"),
                          ({"point": 4}, r"point \(an index"), ({"point": True}, r"point \(an index")):
        with pytest.raises(ValueError, match=match):
            game.FlightGeometry(**kwargs)
    with pytest.raises(ValueError, match="n_chasers must be 2, got 3"):
        pursuit_evasion_v0.parallel_env(n_chasers=3, scenario="flight-geometry")
    with pytest.raises(ValueError, match="scenario must be one of"):
        pursuit_evasion_v0.parallel_env(scenario="flight")
