"""Actions however wrong, in the PettingZoo game and the Gymnasium runner env: a step is either taken (every
agent's action a finite 4-vector) or refused with one ValueError or TypeError, and a refused step flies nothing
(hypothesis draws the dicts and arrays, derandomized, a fixed budget)."""
import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pb_pursuit import pursuit_evasion_v0

AGENTS = ["runner", "chaser_0", "chaser_1"]
SCALARS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.integers(-10**6, 10**6),
                    st.booleans(), st.complex_numbers(max_magnitude=10), st.none(), st.text(max_size=3))
VALUES = st.one_of(
    st.lists(SCALARS, min_size=0, max_size=6),
    st.lists(st.floats(-2, 2, width=32), min_size=4, max_size=4).map(np.array),  # often valid
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=4, max_size=4).map(np.array),
    st.integers(0, 5).map(lambda n: np.zeros((n, 4))),
    st.sampled_from([np.zeros(4, dtype=complex), np.array(["a"] * 4), np.zeros(4, dtype=object), np.ones(4, bool)]),
    SCALARS,
)
ACTIONS = st.dictionaries(st.sampled_from(AGENTS + ["chaser_2", "", "Runner"]), VALUES, max_size=5)


def valid(actions) -> bool:
    if set(actions) != set(AGENTS):
        return False
    for value in actions.values():
        array = np.asarray(value) if not isinstance(value, (str, type(None))) else None
        if array is None or array.dtype.kind not in "fiu" or array.shape != (4,) or not np.isfinite(array).all():
            return False
    return True


@pytest.fixture(scope="module")
def game():
    env = pursuit_evasion_v0.parallel_env(n_chasers=2, max_steps=10**6)
    env.reset(seed=0)
    yield env
    env.close()


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(actions=ACTIONS)
def test_any_action_dict_is_flown_or_refused_without_flying(bounded_memory, game, actions):
    if game.agents != AGENTS:  # a capture or crash ended the last episode: a fresh one
        game.reset(seed=1)
    t = game.sim.state.t
    try:
        _, rewards, _, _, _ = game.step(actions)
    except (ValueError, TypeError):
        assert game.sim.state.t == t  # nothing flown
        return
    assert valid(actions), f"accepted {actions!r}"
    assert game.sim.state.t > t and all(np.isfinite(r) for r in rewards.values())
    assert np.isfinite(game.sim.state.pos).all()


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(action=VALUES)
def test_any_runner_action_is_flown_or_refused_without_flying(bounded_memory, runner_env, action):
    t = runner_env.unwrapped.game.sim.state.t
    try:
        _, reward, terminated, truncated, _ = runner_env.step(action)
    except (ValueError, TypeError):
        assert runner_env.unwrapped.game.sim.state.t == t
        return
    assert valid({a: action for a in AGENTS}), f"accepted {action!r}"
    assert np.isfinite(reward)
    if terminated or truncated:
        runner_env.reset(seed=2)


@pytest.fixture(scope="module")
def runner_env():
    env = gym.make("pb_pursuit/Runner-v0", chaser_policy="pid", max_steps=10**6)
    env.reset(seed=0)
    yield env
    env.close()
