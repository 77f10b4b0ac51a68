"""Settings however wrong: every bad constructor call raises ValueError or TypeError naming the argument, and
no PyBullet client outlives a failed construction (hypothesis draws the values, a fixed budget)."""
import gymnasium as gym
import pybullet as p
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pb_pursuit import Simulator, pursuit_evasion_v0
from pb_pursuit.core.arena import ArenaConfig


def clients() -> int:
    return sum(p.isConnected(i) for i in range(64))


@pytest.mark.parametrize("make", [
    lambda: Simulator(3, params="nope.yaml"),
    lambda: Simulator(3, colors=[1]),
    lambda: pursuit_evasion_v0.parallel_env(randomization="gale"),
    lambda: gym.make("pb_pursuit/Runner-v0", chaser_policy="apf"),
    lambda: gym.make("pb_pursuit/Runner-v0", chaser_policy=3),
    lambda: pursuit_evasion_v0.parallel_env(scenario="flight-geometry", arena=ArenaConfig(size=(2.0, 2.0, 2.0))),
    lambda: pursuit_evasion_v0.parallel_env(params="/etc/passwd"),
])
def test_a_failed_construction_leaks_no_client(make):
    before = clients()
    for _ in range(3):
        with pytest.raises((ValueError, TypeError)):
            make()
    assert clients() == before


BAD_VALUES = st.one_of(st.booleans(), st.text(max_size=5), st.floats(allow_nan=True, allow_infinity=True),
                       st.integers(-10**9, 10**9), st.none(), st.lists(st.integers(), max_size=3),
                       st.complex_numbers(max_magnitude=1e3))
FIELDS = ("n_chasers", "vmax", "omega_max", "action_dim", "max_steps", "d_eps", "frame", "velocities", "history",
          "too_close", "crash_cost", "chaser_existential", "judge", "pyb_hz", "ctrl_hz", "dynamics", "physics",
          "capture_distance")


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(FIELDS), value=BAD_VALUES)
def test_any_value_of_any_setting_is_taken_or_refused_cleanly(bounded_memory, field, value):
    before = clients()
    try:
        env = pursuit_evasion_v0.parallel_env(**{field: value})
    except (ValueError, TypeError) as exc:
        assert field in str(exc) or field.split("_")[0] in str(exc)
    else:  # accepted: then it must work
        try:
            env.reset(seed=0)
            env.step({a: env.action_space(a).sample() * 0 for a in env.agents})
        finally:
            env.close()
    assert clients() == before
