"""One phase of the schedule: a team learns against a frozen opponent until the phase rule stops it, with
checkpoints every ``checkpoint_steps`` from which a stopped phase continues.

`Phase` says what to train; `train_phase` does it and returns the phase's record for the manifest (steps,
episodes, wall time, rate, why it stopped). With ``select_best`` the learner is validated as it goes and the
phase hands on its best policy (`pb_pursuit.training.validation`). The learner's files land in the phase's directory
(`pb_pursuit.training.run_dir`): the model, its observation statistics, its ONNX export and its episodes.

Checkpoints (`pb_pursuit.training.checkpoints`) and validations are taken at the start of a rollout, after PPO's
update on the one before: what they save or score has learnt from every step it counts, so a resumed phase makes
the updates an uninterrupted one makes. A checkpoint holds the stop rule's decision, and one is saved when the phase
has learnt (and again after its last validation), so that a phase resumed after that goes straight on to what
is left: its last validation, its export and, in the schedule, its evaluation.
"""
from __future__ import annotations

import dataclasses
import logging
import threading
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from pb_pursuit.policies.files import save_sb3
from pb_pursuit.training import checkpoints, ppo, team_envs
from pb_pursuit.training.imitation import imitate
from pb_pursuit.training.recipe import Recipe
from pb_pursuit.training.run_dir import (
    MODEL,
    STATISTICS,
    RunDirectory,
    load_statistics,
    save_episodes,
    save_statistics,
)
from pb_pursuit.training.stopping import plateaued
from pb_pursuit.training.validation import Validator

log = logging.getLogger(__name__)
EPISODES = "episodes.npz"
_learning = threading.Event()  # a phase's learner is collecting and updating
_stop = threading.Event()  # a stop signal asked that phase to stop


def request_stop() -> bool:
    """Ask the phase that is learning to stop at its next step, save a checkpoint and raise KeyboardInterrupt.
    Returns False when no phase is learning or a stop was already asked: the caller should interrupt at once.
    A KeyboardInterrupt raised inside SB3's rollout instead could leave a SubprocVecEnv's pipes mid-message,
    and closing it would then wait forever."""
    if _learning.is_set() and not _stop.is_set():
        _stop.set()
        return True
    return False


@dataclasses.dataclass(frozen=True)
class Phase:
    name: str  # "S0", "S1", ...
    team: str  # "runner" or "chaser"
    opponent: str | None  # the frozen other side's policy spec (None: the runner alone)
    n_chasers: int
    budget: int  # env steps at most
    stop_rule: bool  # whether the plateau rule may end it before its budget
    warm_from: str | None = None  # the phase directory of the team's last policy
    select_best: bool = False  # hand on the policy that did best on the validation episodes, not the last


class _PhaseCallback(BaseCallback):
    """Collects the finished episodes and, at the start of each rollout (after the update on the one before),
    stops the phase when its rule says so, validates the learner every ``validate_every`` steps and saves a
    checkpoint every ``every`` steps; ``on_progress(steps)`` is told as steps go by."""

    def __init__(self, save, recipe: Recipe, phase: Phase, episodes: dict, every: int, on_progress=None,
                 validate=None, validations: list | None = None, stopped_by_rule: bool = False):
        super().__init__()
        self.save, self.rule, self.phase = save, recipe.phase_for(phase.team), phase
        self.episodes, self.every, self.on_progress = episodes, every, on_progress
        self.validate, self.validations = validate, validations if validations is not None else []
        self.next_save = self.next_validation = None
        self.stopped_by_rule = stopped_by_rule  # the rule ended the learning: the next step stops it

    def _on_training_start(self):
        self.next_save = self.num_timesteps + self.every
        self._reported = self.num_timesteps
        if self.validate is not None:
            if not self.validations:  # the policy the phase starts from
                self.validate()
            self.next_validation = self.validations[-1][0] + self.rule.validate_every

    def _on_step(self) -> bool:
        if self.stopped_by_rule or _stop.is_set():
            return False
        for info in self.locals["infos"]:
            episode = info.get("episode")
            if episode is not None:
                self.episodes["returns"].append(float(episode["r"]))
                self.episodes["lengths"].append(int(episode["l"]))
                self.episodes["outcomes"].append(str(info.get("outcome", "")))
        if self.on_progress is not None and self.num_timesteps - self._reported >= 1000:
            self.on_progress(self.num_timesteps - self._reported)
            self._reported = self.num_timesteps
        return True

    def _on_rollout_start(self) -> None:
        rule = self.rule
        if self.phase.stop_rule and plateaued(self.episodes["returns"], rule.window, rule.min_episodes,
                                              rule.min_delta):
            self.stopped_by_rule = True  # saved with the checkpoint the phase saves once it has learnt
            return
        if self.validate is not None and self.num_timesteps >= self.next_validation:
            self.validate()
            self.next_validation = self.num_timesteps + rule.validate_every
        if self.num_timesteps >= self.next_save:
            self.save()
            self.next_save = self.num_timesteps + self.every


