"""The schedule end to end on the smoke recipe: the phases of Algorithm 1 in order, every file of the run
directory, policies that fly in `eval`; a run killed with SIGKILL resumes to the same phases; SIGTERM and
Ctrl-C stop a learning phase with a checkpoint."""
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from pb_pursuit.cli import main
from pb_pursuit.eval import evaluate
from pb_pursuit.policies import load
from pb_pursuit.training import ppo, schedule
from pb_pursuit.training.recipe import load_recipe
from pb_pursuit.training.report import FIGURES, write_report
from pb_pursuit.training.run_dir import RunDirectory, load_episodes
from pb_pursuit.training.schedule import train
from pb_pursuit.training.ship import ship

PHASES = ["S0", "S0+", "S1"]


def saved_steps(checkpoint):
    """The steps of the newest checkpoint in ``checkpoint`` (a folder a running phase writes), or None."""
    while True:
        numbered = sorted((p for p in checkpoint.glob("*/progress.json") if p.parent.name.isdigit()),
                          key=lambda p: int(p.parent.name))
        try:
            return json.loads(numbered[-1].read_text())["steps"] if numbered else None
        except FileNotFoundError:  # replaced by a newer one as it was read
            continue


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    return train("smoke", out=tmp_path_factory.mktemp("runs") / "smoke")


def test_the_smoke_run_trains_s0_then_the_chasers(smoke_run):
    manifest = smoke_run.manifest
    assert [p["phase"] for p in manifest["phases"]] == PHASES
    assert [p["team"] for p in manifest["phases"]] == ["runner", "runner", "chaser"]
    s0, widened, s1 = manifest["phases"]
    recipe = smoke_run.recipe
    assert s0["steps"] == recipe.schedule.cold_start_steps and s0["n_chasers"] == 0
    assert s1["steps"] == recipe.phase.max_steps and s1["stop"] == "budget"
    assert s1["opponent"].endswith("phases/S0+/runner.onnx")  # the chasers meet the runner of S0
    for record in (s0, s1):
        assert 0.0 <= record["sr_runner"] <= 1.0 and record["sr_runner"] + record["sr_chaser"] == pytest.approx(1)
        assert record["eval"]["episodes"] == recipe.schedule.eval_episodes
    assert manifest["finished"] and manifest["stop"] == "k_max"
    assert s1["commit"] and s1["commit"] != "unknown"  # which code trained the phase
    # the chasers were validated at the start, every 512 steps and at the end, and the best was handed on
    assert [steps for steps, _ in s1["validations"]] == [0, 512, 1024]
    assert s1["selected"]["score"] == max(score for _, score in s1["validations"])
    assert manifest["environment"]["velocities"] is True and manifest["environment"]["dynamics"] == "tello"
    episodes = load_episodes(smoke_run.phase_dir("S1") / "episodes.npz")
    assert len(episodes["returns"]) == s1["episodes"] > 0
    assert not any(smoke_run.root.rglob("checkpoint"))  # finished phases keep no checkpoint
    assert not any(smoke_run.root.rglob("*.tmp*"))


def test_the_run_s_policies_load_by_path_and_fly_in_eval(smoke_run):
    runner, chaser = smoke_run.root / "runner.onnx", smoke_run.root / "chaser.onnx"
    assert load(runner, role="runner").velocities and load(chaser, role="chaser").n_chasers == 2
    result = evaluate(str(runner), str(chaser), episodes=2, scenario="paper-test", velocities=True, max_steps=60)
    assert result["episodes"] == 2 and sum(result["counts"].values()) == 2


def test_resuming_a_finished_run_trains_nothing(smoke_run):
    before = json.dumps(smoke_run.manifest, sort_keys=True)
    again = train(resume=smoke_run.root)
    assert json.dumps(again.manifest, sort_keys=True) == before


