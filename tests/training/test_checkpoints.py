"""A phase's checkpoints: one killed while it is written is never resumed from, one whose parts disagree is skipped,
the kept best policy is the one its checkpoint names; and a phase resumed after a kill at any moment makes the
updates, takes the stop decision and hands on the policy an uninterrupted one would."""
import json
import signal
import subprocess
import sys
import zipfile

import pytest

from pb_pursuit.training import checkpoints, phase, ppo
from pb_pursuit.training.phase import Phase, request_stop, train_phase
from pb_pursuit.training.recipe import from_dict
from pb_pursuit.training.run_dir import RunDirectory
from pb_pursuit.training.validation import Validator


def names(folder):
    return sorted(p.name for p in folder.iterdir())


def model_of(steps):
    """A writer of a model.zip as SB3 saves one, as far as a checkpoint reads it: its step count."""
    def write(folder):
        with zipfile.ZipFile(folder / "model.zip", "w") as archive:
            archive.writestr("data", json.dumps({"num_timesteps": steps}))
    return write


def progress(steps, best=None, validations=()):
    return {"steps": steps, "episodes": {"returns": [], "lengths": [], "outcomes": []},
            "validations": [list(v) for v in validations], "wall_s": 1.0, "stopped_by_rule": False, "best": best}


def test_a_checkpoint_killed_while_it_is_written_is_never_resumed_from(tmp_path):
    checkpoint = tmp_path / "checkpoint"
    checkpoints.save(checkpoint, model_of(256), progress(256))
    script = ("import json, sys, time, zipfile\nfrom pathlib import Path\nfrom pb_pursuit.training import checkpoints\n"
              "def write(folder):\n    with zipfile.ZipFile(folder / 'model.zip', 'w') as archive:\n"
              "        archive.writestr('data', json.dumps({'num_timesteps': 512}))\n"
              "    print(folder, flush=True)\n    time.sleep(60)\n"
              "checkpoints.save(Path(sys.argv[1]), write, json.loads(sys.argv[2]))\n")
    child = subprocess.Popen([sys.executable, "-c", script, str(checkpoint), json.dumps(progress(512))],
                             stdout=subprocess.PIPE, text=True)
    half = child.stdout.readline().strip()  # its model is written, its progress not yet
    child.send_signal(signal.SIGKILL)
    child.wait()
    child.stdout.close()
    assert half and len(names(checkpoint)) == 2
    folder, resumed = checkpoints.latest(checkpoint)
    assert folder == checkpoint / "1" and resumed["steps"] == 256
    assert names(checkpoint) == ["1"]  # the half-made one is gone
    assert checkpoints.save(checkpoint, model_of(512), progress(512)) == checkpoint / "2"
    assert names(checkpoint) == ["2"]


def test_a_save_keeps_the_best_it_names_and_a_resume_drops_one_kept_after_it(tmp_path):
    checkpoint = tmp_path / "checkpoint"
    for name in ("best-0", "best-512"):  # kept by the validator in turn, each whole
        (checkpoint / name).mkdir(parents=True)
        (checkpoint / name / "score.json").write_text("{}")
        checkpoints.save(checkpoint, model_of(512), progress(512, best=name))
    assert names(checkpoint) == ["2", "best-512"]  # best-0 went once no checkpoint named it
    (checkpoint / "best-768").mkdir()  # kept on a path that a kill then discarded
    folder, resumed = checkpoints.latest(checkpoint)
    assert folder == checkpoint / "2" and resumed["best"] == "best-512"
    assert names(checkpoint) == ["2", "best-512"]


@pytest.mark.parametrize("damage, problem", [
    (lambda folder: (folder / "progress.json").unlink(), r"no progress.json"),
    (lambda folder: (folder / "model.zip").unlink(), r"no model.zip"),
    (lambda folder: (folder / "model.zip").write_bytes(b"trunc"), r"not readable: BadZipFile"),
])
def test_a_damaged_checkpoint_is_refused_and_nothing_is_removed(tmp_path, damage, problem):
    """A numbered checkpoint is written whole: one that is incomplete was changed from outside, and resuming past
    it would train the phase again from its start and delete the policy it kept."""
    checkpoint = tmp_path / "checkpoint"
    (checkpoint / "best-256").mkdir(parents=True)
    (checkpoint / "best-256" / "score.json").write_text("{}")
    damage(checkpoints.save(checkpoint, model_of(512), progress(512, best="best-256")))
    with pytest.raises(ValueError, match=rf"checkpoint .*/1 is damaged \({problem}.*restore it"):
        checkpoints.latest(checkpoint)
    assert names(checkpoint) == ["1", "best-256"]