def train_phase(run: RunDirectory, recipe: Recipe, phase: Phase, seed: int, on_progress=None) -> dict:
    """Train ``phase`` (continuing its latest checkpoint if one exists) and return its manifest record."""
    folder, checkpoint = run.phase_dir(phase.name), run.checkpoint_dir(phase.name)
    contract = contract_of(recipe, phase.team, phase.n_chasers)
    saved, progress = checkpoints.latest(checkpoint) or (None, {})
    venv = _team_venv(recipe, phase, seed + 1000 * int(phase.name[1:]))
    try:
        model, venv = _learner(run, recipe, phase, venv, saved, seed)
        episodes = progress.get("episodes") or {"returns": [], "lengths": [], "outcomes": []}
        validations = progress.get("validations", [])
        wall_before = progress.get("wall_s", 0.0)
        started = time.monotonic()
        validator = Validator(recipe, phase, checkpoint, contract, progress.get("best")) if phase.select_best \
            else None

        def save():
            checkpoints.save(checkpoint, lambda target: _save_learner(target, model, venv, contract),
                             {"steps": int(model.num_timesteps), "episodes": episodes, "validations": validations,
                              "wall_s": wall_before + time.monotonic() - started,
                              "stopped_by_rule": callback.stopped_by_rule,
                              "best": None if validator is None else validator.kept})

        def validate():
            steps = int(model.num_timesteps)
            score = validator.score(model, venv)
            validations.append([steps, round(score, 4)])
            kept = validator.offer(model, venv, steps, score, _save_learner)
            log.info("phase %s: validation at %d steps: %.3f%s", phase.name, steps, score, " (best)" if kept else "")

        callback = _PhaseCallback(save, recipe, phase, episodes, recipe.schedule.checkpoint_steps, on_progress,
                                  validate if validator else None, validations, progress.get("stopped_by_rule", False))
        remaining = phase.budget - int(model.num_timesteps)
        if remaining > 0 and not callback.stopped_by_rule:
            _stop.clear()  # a stop asked of an earlier phase of this process, which a second signal cut short
            _learning.set()
            try:
                model.learn(remaining, callback=[callback, ppo.StageThreads(recipe.ppo_for(phase.team))],
                            reset_num_timesteps=False, tb_log_name=phase.name, progress_bar=False)
            finally:
                _learning.clear()
            save()  # stopped or learnt: a resume goes on from here
            if _stop.is_set():
                raise KeyboardInterrupt(f"{phase.name} stopped at step {model.num_timesteps}, checkpoint saved")
        if validator is not None and (validator.kept is None or validations[-1][0] != int(model.num_timesteps)):
            validate()  # the last policy, scored like the others
            save()
        wall = wall_before + time.monotonic() - started
        if validator is None:
            _save_learner(folder, model, venv, contract)
            ppo.export_policy(model, folder / f"{phase.team}.onnx", team_envs.statistics_of(venv), **contract)
        else:
            validator.hand_on(folder, (MODEL, STATISTICS))  # the very policy `selected` names, last or not
        selected = None if validator is None else validator.best()
        save_episodes(folder / EPISODES, **episodes)
    finally:
        venv.close()
    steps = int(model.num_timesteps)
    return {"phase": phase.name, "team": phase.team, "opponent": phase.opponent, "n_chasers": phase.n_chasers,
            "steps": steps, "episodes": len(episodes["returns"]), "wall_s": round(wall, 1),
            "steps_per_s": round(steps / wall, 1) if wall > 0 else None,
            "stop": "plateau" if callback.stopped_by_rule else "budget",
            "policy": str((folder / f"{phase.team}.onnx").relative_to(run.root)),
            **({} if validator is None else {"validations": validations, "selected": selected})}


def _team_venv(recipe, phase: Phase, seed: int):
    if phase.team == "runner":
        venv = team_envs.runner_venv(recipe, phase.opponent, phase.n_chasers, seed)
    else:
        venv = team_envs.chaser_venv(recipe, phase.opponent, phase.n_chasers, seed)
    return venv