def test_a_run_killed_mid_phase_resumes_to_the_same_phases(tmp_path):
    root = tmp_path / "killed"
    command = [sys.executable, "-m", "pb_pursuit.cli", "train", "--config", "smoke", "--out", str(root)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:  # kill once S1 has a checkpoint (mid-phase)
            if saved_steps(root / "phases" / "S1" / "checkpoint") or process.poll() is not None:
                break
            time.sleep(0.05)
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    killed = RunDirectory.open(root)
    assert not killed.manifest["finished"], "the run finished before it could be killed; slow the smoke recipe"
    assert [p["phase"] for p in killed.manifest["phases"]] == ["S0", "S0+"]
    s0_policy = (root / "phases" / "S0" / "runner.onnx").read_bytes()
    resumed = train(resume=root)
    assert [p["phase"] for p in resumed.manifest["phases"]] == PHASES
    assert resumed.manifest["phases"][2]["steps"] == resumed.recipe.phase.max_steps
    assert (root / "phases" / "S0" / "runner.onnx").read_bytes() == s0_policy  # S0 was not trained again
    assert resumed.manifest["finished"] and load(root / "chaser.onnx", role="chaser").role == "chaser"


def _as_from_a_terminal():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_mid_phase_saves_a_checkpoint_and_ends_every_process(tmp_path, signum):
    recipe = tmp_path / "long.yaml"  # an S0 that would run for many minutes, in worker processes
    recipe.write_text("extends: smoke\nname: long\nschedule:\n  cold_start_steps: 10000000\n")
    root = tmp_path / "stopped"
    command = [sys.executable, "-m", "pb_pursuit.cli", "train", "--config", str(recipe), "--out", str(root)]
    # SIGINT handled as under a terminal: a test run started in the background (&) hands it down ignored
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True, preexec_fn=_as_from_a_terminal)
    checkpoint = root / "phases" / "S0" / "checkpoint"
    try:
        deadline = time.monotonic() + 240
        while saved_steps(checkpoint) is None and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # mid-rollout, past the first checkpoint
        before = saved_steps(checkpoint)
        # SIGTERM as `kill` sends it, to the trainer alone; Ctrl-C as a terminal sends it, to the whole group
        os.kill(process.pid, signum) if signum == signal.SIGTERM else os.killpg(process.pid, signum)
        output, _ = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130 and "continue with" in output
    assert saved_steps(checkpoint) > before  # saved where it stopped
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:  # no worker outlives it
        try:
            os.killpg(process.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("processes of the stopped run are still alive")
    assert not RunDirectory.open(root).manifest["phases"]


def test_train_needs_a_recipe_or_a_run(tmp_path):
    with pytest.raises(ValueError, match="either"):
        train()
    with pytest.raises(ValueError, match="not a training run"):
        train(resume=tmp_path)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "keep.txt").write_text("data")
    with pytest.raises(ValueError, match="not empty"):
        train("smoke", out=tmp_path / "x")
    assert (tmp_path / "x" / "keep.txt").read_text() == "data"


def test_a_recurrent_fixed_schedule_trains_and_its_lstm_policies_fly(tmp_path):
    recipe = tmp_path / "tiny_cpc.yaml"
    recipe.write_text("extends: cpc_tp\nname: tiny_cpc\ngame: {max_steps: 60, history: 3, randomization: none,"
                      " latency: none}\nppo: {n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 1, lstm_hidden: 8,"
                      " net_arch: [8]}\nschedule: {cold_start_steps: 128, eval_episodes: 2, eval_scenario: random,"
                      " checkpoint_steps: 128}\nphase: {max_steps: 256}\n")
    run = train(recipe, out=tmp_path / "run")
    phases = run.manifest["phases"]
    assert [(p["phase"], p["team"], p["opponent"]) for p in phases] == [
        ("S0", "runner", None), ("S0+", "runner", None), ("S1", "chaser", "straight"), ("S2", "runner", "pid")]
    runner, chaser = load(run.root / "runner.onnx", role="runner"), load(run.root / "chaser.onnx", role="chaser")
    assert runner.state_size == chaser.state_size == 8 and runner.history == 3
    result = evaluate(str(run.root / "runner.onnx"), str(run.root / "chaser.onnx"), episodes=2, history=3,
                      max_steps=40)
    assert sum(result["counts"].values()) == 2
    folder = ship(run.root, "cpc-tp", destination=tmp_path / "shipped", episodes=1)  # its model card flies it
    card = (folder / "README.md").read_text()
    assert "The schedule ended: done." in card and "| straight | 1 |" in card and "| pid | 1 |" in card
    assert load(str(folder / "runner.onnx"), role="runner").state_size == 8


