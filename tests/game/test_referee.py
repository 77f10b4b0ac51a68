"""The referee's incentives, enumerated: with ``crash_cost="remaining"`` no agent's return is higher for crashing
than for any ending without a crash that the same history allows (with the too-close penalty per approach:
without a new approach to a teammate); the paper's literal rule pays crashing."""
import dataclasses
import itertools

import numpy as np
import pytest

from pb_pursuit.game import GameConfig, Referee

T = 6
TARGET, RUNNER, CHASER_0 = np.array([3.0, 0, 1]), np.array([0.0, 0, 1]), np.array([0.0, 2, 1])
NEAR, FAR = np.array([0.3, 2, 1]), np.array([2.0, 2, 1])  # where chaser_1 is: within d_eps of chaser_0 or not


def chaser_return(config, close, ending, at):
    """chaser_0's return over steps 1..at, chaser_1 near it on the steps where ``close`` says so, the episode
    ending at step ``at`` by ``ending`` ("crash": chaser_0 hits a wall; "crash capturing": it touches the
    runner and a wall in the same step; "timeout" needs at == T)."""
    referee = Referee(config)
    referee.start(RUNNER, TARGET)
    total = 0.0
    for step in range(1, at + 1):
        pos = np.array([RUNNER, CHASER_0, NEAR if close[step - 1] else FAR])
        contacts = []
        if step == at:
            contacts = {"crash": [(1, "wall")], "crash capturing": [(0, 1), (1, "wall")], "captured": [(0, 2)],
                        "reached": [(0, "target")], "runner_crash": [(0, "floor")], "timeout": []}[ending]
        result = referee.judge(contacts, pos, step)
        total += result.rewards[1]
        if result.outcome is not None or 1 in result.crashed:
            break
    return total


def runner_return(config, ending, at, final_distance=3.0):
    referee = Referee(config)
    referee.start(RUNNER, TARGET)
    total = 0.0
    for step in range(1, at + 1):
        runner = TARGET - [final_distance, 0, 0] if step == at else RUNNER
        contacts = {"captured": [(0, 1)], "runner_crash": [(0, "wall")], "reached": [(0, "target")],
                    "timeout": []}[ending] if step == at else []
        total += referee.judge(contacts, np.array([runner, CHASER_0, FAR]), step).rewards[0]
    return total


def approaches(close, since) -> int:
    """Steps from ``since`` on at which chaser_1 comes within d_eps of chaser_0 after a step apart."""
    return sum(1 for k in range(since, len(close)) if close[k] and not (k and close[k - 1]))


def crash_pays_for_a_chaser(config) -> list:
    """(crash history, crash return, a better-paying ending without a crash) wherever crashing pays more;
    per approach, the endings compared are those without a new approach after the crash's step."""
    found = []
    for crash_at in range(1, T + 1):
        for prefix in itertools.product((False, True), repeat=crash_at - 1):
            crash = chaser_return(config, list(prefix) + [False] * (T - len(prefix)), "crash", crash_at)
            for rest in itertools.product((False, True), repeat=T - len(prefix)):
                close = list(prefix) + list(rest)
                if config.too_close == "per_approach" and approaches(close, len(prefix)):
                    continue
                endings = [("timeout", T)] + [(e, at) for e in ("captured", "reached", "runner_crash")
                                              for at in range(crash_at, T + 1)]
                for ending, at in endings:
                    other = chaser_return(config, close, ending, at)
                    if crash > other + 1e-9:
                        found.append((prefix, crash, ending, at, other))
    return found


def crash_pays_for_the_runner(config) -> list:
    crashes = [runner_return(config, e, at) for e in ("captured", "runner_crash") for at in range(1, T + 1)]
    others = [runner_return(config, "reached", at) for at in range(1, T + 1)]
    others += [runner_return(config, "timeout", T, d) for d in (0.5, 3.0, 6.0, 9.0)]  # ending nearer, or farther
    return [(c, o) for c in crashes for o in others if c > o + 1e-9]


@pytest.mark.parametrize("existential", ["per_step", "at_capture"])
@pytest.mark.parametrize("too_close", ["per_step", "per_approach"])
def test_no_crash_pays_more_than_any_ending_without_one(too_close, existential):
    config = GameConfig(n_chasers=2, max_steps=T, too_close=too_close, chaser_existential=existential)
    assert crash_pays_for_a_chaser(config) == []
    assert crash_pays_for_the_runner(config) == []