def test_observation_statistics_a_normalising_recipe_needs_are_refused_missing_or_damaged(tmp_path):
    from pb_pursuit.training.run_dir import load_statistics, save_statistics

    path = tmp_path / "normalization.npz"
    assert load_statistics(path) is None  # a recipe that does not normalise has none
    with pytest.raises(ValueError, match="normalization.npz is missing: the recipe normalises"):
        load_statistics(path, required=True)
    path.write_bytes(b"PK\x03\x04trunc")
    with pytest.raises(ValueError, match="normalization.npz is damaged"):
        load_statistics(path)
    save_statistics(path, {"mean": [0.0], "var": [1.0]})
    with pytest.raises(ValueError, match=r"lacks \['count', 'ret_mean'"):
        load_statistics(path)


def earlier_layout(checkpoint, model_steps, progress_steps, best_steps=None, validations=((0, 0.5), (256, 0.7))):
    """A checkpoint as the earlier code wrote it: three files directly in checkpoint/, one at a time."""
    checkpoint.mkdir(parents=True)
    model_of(model_steps)(checkpoint)
    (checkpoint / "normalization.npz").write_bytes(b"statistics")
    (checkpoint / "progress.json").write_text(json.dumps(progress(progress_steps, validations=validations)))
    if best_steps is not None:
        (checkpoint / "best").mkdir()
        (checkpoint / "best" / "score.json").write_text(json.dumps({"steps": best_steps, "score": 0.7}))
    (checkpoint / "validating-chaser.onnx").write_bytes(b"onnx")


def test_a_checkpoint_of_the_earlier_layout_is_resumed_from_when_its_parts_agree(tmp_path):
    checkpoint = tmp_path / "agree" / "checkpoint"
    earlier_layout(checkpoint, 512, 512, best_steps=256)
    folder, resumed = checkpoints.latest(checkpoint)
    assert folder == checkpoint and resumed["steps"] == 512 and resumed["best"] == "best"
    assert names(checkpoint) == ["best", "model.zip", "normalization.npz", "progress.json"]
    checkpoints.save(checkpoint, model_of(768), progress(768, best="best"))  # the first save of the new layout
    assert names(checkpoint) == ["1", "best"]
    # a best/ of a discarded path (validated after the checkpoint, or at no step it lists) is not kept
    for best_steps in (768, 128):
        checkpoint = tmp_path / f"discarded-{best_steps}" / "checkpoint"
        earlier_layout(checkpoint, 512, 512, best_steps=best_steps)
        assert checkpoints.latest(checkpoint)[1]["best"] is None and "best" not in names(checkpoint)


def test_a_checkpoint_of_the_earlier_layout_whose_parts_disagree_is_skipped(tmp_path):
    checkpoint = tmp_path / "checkpoint"
    earlier_layout(checkpoint, 512, 256, best_steps=256)  # a kill after the model, before the progress
    assert checkpoints.latest(checkpoint) is None
    assert names(checkpoint) == []


# ---------------------------------------------------------------------------------------------- a phase resumed
class Killed(BaseException):
    """The process dies here (nothing of it runs after)."""


ROLLOUT = 256  # 2 arenas x 2 chasers x 64 steps


def tiny_phase(tmp_path, budget=4 * ROLLOUT, stop_rule=False, select_best=False, name="S1", every=ROLLOUT,
               lr_schedule="linear", **rule):
    recipe = from_dict({"name": "tiny", "game": {"n_chasers": 2, "velocities": True, "max_steps": 40},
                        "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 128, "n_epochs": 1, "net_arch": [8, 8],
                                "lr_schedule": lr_schedule},
                        "schedule": {"checkpoint_steps": every},
                        "phase": {"validate_every": 2 * ROLLOUT, "validate_episodes": 2, **rule}})
    root = tmp_path / "run"
    run = RunDirectory.open(root) if root.exists() else RunDirectory.create(root, recipe, {})
    return run, recipe, Phase(name, "chaser", "straight", 2, budget, stop_rule=stop_rule, select_best=select_best)


def count_updates(monkeypatch):
    updates = []
    train = ppo.AutocastPPO.train

    def counted(self):
        updates.append(int(self.num_timesteps))
        train(self)

    monkeypatch.setattr(ppo.AutocastPPO, "train", counted)
    return updates


def no_more_learning(monkeypatch):
    def refused(self):
        raise AssertionError(f"trained again at step {self.num_timesteps}")

    monkeypatch.setattr(ppo.AutocastPPO, "train", refused)


def test_a_phase_killed_right_after_a_checkpoint_resumes_with_every_update(tmp_path, monkeypatch):
    run, recipe, spec = tiny_phase(tmp_path)
    updates = count_updates(monkeypatch)
    save = checkpoints.save

    def save_then_die(*args):
        save(*args)
        raise Killed

    monkeypatch.setattr(checkpoints, "save", save_then_die)
    with pytest.raises(Killed):
        train_phase(run, recipe, spec, seed=0)
    monkeypatch.setattr(checkpoints, "save", save)
    record = train_phase(run, recipe, spec, seed=0)
    assert record["steps"] == spec.budget
    assert updates == [ROLLOUT, 2 * ROLLOUT, 3 * ROLLOUT, 4 * ROLLOUT]  # one per rollout, none lost with the kill


