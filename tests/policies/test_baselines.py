"""The built-in policies read only observations of their own width and never act on NaN or inf."""
import numpy as np
import pytest

from pb_pursuit.policies import BUILT_IN_ROLES, load


@pytest.mark.parametrize("name, role", [(n, r) for n, roles in sorted(BUILT_IN_ROLES.items()) for r in roles])
def test_a_built_in_refuses_another_width_and_non_finite_observations(name, role):
    policy = load(name, role=role, n_chasers=2)
    width = 9 if role == "runner" else 6
    assert policy.obs_dim == width and policy.act(np.zeros((3, width))).shape == (3, 4)
    for bad in (np.zeros((1, width + 3)), np.zeros(width - 1)):
        with pytest.raises(ValueError, match=rf"shape \(batch, {width}\)"):
            policy.act(bad)
    for value in (np.nan, np.inf):
        obs = np.zeros((2, width))
        obs[1, 0] = value
        with pytest.raises(ValueError, match="non-finite observations"):
            policy.act(obs)


def test_the_pursuit_chaser_is_pid_at_four_times_the_gain():
    pid, pursuit = load("pid", role="chaser"), load("pursuit", role="chaser")
    obs = np.array([[0.0, 0.0, 0.0, 0.05, -0.1, 0.3], [1.0, 1.0, 0.0, 0.02, 0.0, -0.01]])  # teammate, runner
    np.testing.assert_allclose(pursuit.act(obs)[:, :3], np.clip(8.0 * obs[:, 3:], -1, 1), atol=1e-6)
    np.testing.assert_allclose(pid.act(obs)[:, :3], 2.0 * obs[:, 3:], atol=1e-6)
    assert not pursuit.act(obs)[:, 3].any()  # no yaw rate


def test_pursuit_chasers_hold_an_apf_runner_lower_than_pid_chasers():
    from pb_pursuit.eval import evaluate

    reached = {name: evaluate("apf", name, episodes=100, scenario="paper-test", workers=2)["counts"]["reached"]
               for name in ("pid", "pursuit")}
    assert reached["pursuit"] <= reached["pid"] - 10, reached  # 42 against 57 when written