def test_a_shipped_run_loads_by_name_with_its_card(smoke_run, tmp_path):
    folder = ship(smoke_run.root, "ams", destination=tmp_path, episodes=3)
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["README.md", "manifest.json", "runner.onnx", "chaser.onnx", *FIGURES.values()])
    assert (folder / "chaser.onnx").read_bytes() == (smoke_run.root / "chaser.onnx").read_bytes()
    card = (folder / "README.md").read_text()
    assert card.startswith("# `ams`: the runner and chaser policies\n")
    assert "The schedule ended: k_max." in card and f"`{smoke_run.manifest['commit']}`" in card
    assert " on `random` (|sr_r - sr_c| = " in card  # where the eta test was scored: the smoke recipe's scenario
    for opponent in ("random", "pid", "pursuit", "straight", "apf"):
        assert f"| {opponent} | 3 |" in card  # each policy against each baseline of its role
    assert "`pb-pursuit eval --runner ams --chasers pid --episodes 3 --scenario paper-test" in card
    policy = load(str(folder / "runner.onnx"), role="runner")
    assert policy.velocities and policy.n_chasers == 2
    # shipping again, from the command line, replaces it whole
    assert main(["ship", str(smoke_run.root), "ams", "--out", str(tmp_path), "--episodes", "1"]) == 0
    assert "| pid | 1 |" in (folder / "README.md").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ams"]


def test_shipping_refuses_an_unfinished_run_unless_asked(smoke_run, tmp_path):
    manifest = json.loads((smoke_run.root / "manifest.json").read_text())
    unfinished = tmp_path / "run"
    shutil.copytree(smoke_run.root, unfinished)
    manifest.update(finished=False, stop=None)
    (unfinished / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="has not finished its schedule .*--unfinished"):
        ship(unfinished, "ams", destination=tmp_path / "policies", episodes=1)
    assert not (tmp_path / "policies" / "ams").exists()
    with pytest.raises(ValueError, match="name must be one of"):
        ship(unfinished, "../evil", destination=tmp_path / "policies", episodes=1)
    folder = ship(unfinished, "ppo", destination=tmp_path / "policies", unfinished=True, episodes=1)
    assert "**Not converged: a snapshot of a schedule still in progress** (last finished phase S1)" in \
        (folder / "README.md").read_text()
    shutil.copytree(smoke_run.root, tmp_path / "policies" / "direct")  # a training run where a policy would go
    listing = sorted(p.relative_to(tmp_path) for p in (tmp_path / "policies").rglob("*"))
    with pytest.raises(ValueError, match=r"direct exists and is not a shipped policy \(it holds \[.*shipping "
                                         r"would delete it"):
        ship(unfinished, "direct", destination=tmp_path / "policies", unfinished=True, episodes=1)
    assert sorted(p.relative_to(tmp_path) for p in (tmp_path / "policies").rglob("*")) == listing