@pytest.mark.parametrize("stop", ["budget", "plateau"])
def test_a_phase_killed_after_it_has_learnt_resumes_without_learning_again(tmp_path, monkeypatch, stop):
    # plateau: any two episodes have "not improved" by 1e9, so the rule stops the phase at its second rollout
    rule = {"min_episodes": 1, "window": 1, "min_delta": 1e9} if stop == "plateau" else {}
    run, recipe, spec = tiny_phase(tmp_path, stop_rule=stop == "plateau", every=3 * ROLLOUT, **rule)

    def export_dies(*args, **kwargs):
        raise Killed

    monkeypatch.setattr(ppo, "export_policy", export_dies)  # the export after the learning, minutes in a real run
    with pytest.raises(Killed):
        train_phase(run, recipe, spec, seed=0)
    monkeypatch.undo()
    no_more_learning(monkeypatch)
    record = train_phase(run, recipe, spec, seed=0)
    assert record["stop"] == stop
    assert (record["steps"] == spec.budget) is (stop == "budget")
    assert (run.phase_dir("S1") / "chaser.onnx").is_file()


def scored_by(monkeypatch, scores, exported, die_after=None):
    """Validator.score exports and evaluates as it does, then returns ``scores[steps]``; ``exported[steps]`` gets
    the scored policy's ONNX; the process dies once the policy of step ``die_after`` has been offered."""
    score, offer = Validator.score, Validator.offer

    def scored(self, model, venv):
        score(self, model, venv)
        steps = int(model.num_timesteps)
        exported[steps] = (self.checkpoint / f"validating-{self.phase.team}.onnx").read_bytes()
        return scores[steps]

    def offered(self, model, venv, steps, value, save_learner):
        kept = offer(self, model, venv, steps, value, save_learner)
        if steps == die_after:
            raise Killed
        return kept

    monkeypatch.setattr(Validator, "score", scored)
    monkeypatch.setattr(Validator, "offer", offered)


def test_a_phase_hands_on_the_very_policy_its_record_selects(tmp_path, monkeypatch):
    # a constant learning rate: the linear one is 0 at the last update, which then leaves the policy as it was
    run, recipe, spec = tiny_phase(tmp_path, select_best=True, lr_schedule="constant")
    exported = {}
    scored_by(monkeypatch, {0: 0.1, 2 * ROLLOUT: 0.2, 4 * ROLLOUT: 0.3}, exported)  # the last scores best
    record = train_phase(run, recipe, spec, seed=0)
    assert [steps for steps, _ in record["validations"]] == [0, 2 * ROLLOUT, 4 * ROLLOUT]
    assert record["selected"]["steps"] == 4 * ROLLOUT
    assert (run.phase_dir("S1") / "chaser.onnx").read_bytes() == exported[4 * ROLLOUT]  # scored after its update


def test_a_phase_resumed_after_a_kill_hands_on_a_best_of_its_own_path(tmp_path, monkeypatch):
    run, recipe, spec = tiny_phase(tmp_path, select_best=True)
    first, resumed = {}, {}
    # the first attempt keeps the policy of step 512 as its best, then dies before its next checkpoint
    scored_by(monkeypatch, {0: 0.5, 2 * ROLLOUT: 0.9}, first, die_after=2 * ROLLOUT)
    with pytest.raises(Killed):
        train_phase(run, recipe, spec, seed=0)
    monkeypatch.undo()
    scored_by(monkeypatch, {2 * ROLLOUT: 0.2, 4 * ROLLOUT: 0.2}, resumed)  # from the checkpoint of step 256 on
    record = train_phase(run, recipe, spec, seed=0)
    assert record["validations"] == [[0, 0.5], [2 * ROLLOUT, 0.2], [4 * ROLLOUT, 0.2]]
    assert record["selected"] == {"steps": 0, "score": 0.5, "scenario": "random"}
    assert (run.phase_dir("S1") / "chaser.onnx").read_bytes() == first[0]


def test_a_stop_left_by_a_phase_a_second_signal_interrupted_does_not_stop_the_next(tmp_path):
    run, recipe, spec = tiny_phase(tmp_path, budget=5 * ROLLOUT)

    def two_signals(steps):  # what schedule._interrupt does at a first and a second Ctrl-C
        assert request_stop()
        assert not request_stop()
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_phase(run, recipe, spec, seed=0, on_progress=two_signals)
    assert not phase._learning.is_set()
    run, recipe, spec = tiny_phase(tmp_path, budget=ROLLOUT, name="S2")
    try:
        record = train_phase(run, recipe, spec, seed=0)
    except KeyboardInterrupt as stopped:  # not an interrupt of the test session
        pytest.fail(f"the next phase was stopped by the earlier one's request: {stopped}")
    assert record["steps"] == ROLLOUT
