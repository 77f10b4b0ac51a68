"""Recipes: every shipped one loads; a bad key or value is refused with the file and the key named."""
import pytest

from pb_pursuit.training.recipe import from_dict, load_recipe, recipe_names

SHIPPED = ("paper", "quick", "smoke")


def test_shipped_recipes_load_and_extend_the_paper_recipe():
    assert set(SHIPPED) <= set(recipe_names())
    paper, quick = load_recipe("paper"), load_recipe("quick")
    assert (paper.ppo.batch_size, paper.ppo.rollout, paper.ppo.n_epochs, paper.ppo.net_arch) == (1024, 10240, 10,
                                                                                               (512, 512))
    assert (paper.ppo.clip_range, paper.ppo.gae_lambda, paper.ppo.gamma, paper.ppo.learning_rate) == (0.2, 0.95,
                                                                                                    0.99, 3e-4)
    assert (paper.schedule.eta, paper.schedule.k_max, paper.schedule.eval_episodes) == (0.1, 10, 500)
    assert paper.schedule.min_phases == 2 and dict(paper.schedule.imitate) == {"chaser": "lead"}
    assert paper.game_settings["history"] == 2  # what the lead teacher reads
    chaser = paper.ppo_for("chaser")  # the clone's fine-tuning: its motion inputs, little noise, small steps
    assert (chaser.frame_differences, chaser.log_std_init, chaser.learning_rate) == (True, -2.3, 3e-5)
    assert not paper.ppo_for("runner").frame_differences and paper.ppo_for("runner").learning_rate == 3e-4
    # quick overrides only what it names: the rest is the paper's
    assert quick.ppo.net_arch == (64, 64) and quick.ppo.clip_range == paper.ppo.clip_range
    assert {**quick.game_settings, "history": 2} == paper.game_settings  # quick: one frame, as it was timed
    assert quick.game_settings["history"] == 1 and dict(quick.schedule.imitate) == {"chaser": "pursuit"}
    assert quick.schedule.k_max == 2 and not quick.ppo_for("chaser").frame_differences
    cpc = load_recipe("cpc_tp").ppo_for("chaser")  # a fresh LSTM chaser learns with the runner's settings
    assert (cpc.frame_differences, cpc.log_std_init, cpc.learning_rate) == (False, -1.0, 3e-4)