def test_a_run_adopts_another_run_s_cold_start(smoke_run, tmp_path):
    root = tmp_path / "adopted"
    adopted = train("smoke", out=root, cold_start_from=smoke_run.root)
    phases = adopted.manifest["phases"]
    assert [p["phase"] for p in phases] == PHASES and adopted.manifest["finished"]
    for name in ("S0", "S0+"):  # the same records and policies, marked as copied; S0 was not trained again
        record = adopted.finished(name)
        assert record["copied_from"] == str(smoke_run.root)
        assert {k: v for k, v in record.items() if k != "copied_from"} == smoke_run.finished(name)
    assert (root / "phases/S0/runner.onnx").read_bytes() == (smoke_run.root / "phases/S0/runner.onnx").read_bytes()
    assert adopted.finished("S1")["opponent"] == str(root / "phases/S0+/runner.onnx")  # S1 met the adopted S0+
    other = tmp_path / "other.yaml"
    other.write_text("extends: smoke\nname: other\nseed: 3\nshaping: {runner: 10.0}\n")
    with pytest.raises(ValueError, match="differ in shaping, seed"):
        train(str(other), out=tmp_path / "refused", cold_start_from=smoke_run.root)
    assert not (tmp_path / "refused").exists()  # refused before anything was written
    with pytest.raises(ValueError, match="goes with a new run"):
        train(resume=root, cold_start_from=smoke_run.root)


def test_a_run_that_has_adopted_its_cold_start_resumes_without_the_run_it_came_from(smoke_run, tmp_path):
    source, root = tmp_path / "source", tmp_path / "adopting"
    shutil.copytree(smoke_run.root, source)
    run = RunDirectory.create(root, load_recipe("smoke"), environment={})
    run.manifest["cold_start_from"] = str(source)
    run.save_manifest()
    schedule._adopt_cold_start(run, RunDirectory.open(source))  # what the first train() call did before a stop
    shutil.rmtree(source)  # moved away or never committed with the run
    resumed = train(resume=root)
    assert [p["phase"] for p in resumed.manifest["phases"]] == PHASES and resumed.manifest["finished"]
    assert resumed.finished("S0")["copied_from"] == str(source)


def test_a_phase_hands_on_its_best_validated_policy_not_its_last(tmp_path, monkeypatch):
    from pb_pursuit.training.validation import Validator

    exported, original = {}, Validator.score

    def score(self, model, venv):  # the real export and evaluation, then a score that falls as the phase learns
        original(self, model, venv)
        steps = int(model.num_timesteps)
        exported[steps] = (self.checkpoint / f"validating-{self.phase.team}.onnx").read_bytes()
        return 1.0 - steps / 10_000

    monkeypatch.setattr(Validator, "score", score)
    run = train("smoke", out=tmp_path / "run")
    s1 = run.finished("S1")
    assert s1["selected"] == {"steps": 0, "score": 1.0, "scenario": "random"} and sorted(exported) == [0, 512, 1024]
    handed_on = (run.root / "phases/S1/chaser.onnx").read_bytes()
    assert handed_on == exported[0] != exported[1024]  # the starting policy, though training went on
    assert (run.root / "chaser.onnx").read_bytes() == handed_on


