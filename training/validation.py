"""Choosing the policy a phase hands on: its learner is scored on fixed validation episodes against the frozen
opponent at the phase's start, every ``phase.validate_every`` steps and at its end, and with
``phase.select: best`` the phase keeps the best-scoring policy instead of its last.

Why: against a frozen opponent PPO can drift away from a good starting policy when its critic cannot tell which
rollouts will pay. The paper run's first chaser phase, cloned from the pursuit chaser, ended weaker than its clone
had started (docs/training.md, "What the chaser phases take"). The validation episodes have seeds of their own,
apart from the schedule's test episodes, so that choosing on them leaves the test unbiased.

    RUN/phases/S<k>/checkpoint/best-<steps>/   model.zip, normalization.npz, <team>.onnx, score.json

A policy that beats the kept one is written whole into a folder of its own (`Validator.offer`); the one kept before
stays until no checkpoint names it, since the phase's checkpoints say which kept policy is theirs
(`pb_pursuit.training.checkpoints`): a kill at any moment leaves the checkpoint a resume reads with its own best.

Scores on different episodes do not compare: score.json names the scenario its score was measured on, and a
phase resumed after ``schedule.eval_scenario`` was amended scores the kept policy again on the new one
(`Validator.rescore_kept`) before it compares a learner's score with it.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from pb_pursuit.common.atomic_write import atomic_folder, atomic_path, write_json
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
    and keeps the best-scoring one in a folder of ``checkpoint``; ``kept`` names the one kept so far (the phase's
    checkpoint says which), None when there is none."""

    def __init__(self, recipe: Recipe, phase, checkpoint: Path, contract: dict, kept: str | None = None):
        self.recipe, self.phase, self.contract = recipe, phase, contract
        self.checkpoint, self.kept = Path(checkpoint), kept
        self.episodes = recipe.phase_for(phase.team).validate_episodes
        self.scenario = recipe.schedule.eval_scenario

    def best(self) -> dict | None:
        """{"steps", "score", "scenario"} of the best policy kept so far, or None."""
        if self.kept is None:
            return None
        return json.loads((self.checkpoint / self.kept / SCORE).read_text(encoding="utf-8"))

    def score(self, model, venv) -> float:
        """The team's success rate with the learner as it is now (deterministic actions)."""
        self.checkpoint.mkdir(parents=True, exist_ok=True)
        policy = self.checkpoint / f"validating-{self.phase.team}.onnx"
        ppo.export_policy(model, policy, team_envs.statistics_of(venv), **self.contract)
        return self._success(policy)

    def rescore_kept(self) -> dict | None:
        """The kept policy's record, scored again first when it was scored on another scenario than the
        recipe's (a score.json without one predates the record of it)."""
        best = self.best()
        if best is None or best.get("scenario") == self.scenario:
            return best
        kept = self.checkpoint / self.kept
        best = {**best, "score": self._success(kept / f"{self.phase.team}.onnx"), "scenario": self.scenario}
        write_json(kept / SCORE, best)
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
        best so far; whether it did. It is written whole into ``best-<steps>`` beside the policy kept before, which
        is left for the phase's checkpoints to remove once none names it."""
        best = self.rescore_kept()
        if best is not None and score <= best["score"]:
            return False
        onnx = f"{self.phase.team}.onnx"
        with atomic_folder(self.checkpoint / f"{BEST}-{steps}") as folder:
            save_learner(folder, model, venv, self.contract)
            _copy(self.checkpoint / f"validating-{onnx}", folder / onnx)
            write_json(folder / SCORE, {"steps": int(steps), "score": float(score), "scenario": self.scenario})
        self.kept = f"{BEST}-{steps}"
        return True

    def hand_on(self, folder: Path, files: tuple[str, ...]) -> None:
        """Put the kept policy's ``files`` (its model and statistics) and its ONNX into the phase folder."""
        kept = self.checkpoint / self.kept
        for name in (*files, f"{self.phase.team}.onnx"):
            if (kept / name).is_file():
                _copy(kept / name, folder / name)


def _copy(source: Path, target: Path) -> None:
    with atomic_path(target) as temporary:
        shutil.copyfile(source, temporary)
