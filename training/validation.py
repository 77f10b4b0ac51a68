"""Choosing the policy a phase hands on: its learner is scored on fixed validation episodes against the frozen
opponent at the phase's start, every ``phase.validate_every`` steps and at its end, and with
``phase.select: best`` the phase keeps the best-scoring policy instead of its last.

Why: against a frozen opponent PPO can drift away from a good starting policy when its critic cannot tell which
rollouts will pay. The paper run's first chaser phase, cloned from the pursuit chaser, ended weaker than its clone
had started (docs/training.md, "What the chaser phases take"). The validation episodes have seeds of their own,
apart from the schedule's test episodes, so that choosing on them leaves the test unbiased.

    RUN/phases/S<k>/checkpoint/best/   model.zip, normalization.npz, <team>.onnx, then score.json (written last)

Scores on different episodes do not compare: score.json names the scenario its score was measured on, and a
phase resumed after ``schedule.eval_scenario`` was amended scores the kept policy again on the new one
(`Validator.rescore_kept`) before it compares a learner's score with it.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from pb_pursuit.common.atomic_write import write_json
from pb_pursuit.eval.evaluate import evaluate
from pb_pursuit.training import ppo, team_envs
from pb_pursuit.training.recipe import Recipe

VALIDATION_SEED = 30_000_000  # apart from the schedule's test seeds (10,000,000 on) and the model cards'
BEST, SCORE = "best", "score.json"


def evaluation_game(recipe: Recipe) -> tuple[str, dict]:
    """The dynamics preset and the other game settings of ``recipe`` as `evaluate` takes them."""
    game = {k: v for k, v in recipe.game_settings.items() if k not in ("n_chasers", "scenario")}
    return game.pop("dynamics", "tello"), game


class Validator:
    """Scores a phase's learner (its success rate against the phase's opponent over the validation episodes)
    and keeps the best-scoring one in ``checkpoint/best``."""

    def __init__(self, recipe: Recipe, phase, checkpoint: Path, contract: dict):
        self.recipe, self.phase, self.contract = recipe, phase, contract
        self.folder = Path(checkpoint) / BEST
        self.episodes = recipe.phase_for(phase.team).validate_episodes
        self.scenario = recipe.schedule.eval_scenario

    def best(self) -> dict | None:
        """{"steps", "score", "scenario"} of the best policy kept so far, or None."""
        path = self.folder / SCORE
        return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None

    def score(self, model, venv) -> float:
        """The team's success rate with the learner as it is now (deterministic actions)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        policy = self.folder.parent / f"validating-{self.phase.team}.onnx"
        ppo.export_policy(model, policy, team_envs.statistics_of(venv), **self.contract)
        return self._success(policy)

    def rescore_kept(self) -> dict | None:
        """The kept policy's record, scored again first when it was scored on another scenario than the
        recipe's (a score.json without one predates the record of it)."""
        best = self.best()
        if best is None or best.get("scenario") == self.scenario:
            return best
        best = {**best, "score": self._success(self.folder / f"{self.phase.team}.onnx"), "scenario": self.scenario}
        write_json(self.folder / SCORE, best)
        return best

    def _success(self, policy: Path) -> float:
        runner, chasers = (str(policy), self.phase.opponent) if self.phase.team == "runner" else \
            (self.phase.opponent, str(policy))
        dynamics, game = evaluation_game(self.recipe)
        result = evaluate(runner, chasers, self.episodes, scenario=self.scenario, n_chasers=self.phase.n_chasers,
                          dynamics=dynamics, seed=VALIDATION_SEED, workers=team_envs.worker_count(self.episodes),
                          **game)
        success = result["success_rate"]
        return success if self.phase.team == "runner" else 1.0 - success

    def offer(self, model, venv, steps: int, score: float, save_learner) -> bool:
        """Keep the learner (the policy `score` has just exported and scored ``score``) as the best if it beats the
        best so far; whether it did."""
        best = self.rescore_kept()
        if best is not None and score <= best["score"]:
            return False
        (self.folder / SCORE).unlink(missing_ok=True)  # a kill from here on leaves no best, never a wrong one
        save_learner(self.folder, model, venv, self.contract)
        shutil.copyfile(self.folder.parent / f"validating-{self.phase.team}.onnx",
                        self.folder / f"{self.phase.team}.onnx")
        write_json(self.folder / SCORE, {"steps": int(steps), "score": float(score), "scenario": self.scenario})
        return True

    def hand_on(self, folder: Path, files: tuple[str, ...]) -> None:
        """Put the best policy's ``files`` (its model and statistics) and its ONNX into the phase folder."""
        for name in (*files, f"{self.phase.team}.onnx"):
            if (self.folder / name).is_file():
                shutil.copyfile(self.folder / name, folder / name)