def test_an_amended_run_ends_its_remaining_phases_by_the_new_rule(smoke_run, tmp_path):
    root = tmp_path / "amended"
    run = RunDirectory.create(root, load_recipe("smoke"), environment={})
    run.manifest["cold_start_from"] = str(smoke_run.root)  # S0 taken over: only S1 trains here
    run.save_manifest()
    before = (root / "manifest.json").read_bytes()
    for amend, named in (({"ppo.learning_rate": 1e-3}, "SECTION.KEY with SECTION one of phase"),
                         ({"phase_chaser.windw": 3}, "phase_chaser.windw"),
                         ({"phase_chaser.max_steps": 0}, "phase_chaser.max_steps"),
                         ({"phase": 3}, "SECTION.KEY"),
                         ({"schedule.k_max": 3}, "or schedule.eval_scenario"),
                         ({"schedule.eval_scenario": "moon"}, "schedule.eval_scenario")):
        with pytest.raises(ValueError, match=named):
            train(resume=root, amend=amend)
        assert (root / "manifest.json").read_bytes() == before  # nothing half-applied
    amendment = {"phase_chaser.max_steps": 1536, "phase.validate_every": 1024, "schedule.eval_scenario": "paper-test"}
    amended = train(resume=root, amend=amendment)
    s1 = amended.finished("S1")  # rollouts of 512 steps: 2 envs x 128 steps x 2 chasers
    assert s1["steps"] == 1536 and s1["stop"] == "budget"  # the smoke recipe's budget is 1024
    assert [steps for steps, _ in s1["validations"]] == [0, 1024, 1536]  # the smoke recipe's: every 512
    assert s1["eval"]["scenario"] == s1["selected"]["scenario"] == "paper-test"  # the smoke recipe's: random
    assert amended.manifest["amendments"] == [
        {"after_phase": None, "set": amendment, "commit": s1["commit"],
         "was": {"phase_chaser.max_steps": None, "phase.validate_every": 512, "schedule.eval_scenario": "random"}}]
    assert amended.recipe.phase_for("chaser").max_steps == 1536 and amended.recipe.phase_for("runner").max_steps == 1024
    write_report(amended)
    report = (root / "report.md").read_text()
    assert "amended after the start: `phase_chaser.max_steps` None -> 1536" in report
    s0_row, s1_row = (line for line in report.splitlines() if line.startswith(("| S0 |", "| S1 |")))
    assert s0_row.endswith("| random |") and s1_row.endswith("| paper-test |")  # each phase where it was scored
    with pytest.raises(ValueError, match="has finished"):
        train(resume=root, amend={"phase.window": 3})
    with pytest.raises(ValueError, match="goes with a resumed run"):
        train("smoke", out=tmp_path / "new", amend={"phase.window": 3})


def test_a_bfloat16_update_this_cpu_would_emulate_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setattr(ppo, "bfloat16_speedup", lambda: 1 / 30)  # a CPU without bfloat16 instructions
    for section in ("ppo", "ppo_chaser"):
        recipe = tmp_path / f"{section}.yaml"
        recipe.write_text(f"name: bf16\nextends: smoke\n{section}: {{update_precision: bfloat16}}\n")
        with pytest.raises(ValueError, match=rf"^{section}.update_precision: bfloat16 needs a CPU with bfloat16 "
                                             r"matrix instructions .* 30x slower than in float32"):
            train(recipe, out=tmp_path / section)
        assert not (tmp_path / section).exists()
    # a run begun in bfloat16 on another machine resumes here once amended to float32
    root = tmp_path / "moved"
    RunDirectory.create(root, load_recipe(tmp_path / "ppo.yaml"), environment={})
    with pytest.raises(ValueError, match=r"--amend ppo.update_precision=float32\)$"):
        train(resume=root)
    RunDirectory.open(root).amend({"ppo.update_precision": "float32"})
    ppo.check_update_precision(RunDirectory.open(root).recipe.ppo)  # no longer refused
    monkeypatch.setattr(ppo, "bfloat16_speedup", lambda: 2.5)  # a CPU with them
    ppo.check_update_precision(load_recipe(tmp_path / "ppo.yaml").ppo)


def test_an_amendment_this_cpu_would_emulate_is_refused_before_the_manifest_changes(tmp_path, monkeypatch):
    monkeypatch.setattr(ppo, "bfloat16_speedup", lambda: 1 / 30)  # a CPU without bfloat16 instructions
    root = tmp_path / "run"
    RunDirectory.create(root, load_recipe("smoke"), environment={})
    before = (root / "manifest.json").read_bytes()
    for key in ("ppo.update_precision", "ppo_chaser.update_precision"):
        with pytest.raises(ValueError, match=rf"^cannot amend the run in .*: {key}: bfloat16 needs a CPU"):
            train(resume=root, amend={key: "bfloat16"})
        assert (root / "manifest.json").read_bytes() == before  # the refused amendment is not recorded


