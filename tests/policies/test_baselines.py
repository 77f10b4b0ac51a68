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
