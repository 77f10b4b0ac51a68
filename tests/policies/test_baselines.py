"""The built-in policies read only observations of their own width and never act on NaN or inf."""
import numpy as np
import pytest

from pb_pursuit.policies import BUILT_IN_ROLES, load


@pytest.mark.parametrize("name, role", [(n, r) for n, roles in sorted(BUILT_IN_ROLES.items()) for r in roles])
def test_a_built_in_refuses_another_width_and_non_finite_observations(name, role):
    policy = load(name, role=role, n_chasers=2)
    width = {"runner": 9, "chaser": 6}[role] if name != "lead" else 18  # lead: two frames with velocities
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


def test_the_lead_chaser_aims_where_the_runner_will_be():
    lead = load("lead", role="chaser", vmax=1.0)
    # teammate, runner, own velocity: two frames 1/48 s apart; the runner 0.1 m ahead moves at +0.5 m/s along y
    previous = np.array([0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    newest = np.array([0.0, 0.0, 0.0, 0.1, 0.5 / 48, 0.0, 0.0, 0.0, 0.0])
    tau = 0.7 * np.hypot(0.1, 0.5 / 48)  # LEAD d / vmax
    action = lead.act(np.concatenate([previous, newest])[None])[0]
    np.testing.assert_allclose(action[:3], 8.0 * np.array([0.1, 0.5 / 48 + 0.5 * tau, 0.0]), atol=1e-5)
    assert not action[3]  # no yaw rate
    still = np.concatenate([newest, newest])[None]  # the runner did not move: plain pursuit
    np.testing.assert_allclose(lead.act(still)[0], load("pursuit", role="chaser").act(newest[None, :6])[0])
    newest[7] = -0.25  # the chaser itself flies at -0.25 m/s along y: the runner moves at +0.25 m/s
    following = lead.act(np.concatenate([previous, newest])[None])[0]
    np.testing.assert_allclose(following[1], 8.0 * (0.5 / 48 + 0.25 * tau), atol=1e-5)


def test_lead_chasers_hold_an_apf_runner_lower_than_pursuit_chasers():
    from pb_pursuit.eval import evaluate

    reached = {name: evaluate("apf", name, episodes=100, scenario="paper-test", workers=2)["counts"]["reached"]
               for name in ("pursuit", "lead")}
    assert reached["lead"] <= reached["pursuit"] - 15, reached


def test_pursuit_chasers_hold_an_apf_runner_lower_than_pid_chasers():
    from pb_pursuit.eval import evaluate

    reached = {name: evaluate("apf", name, episodes=100, scenario="paper-test", workers=2)["counts"]["reached"]
               for name in ("pid", "pursuit")}
    assert reached["pursuit"] <= reached["pid"] - 10, reached  # 42 against 57 when written