def _learner(run, recipe, phase: Phase, venv, checkpoint: Path | None, seed: int):
    """The phase's learner and its (normalised) env: from the checkpoint folder, warm-started from the team's last
    phase (widened when the observation grew), or fresh (cloned from a scripted policy first when the recipe's
    ``schedule.imitate`` names one for the team). With ``update_normalization: false`` the observation and
    return statistics then stay as they are for the whole phase."""
    settings = recipe.ppo_for(phase.team)
    ppo.use_threads(settings)
    if checkpoint is not None:
        venv = team_envs.normalized(venv, recipe, load_statistics(checkpoint / STATISTICS, recipe.ppo.normalize),
                                    training=settings.update_normalization)
        model = _load(settings, checkpoint / MODEL, venv)
    elif phase.warm_from is not None:
        model, venv = warm_learner(recipe, run.root / phase.warm_from, venv, seed, str(run.root / "tensorboard"),
                                   team=phase.team)
    else:
        venv = team_envs.normalized(venv, recipe)
        model = ppo.build_model(settings, venv, seed, tensorboard_log=str(run.root / "tensorboard"),
                                game=recipe.game_settings)
        teacher = dict(recipe.schedule.imitate).get(phase.team)
        if teacher is not None:
            fit = imitate(model, venv, teacher, phase.team, phase.n_chasers, recipe.game_settings,
                          recipe.schedule.imitation_steps, seed, recipe.schedule.imitation_gradient_steps)
            log.info("phase %s: the %s starts from a clone of %r (%s)", phase.name, phase.team, teacher, fit)
        if isinstance(venv, VecNormalize):  # the clone's statistics are its teacher's rollouts'
            venv.training = settings.update_normalization
    return model, venv


def warm_learner(recipe: Recipe, source: Path, venv, seed: int, tensorboard_log: str | None = None,
                 team: str = "runner"):
    """A new learner of ``team`` for ``venv`` holding the policy and observation statistics saved in the phase
    folder ``source``, its input layer widened (new inputs at zero weight) when ``venv``'s observations are
    wider; returns (model, normalised venv)."""
    settings = recipe.ppo_for(team)
    statistics = load_statistics(source / STATISTICS, recipe.ppo.normalize)
    previous = _load(settings, source / MODEL, None)
    old_width, new_width = previous.observation_space.shape[0], venv.observation_space.shape[0]
    weights = None  # where the old network's inputs go in the new one's, when the observations are wider
    if old_width != new_width:
        history = int(recipe.game_settings.get("history", 1))
        if statistics is not None:
            index = ppo.input_index(old_width, new_width, history, keep=3)
            statistics = ppo.widen_statistics(statistics, index, new_width)
        weights = ppo.network_input_index(old_width, new_width, history, settings.frame_differences)
    venv = team_envs.normalized(venv, recipe, statistics, training=settings.update_normalization)
    model = ppo.build_model(settings, venv, seed, tensorboard_log=tensorboard_log, game=recipe.game_settings)
    ppo.warm_start(model, previous.policy.state_dict(), weights)
    return model, venv


def _load(settings, path: Path, venv):
    """An SB3 zip of this run; the schedule-dependent objects are rebuilt from its ``settings``, not unpickled."""
    custom = {"learning_rate": ppo.learning_rate(settings), "lr_schedule": ppo.learning_rate(settings),
              "clip_range": settings.clip_range}
    if settings.recurrent:
        from sb3_contrib import RecurrentPPO

        from pb_pursuit.training.recurrent import SegmentedLstmPolicy

        custom["policy_class"] = SegmentedLstmPolicy  # a checkpoint saved with sb3-contrib's own class too
        return RecurrentPPO.load(path, env=venv, device=settings.device, custom_objects=custom)
    model = ppo.AutocastPPO.load(path, env=venv, device=settings.device, custom_objects=custom)
    ppo.set_update_precision(model, settings)
    return model


def _save_learner(folder: Path, model, venv, contract: dict) -> None:
    """The model (with its contract and observation statistics inside, `save_sb3`) and the statistics."""
    statistics = team_envs.statistics_of(venv)
    save_sb3(model, folder / MODEL, normalization=statistics, **contract)
    save_statistics(folder / STATISTICS, statistics)


def contract_of(recipe: Recipe, team: str, n_chasers: int) -> dict:
    """The policy contract of ``team``'s policies in ``recipe``'s game (what the exports and zips record)."""
    settings = recipe.game_settings
    return {"role": team, "n_chasers": n_chasers, "frame": settings.get("frame", "yaw"),
            "velocities": bool(settings.get("velocities", False)), "history": int(settings.get("history", 1))}
