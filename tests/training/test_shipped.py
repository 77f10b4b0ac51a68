"""Every trained policy shipped in training/policies/ loads by name with the contract its run trained it under,
and flies in `pb-pursuit eval`."""
import json

import pytest

from pb_pursuit.common.assets import SHIPPED_POLICIES, shipped_policy_path
from pb_pursuit.eval.evaluate import evaluate
from pb_pursuit.policies import load


def _shipped() -> list[tuple[str, str]]:
    found = []
    for name in SHIPPED_POLICIES:
        for role in ("runner", "chaser"):
            try:
                shipped_policy_path(name, role)
            except FileNotFoundError:
                continue
            found.append((name, role))
    return found


SHIPPED = _shipped()
OPPONENT = {"runner": "pid", "chaser": "apf"}


def test_the_paper_run_s_policies_and_its_baselines_are_shipped():
    assert {name for name, _ in SHIPPED} >= {"ams", "ppo", "direct"}


@pytest.mark.parametrize("name, role", SHIPPED)
def test_a_shipped_policy_has_its_run_s_contract_and_flies(name, role):
    policy = load(name, role=role)
    game = json.loads((shipped_policy_path(name, role).parent / "manifest.json").read_text())["recipe"]["game"]
    assert (policy.role, policy.n_chasers, policy.frame, policy.velocities, policy.history) == (
        role, game["n_chasers"], game["frame"], game["velocities"], game.get("history", 1))
    runner, chasers = (name, OPPONENT[role]) if role == "runner" else (OPPONENT[role], name)
    result = evaluate(runner=runner, chasers=chasers, episodes=2, seed=5)
    assert sum(result["counts"].values()) == 2