@pytest.mark.parametrize("too_close", ["per_step", "per_approach"])
def test_the_chasers_existential_penalty_at_capture_is_the_same_task_shifted_by_w1(too_close):
    per_step = GameConfig(n_chasers=2, max_steps=T, too_close=too_close)
    at_capture = dataclasses.replace(per_step, chaser_existential="at_capture")
    compared = 0
    for close in itertools.product((False, True), repeat=T):
        for ending, at in [("timeout", T)] + [(e, at) for e in ("crash", "crash capturing", "captured", "reached",
                                                                "runner_crash") for at in range(1, T + 1)]:
            shifted = chaser_return(at_capture, close, ending, at)
            assert shifted == pytest.approx(chaser_return(per_step, close, ending, at) + per_step.w1), (ending, at)
            compared += 1
    assert compared == 2 ** T * (5 * T + 1)
    referee = Referee(at_capture)  # nothing is paid per step; a capture at step 2 earns the T - 2 steps it saved
    referee.start(RUNNER, TARGET)
    assert referee.judge([], np.array([RUNNER, CHASER_0, FAR]), 1).rewards[1] == 0.0
    captured = referee.judge([(0, 1)], np.array([RUNNER, CHASER_0, FAR]), 2)
    np.testing.assert_allclose(captured.rewards[1:], 1000 + (T - 2) * 10000 / T)
    assert captured.rewards[0] == pytest.approx(runner_return(per_step, "captured", 2) + 10000 / T)


def test_the_paper_literal_rule_pays_crashing_early():
    config = GameConfig(n_chasers=2, max_steps=T, crash_cost="paper")
    assert crash_pays_for_a_chaser(config) and crash_pays_for_the_runner(config)


def test_reaching_early_still_pays_more_than_reaching_late():
    config = GameConfig(n_chasers=2, max_steps=T)
    returns = [runner_return(config, "reached", at) for at in range(1, T + 1)]
    assert returns == sorted(returns, reverse=True) and returns[0] - returns[-1] == pytest.approx((T - 1) * 10000 / T)


def test_distance_judging_captures_and_arrives_as_the_flights_did():
    config = GameConfig(n_chasers=2, max_steps=T, judge="distance")
    referee = Referee(config)
    referee.start(RUNNER, TARGET)
    assert referee.judge([], np.array([RUNNER, RUNNER + [0.34, 0, 0], FAR]), 1).outcome == "captured"
    referee.start(RUNNER, TARGET)
    assert referee.judge([], np.array([RUNNER, RUNNER + [0.36, 0, 0], FAR]), 1).outcome is None
    assert referee.judge([], np.array([TARGET - [0.19, 0, 0], CHASER_0, FAR]), 2).outcome == "reached"
    contact = Referee(GameConfig(n_chasers=2, max_steps=T))
    contact.start(RUNNER, TARGET)
    assert contact.judge([], np.array([RUNNER, RUNNER + [0.34, 0, 0], FAR]), 1).outcome is None


def _referee(**settings):
    referee = Referee(GameConfig(n_chasers=2, max_steps=T, **settings))
    referee.start(RUNNER, TARGET)
    return referee


def test_touching_a_crashed_teammate_is_a_crash_whichever_its_index():
    for dead, alive in ((1, 2), (2, 1)):
        referee = _referee()
        referee.judge([(dead, "floor")], np.array([RUNNER, CHASER_0, FAR]), 1)
        assert not referee.active[dead] and referee.active[alive]
        result = referee.judge([(min(dead, alive), max(dead, alive))], np.array([RUNNER, CHASER_0, FAR]), 2)
        assert result.crashed == (alive,)


def test_a_chaser_that_crashes_while_capturing_shares_the_capture():
    referee = _referee()
    result = referee.judge([(0, 1), (1, "wall")], np.array([RUNNER, CHASER_0, FAR]), 2)
    assert result.outcome == "captured" and result.crashed == (1,)
    crash_cost = 1000 + (T - 2) * 10000 / T  # C2 and the remaining step penalties
    assert result.rewards[1] == pytest.approx(-10000 / T - crash_cost + 1000)
    assert result.rewards[2] == pytest.approx(-10000 / T + 1000)
    per_step = _referee(too_close="per_step")  # the paper's penalty: also the most too-close penalties left
    result = per_step.judge([(0, 1), (1, "wall")], np.array([RUNNER, CHASER_0, FAR]), 2)
    assert result.rewards[1] == pytest.approx(-10000 / T - crash_cost - (T - 2) * 1000 + 1000)


def test_per_approach_a_crash_costs_no_more_than_c2_and_the_remaining_step_penalties():
    # the scale the learners see: per step, a chaser crashing at step 1 of a 1000-step episode would be
    # charged a million
    referee = Referee(GameConfig(n_chasers=2))
    referee.start(RUNNER, TARGET)
    result = referee.judge([(1, "wall")], np.array([RUNNER, CHASER_0, FAR]), 1)
    assert result.rewards[1] == pytest.approx(-10 - 1000 - 999 * 10)


def test_chasers_crashing_together_are_not_charged_too_close_penalties_they_could_not_incur():
    referee = _referee()
    result = referee.judge([(1, 2)], np.array([RUNNER, CHASER_0, NEAR]), 1)
    assert result.crashed == (1, 2)
    np.testing.assert_allclose(result.rewards[1:], -10000 / T - 1000 - (T - 1) * 10000 / T)
