"""One evaluation job and the worker that flies its episodes: the game and both sides' pilots are built once
and kept between episodes; each episode is seeded on its own, so it is the same wherever and after whatever it
runs. `pb-pursuit view` and the bench's recordings fly their episodes through it too."""
from __future__ import annotations

import dataclasses

import numpy as np

from pb_pursuit.envs.pilots import Pilot, resolve_policy
from pb_pursuit.envs.pursuit_evasion import PursuitEvasionEnv
from pb_pursuit.eval.results import start_positions
from pb_pursuit.eval.specs import policy_spec


@dataclasses.dataclass(frozen=True)
class EvalJob:
    """What to evaluate: the runner's and the chasers' policy specs (`pb_pursuit.eval.specs.policy_spec`),
    the number of chasers, the scenario (a name or a scenario object) and any other game settings."""

    runner: str
    chasers: str
    n_chasers: int = 2
    scenario: object = "paper-test"
    game: tuple = ()  # (name, value) pairs of game settings


class EpisodeWorker:
    """The game of ``job`` with both sides' pilots; `run` flies one seeded episode and returns its row."""

    def __init__(self, job: EvalJob):
        self.env = PursuitEvasionEnv(n_chasers=job.n_chasers, scenario=job.scenario, **dict(job.game))
        try:
            cfg = self.env.config
            self.runner = Pilot(resolve_policy(policy_spec(job.runner, "runner"), cfg, "runner"), self.env, "runner")
            self.chasers = None
            chasers = policy_spec(job.chasers, "chaser")  # checked even with no chaser to fly it
            if job.n_chasers:
                self.chasers = Pilot(resolve_policy(chasers, cfg, "chaser"), self.env, "chaser")
        except Exception:
            self.env.close()
            raise

    def steps(self, seed: int):
        """Fly episode ``seed``: yields (None, infos, {}) after the reset, then (actions, infos, terminations) after
        every step until the episode ends. The runner's pilot takes stream 3 of the seed, the chasers' stream 2
        (`Pilot.seed`), apart from the env's spawns and perturbations."""
        env = self.env
        self.runner.seed(seed, stream=3)
        if self.chasers:
            self.chasers.seed(seed)
        _, infos = env.reset(seed=seed)
        self.runner.reset()
        if self.chasers:
            self.chasers.reset()
        yield None, infos, {}
        while env.agents:
            actions = self.runner.actions(["runner"])
            if self.chasers:
                actions.update(self.chasers.actions([a for a in env.agents if a != "runner"]))
            _, _, terminations, _, infos = env.step(actions)
            yield actions, infos, terminations

    def run(self, seed: int) -> dict:
        """Episode ``seed``: its outcome, the env steps it took, the closest a chaser still in the game came
        to the runner [m] (None without chasers) and where everything started (`start_positions`)."""
        closest, steps, infos, starts = np.inf, -1, {}, None
        for _, infos, _ in self.steps(seed):
            steps += 1
            runner = infos["runner"]["pos"]
            if starts is None:
                starts = start_positions(infos["runner"]["target"], runner,
                                         [info["pos"] for agent, info in infos.items() if agent != "runner"])
            for agent, info in infos.items():
                if agent != "runner":
                    closest = min(closest, float(np.linalg.norm(info["pos"] - runner)))
        return {"seed": int(seed), "outcome": infos["runner"]["outcome"], "steps": steps,
                "min_chaser_distance": None if np.isinf(closest) else round(closest, 6), "starts": starts}

    def run_many(self, seeds) -> list[dict]:
        return [self.run(seed) for seed in seeds]

    def close(self) -> None:
        self.env.close()

