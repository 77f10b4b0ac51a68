"""The dynamics presets: "paper" (the paper's Unity drones: near-ideal tracking, 100 g, no aerodynamics) beside
"tello" (the default), each reaching the drones of a game."""
import numpy as np
import pytest

from pb_pursuit import TelloParams, pursuit_evasion_v0
from pb_pursuit.core.params import DYNAMICS


def rise_time(env, axis: int, fraction: float = 0.632) -> float:
    """Seconds until the runner's world velocity on ``axis`` reaches ``fraction`` of a full-stick step."""
    env.reset(seed=0)
    env.sim.reset([[0.0, 0.0, 1.5]], yaws=[0.0], target=[2.0, 2.0, 0.1])
    action = np.zeros(4, dtype=np.float32)
    action[axis] = 1.0
    for k in range(1, 97):
        env.step({"runner": action})
        if env.sim.velocities[0, axis] >= fraction * env.config.vmax:
            return k / env.config.ctrl_hz
    raise AssertionError("never reached")


def test_the_paper_dynamics_track_far_faster_at_100g_without_aerodynamics(make_game):
    paper, tello = make_game(n_chasers=0, dynamics="paper"), make_game(n_chasers=0)
    assert paper.config.physics == "pyb" and tello.config.physics == "full"
    assert paper.sim.params[0].mass == pytest.approx(0.1) and tello.sim.params[0].mass == pytest.approx(0.087)
    assert paper.sim.params[0].hover_rpm > tello.sim.params[0].hover_rpm
    for axis in (0, 2):
        fast, slow = rise_time(paper, axis), rise_time(tello, axis)
        assert fast <= 0.2 and slow >= 0.29 and fast < 0.65 * slow


def test_a_preset_keeps_what_it_does_not_set_and_physics_can_still_be_chosen(make_game):
    env = make_game(n_chasers=0, dynamics="paper", physics="full")
    assert env.config.physics == "full"
    assert env.sim.params[0].kf == TelloParams.from_urdf().kf and DYNAMICS["tello"] == {}
    with pytest.raises(ValueError, match=r"dynamics must be one of \['tello', 'paper'\]"):
        pursuit_evasion_v0.parallel_env(dynamics="unity")
