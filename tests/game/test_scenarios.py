"""The flight-geometry scenario: the flights' room, box and judging rule, the runner where the flights put it,
the chasers mirrored about the line of sight on the chosen (or drawn) line and point."""
import numpy as np
import pybullet as p
import pytest

from pb_pursuit import game, pursuit_evasion_v0
from pb_pursuit.common.vocabulary import SCENARIO_NAMES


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


def test_distance_judging_captures_before_any_contact(make_game):
    def closing_in(rng, config):
        return game.Spawn(np.array([-2.0, 0.8, 1.0]), np.array([1.0, 0.0, 1.0]),
                          np.array([[1.8, 0.0, 1.0], [1.0, -2.5, 1.0]]), np.zeros(3))

    outcomes = {}
    for judge in ("distance", "contact"):
        env = make_game(scenario=closing_in, arena=game.FLIGHT_ARENA, judge=judge, frame="world",
                        yaw_spawn="zero", action_dim=3)
        _, infos = env.reset(seed=0)
        steps = 0
        while env.agents and steps < 200:
            _, _, _, _, infos = env.step({"runner": np.zeros(3), "chaser_0": np.array([-0.4, 0, 0]),
                                          "chaser_1": np.zeros(3)})
            steps += 1
            if env.agents == [] or judge == "contact" and steps == outcomes["distance"][1]:
                break
        gap = np.linalg.norm(infos["chaser_0"]["pos"] - infos["runner"]["pos"])
        outcomes[judge] = (infos["runner"].get("outcome"), steps, gap, env.sim.contacts)
    outcome, steps, gap, contacts = outcomes["distance"]
    assert outcome == "captured" and 0.3 < gap < 0.35 and contacts == []  # within 0.35 m, not touching
    assert outcomes["contact"][0] is None and outcomes["contact"][1] == steps  # contacts alone: not yet


def test_bad_flight_settings_are_refused():
    for kwargs, match in (({"angle": 90}, "angle must be in"), ({"angle": True}, "angle must be in"),
                          ({"point": 4}, r"point \(an index"), ({"point": True}, r"point \(an index")):
        with pytest.raises(ValueError, match=match):
            game.FlightGeometry(**kwargs)
    with pytest.raises(ValueError, match="n_chasers must be 2, got 3"):
        pursuit_evasion_v0.parallel_env(n_chasers=3, scenario="flight-geometry")
    with pytest.raises(ValueError, match="scenario must be one of"):
        pursuit_evasion_v0.parallel_env(scenario="flight")
    with pytest.raises(ValueError, match="starts do not fit the room"):
        pursuit_evasion_v0.parallel_env(scenario="flight-geometry", arena=game.GameConfig().arena)