def test_a_kept_policy_is_scored_again_when_the_validation_scenario_was_amended(smoke_run, tmp_path):
    from pb_pursuit.training.phase import Phase
    from pb_pursuit.training.validation import VALIDATION_SEED, Validator, evaluation_game

    kept = tmp_path / "checkpoint/best"
    kept.mkdir(parents=True)
    shutil.copyfile(smoke_run.root / "phases/S1/chaser.onnx", kept / "chaser.onnx")
    (kept / "score.json").write_text(json.dumps({"steps": 512, "score": 0.123}))  # scored before scenarios were kept
    runner = str(smoke_run.root / "phases/S0+/runner.onnx")
    phase = Phase("S1", "chaser", runner, 2, 1024, stop_rule=True, select_best=True)
    for scenario in ("random", "paper-test"):
        recipe = smoke_run.recipe
        recipe = dataclasses.replace(recipe, schedule=dataclasses.replace(recipe.schedule, eval_scenario=scenario))
        validator = Validator(recipe, phase, tmp_path / "checkpoint", contract={}, kept="best")
        dynamics, game = evaluation_game(recipe)
        measured = evaluate(runner, str(kept / "chaser.onnx"), validator.episodes, scenario=scenario, n_chasers=2,
                            dynamics=dynamics, seed=VALIDATION_SEED, **game)
        best = validator.rescore_kept()
        assert best == {"steps": 512, "score": 1.0 - measured["success_rate"], "scenario": scenario}
        assert json.loads((kept / "score.json").read_text()) == best  # a kept score now says where it was measured
        marked = {**best, "score": -1.0}  # a score that no evaluation gives: it survives only if nothing re-scores
        (kept / "score.json").write_text(json.dumps(marked))
        assert validator.rescore_kept() == marked  # already scored on this scenario: kept as it is


def test_a_start_killed_while_writing_its_manifest_does_not_block_the_folder(tmp_path):
    root = tmp_path / "run"
    root.mkdir()
    (root / "manifest.999999999-abcd.tmp.json").write_text("{")  # a writer that no longer runs left it
    RunDirectory.create(root, load_recipe("smoke"), environment={})
    assert sorted(p.name for p in root.iterdir()) == ["manifest.json"]
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="exists and is not empty"):  # what is not an orphan stays refused
        RunDirectory.create(tmp_path / "other", load_recipe("smoke"), environment={})


@pytest.mark.parametrize("damage, message", [
    (lambda m: m.pop("recipe"), "its recipe is not a mapping"),
    (lambda m: m.pop("finished"), "its finished is not true or false"),
    (lambda m: m.update(phases="S0"), "its phases are not a list"),
    (lambda m: m["phases"].append({}), "its phase 3 lacks a name or a team"),
    (lambda m: m["recipe"]["ppo"].update(n_envs=-3), "manifest.json: its recipe: ppo.n_envs must be"),
])
def test_a_damaged_manifest_is_refused_naming_it_and_nothing_changes(smoke_run, tmp_path, capsys, damage, message):
    damaged = tmp_path / "run"
    shutil.copytree(smoke_run.root, damaged)
    manifest = json.loads((damaged / "manifest.json").read_text())
    manifest["finished"] = False  # a run that would resume
    damage(manifest)
    (damaged / "manifest.json").write_text(json.dumps(manifest))
    listing = {p: p.stat().st_mtime_ns for p in damaged.rglob("*")}
    commands = [["train", "--resume", str(damaged)]]
    if "its recipe:" not in message:  # a manifest ship cannot read (an unfinished run it refuses anyway)
        commands.append(["ship", str(damaged), "ams", "--out", str(tmp_path / "x")])
    for command in commands:
        assert main(command) == 2
        assert message in " ".join(capsys.readouterr().err.split())
    assert {p: p.stat().st_mtime_ns for p in damaged.rglob("*")} == listing and not (tmp_path / "x").exists()