def write(tmp_path, text, name="r.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, named", [
    ("name: x\nppo: {batch_sise: 64}\n", "ppo.batch_sise"),
    ("name: x\nppo: {batch_size: 100, n_envs: 2, n_steps: 128}\n", "ppo.batch_size"),
    ("name: x\nppo: {activation: swish}\n", "ppo.activation"),
    ("name: x\nppo: {net_arch: [64, 0]}\n", "ppo.net_arch"),
    ("name: x\nppo: {learning_rate: .nan}\n", "ppo.learning_rate"),
    ("name: x\nppo: {normalize: 'yes'}\n", "ppo.normalize"),
    ("name: x\nppo: {use_sde: 1}\n", "ppo.use_sde"),
    ("name: x\nppo: {sde_sample_freq: 0}\n", "ppo.sde_sample_freq"),
    ("name: x\nschedule: {eta: 2}\n", "schedule.eta"),
    ("name: x\nschedule: {k_max: true}\n", "schedule.k_max"),
    ("name: x\nschedule: {kind: fixed}\n", "schedule.phases"),
    ("name: x\nschedule: {imitate: pid}\n", "schedule.imitate"),
    ("name: x\nschedule: {k_max: 2, min_phases: 3}\n", "schedule.min_phases"),
    ("name: x\nschedule: {min_phases: 0}\n", "schedule.min_phases"),
    ("name: x\nphase: {select: first}\n", "phase.select"),
    ("name: x\nphase: {validate_episodes: 0}\n", "phase.validate_episodes"),
    ("name: x\nschedule: {imitate: {chaser: released}}\n", "schedule.imitate.chaser"),
    ("name: x\nschedule: {imitate: {chasers: pid}}\n", "schedule.imitate key"),
    ("name: x\nschedule: {imitate: {chaser: pid, 1: pid}}\n", "schedule.imitate key"),
    ("name: x\nschedule: {opponents: {1: pid}}\n", "schedule.opponents key"),
    ("name: x\nschedule: {opponents: pid}\n", "schedule.opponents"),
    ("name: x\nschedule: {opponents: {chaser: pdi}}\n", "schedule.opponents.chaser"),
    ("name: x\nschedule: {opponents: {runner: pid}}\n", "schedule.opponents.runner"),
    ("name: x\nschedule: {opponents: {chaser: ppo}}\n", "schedule.opponents.chaser"),
    ("name: x\nschedule: {kind: fixed, phases: [{team: runner, opponent: pdi}]}\n", "schedule.phases[0].opponent"),
    ("name: x\nschedule: {kind: fixed, phases: [{team: chaser, opponent: pid}]}\n", "schedule.phases[0].opponent"),
    ("name: x\ngame: {velocities: true}\nschedule: {imitate: {chaser: lead}}\n", "schedule.imitate.chaser"),
    ("name: x\nschedule: {imitation_gradient_steps: 0}\n", "schedule.imitation_gradient_steps"),
    ("name: x\nschedule: {imitation_steps: 0}\n", "schedule.imitation_steps"),
    ("name: x\nppo: {recurrent: true}\nschedule: {imitate: {chaser: pid}}\n", "schedule.imitate"),
    ("name: x\nppo: {update_threads: -1}\n", "ppo.update_threads"),
    ("name: x\nppo: {update_precision: float16}\n", "ppo.update_precision"),
    ("name: x\nppo: {update_precision: bfloat16, recurrent: true}\n", "ppo.update_precision"),
    ("name: x\nppo: {update_precision: bfloat16, device: cuda}\n", "ppo.update_precision"),
    ("name: x\ngame: {history: 1}\nppo_chaser: {frame_differences: true}\n", "ppo_chaser.frame_differences"),
    ("name: x\ngame: {history: 2}\nppo: {frame_differences: true, recurrent: true}\n", "ppo.frame_differences"),
    ("name: x\nppo: {frame_differences: 1}\n", "ppo.frame_differences"),
    ("name: x\nppo: {update_normalization: 0}\n", "ppo.update_normalization"),
    ("name: x\nppo_chaser: {update_normalization: false}\n", "ppo_chaser.update_normalization"),
    ("name: x\nppo: {update_normalization: false}\nschedule: {imitate: {chaser: pid}}\n", "ppo.update_normalization"),
    ("name: x\nschedule: {kind: fixed, phases: [{team: pilot}]}\n", "schedule.phases[0].team"),
    ("name: x\nphase: {window: 0}\n", "phase.window"),
    ("name: x\ngame: {n_chaser: 2}\n", "game.n_chaser"),
    ("name: x\ngame: {vmax: -1}\n", "vmax"),
    ("name: x\ngame: {randomization: gale}\n", "randomization"),
    ("name: x\nshaping: {runner: -1}\n", "shaping.runner"),
    ("name: x\nschedul: {}\n", "schedul"),
    ("name: x\nextends: .nan\n", "extends"),
    ("ppo: {}\n", "name"),
    ("name: /tmp/elsewhere\n", "name must be a word"),
    ("name: x\nseed: 1099511627776\n", "seed must be an integer in"),
    ("name: x\nppo: {n_steps: 1000000000000}\n", "ppo.n_steps"),
    ("name: x\nppo: {n_envs: 256, n_steps: 65536}\n", "ppo.n_envs x n_steps"),
    ("name: x\nppo: {n_epochs: 1000000000000}\n", "ppo.n_epochs"),
    ("name: x\nppo: {net_arch: [64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64]}\n",
     "ppo.net_arch must be a list of 1 to 16"),
    ("name: x\nphase: {max_steps: 1000000000000000000000000000000}\n", "phase.max_steps"),
    ("name: x\nschedule: {eval_episodes: 1000000000000000}\n", "schedule.eval_episodes"),
    ("name: x\nppo: 0\n", "ppo must be a mapping"),
])
def test_a_bad_recipe_names_the_file_and_the_key(tmp_path, text, named):
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_recipe(path)
    assert str(path) in str(info.value) and named in str(info.value)


def test_extends_merges_sections_and_refuses_a_circle(tmp_path):
    write(tmp_path, "extends: b.yaml\nname: a\nppo: {n_epochs: 7}\n", "a.yaml")
    write(tmp_path, "extends: paper\nname: b\nppo: {n_envs: 2, n_steps: 512}\n", "b.yaml")
    recipe = load_recipe(tmp_path / "a.yaml")
    assert (recipe.name, recipe.ppo.n_epochs, recipe.ppo.n_envs, recipe.ppo.net_arch) == ("a", 7, 2, (512, 512))
    write(tmp_path, "extends: d.yaml\nname: c\n", "c.yaml")
    write(tmp_path, "extends: c.yaml\nname: d\n", "d.yaml")
    with pytest.raises(ValueError, match="circle"):
        load_recipe(tmp_path / "c.yaml")


def test_a_section_left_empty_keeps_the_parent_s_settings_and_sweep_null_clears_the_sweep(tmp_path):
    write(tmp_path, "extends: smoke\nname: child\nppo:\n  # n_envs: 8\n", "child.yaml")
    assert load_recipe(tmp_path / "child.yaml").ppo == load_recipe("smoke").ppo
    write(tmp_path, "extends: sweep_speed\nname: one\nsweep: null\n", "one.yaml")
    assert load_recipe("sweep_speed").sweep and not load_recipe(tmp_path / "one.yaml").sweep


def test_a_recipe_is_a_yaml_file_or_a_shipped_name():
    with pytest.raises(ValueError, match="paper"):
        load_recipe("papr")


def test_the_chaser_phases_may_learn_with_settings_of_their_own(tmp_path):
    path = write(tmp_path, "extends: smoke\nname: x\nppo_chaser: {use_sde: true, net_arch: [32, 32]}\n")
    recipe = load_recipe(path)
    assert recipe.ppo_for("chaser").use_sde and recipe.ppo_for("chaser").net_arch == (32, 32)
    assert not recipe.ppo_for("runner").use_sde and recipe.ppo_for("runner") == recipe.ppo
    assert from_dict(recipe.as_dict()).ppo_for("chaser") == recipe.ppo_for("chaser")  # what the manifest records
    for text, named in (("ppo_chaser: {gamma: 0.9}\n", "ppo_chaser.gamma"),
                        ("ppo_chaser: {n_epochs: 0}\n", "ppo_chaser.n_epochs")):
        with pytest.raises(ValueError, match=named.replace(".", r"\.")):
            load_recipe(write(tmp_path, "extends: smoke\nname: x\n" + text))


def test_each_team_s_phases_may_end_by_a_rule_of_their_own(tmp_path):
    recipe = load_recipe(write(tmp_path, "extends: smoke\nname: x\nphase_runner: {window: 30, max_steps: 2048}\n"))
    assert (recipe.phase_for("runner").window, recipe.phase_for("runner").max_steps) == (30, 2048)
    assert recipe.phase_for("runner").min_episodes == recipe.phase.min_episodes == 10  # the rest from phase
    assert recipe.phase_for("chaser") == recipe.phase and recipe.phase.window == 5
    assert from_dict(recipe.as_dict()).phase_for("runner") == recipe.phase_for("runner")  # the manifest's copy
    for text, named in (("phase_chaser: {window: 0}\n", "phase_chaser.window"),
                        ("phase_runner: {windw: 3}\n", "phase_runner.windw"),
                        ("phase_runner: {select: first}\n", "phase_runner.select")):
        with pytest.raises(ValueError, match=named.replace(".", r"\.")):
            load_recipe(write(tmp_path, "extends: smoke\nname: x\n" + text))


def test_an_opponent_is_checked_against_the_policies_its_role_can_fly(tmp_path):
    with pytest.raises(ValueError, match=r"schedule.opponents.chaser must be a chaser policy: one of \['lead', 'pid', "
                                         r"'pursuit', 'random'\], a shipped one \(ams, ppo, direct, cpc-tp\) or the "
                                         r"path of a .onnx or .zip file, got 'pdi'"):
        load_recipe(write(tmp_path, "name: x\nschedule: {opponents: {chaser: pdi}}\n"))
    with pytest.raises(ValueError, match=r"schedule.opponents key must be one of \['runner', 'chaser'\], got 1"):
        load_recipe(write(tmp_path, "name: x\nschedule: {opponents: {1: pid}}\n"))
    with pytest.raises(ValueError, match="schedule.opponents.runner: runs/x/runner.onnx is not a file"):
        load_recipe(write(tmp_path, "name: x\nschedule: {opponents: {runner: runs/x/runner.onnx}}\n"))
    # a run's manifest is read elsewhere and later (a resume on another machine): its files are not looked for
    assert from_dict({"name": "x y", "schedule": {"opponents": {"runner": "runs/x/runner.onnx"}}}).name == "x y"
    exported = tmp_path / "runner.onnx"
    exported.write_bytes(b"")  # read when the phase that flies it starts
    recipe = load_recipe(write(tmp_path, f"name: x\nschedule: {{opponents: {{chaser: ams, runner: {exported}}},"
                                         " kind: fixed, phases: [{team: chaser, opponent: apf}]}\n"))
    assert recipe.schedule.opponent("runner") == "ams" and recipe.schedule.opponent("chaser") == str(exported)
