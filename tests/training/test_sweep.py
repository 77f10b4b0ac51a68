"""Sweeps: one run per value, each checked up front, side by side on a process pool, resumable."""
import json

import pytest

from pb_pursuit.training.recipe import load_recipe
from pb_pursuit.training.sweep import run_sweep


def test_a_sweep_recipe_is_one_checked_recipe_per_value(tmp_path):
    variants = load_recipe("sweep_chasers").variants()
    assert [label for label, _ in variants] == [f"n_chasers={n}" for n in (1, 2, 3, 4)]
    assert [v.game_settings["n_chasers"] for _, v in variants] == [1, 2, 3, 4]
    assert all(v.ppo == load_recipe("paper").ppo and not v.sweep for _, v in variants)
    bad = tmp_path / "bad.yaml"
    bad.write_text("extends: smoke\nname: bad\nsweep:\n  game.vmax: [1.0, -2.0]\n")
    with pytest.raises(ValueError, match=r"sweep game.vmax=-2.0.*vmax"):
        load_recipe(bad)
    bad.write_text("extends: smoke\nname: bad\nsweep:\n  gam.vmax: [1.0]\n")
    with pytest.raises(ValueError, match="section.key"):
        load_recipe(bad)
    bad.write_text("extends: smoke\nname: bad\nsweep:\n  game.randomization: [none, null]\n")
    with pytest.raises(ValueError, match=r"randomization=None', 'randomization=none'\] would share one run folder"):
        load_recipe(bad)
    (tmp_path / "laws.yaml").write_text("mass: {rel: 0.1}\n")
    paths = tmp_path / "paths.yaml"
    paths.write_text(f"extends: smoke\nname: paths\nsweep:\n  game.randomization: [none, {tmp_path / 'laws.yaml'}]\n")
    labels = [label for label, _ in load_recipe(paths).variants()]
    assert labels[0] == "randomization=none" and "/" not in labels[1] and labels[1].endswith("_laws.yaml")


def test_a_sweep_trains_every_variant_on_a_pool_and_resumes(tmp_path):
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text("extends: smoke\nname: tiny\nschedule: {cold_start_steps: 256, k_max: 1, eval_episodes: 2}\n"
                      "phase: {max_steps: 512}\nsweep:\n  game.n_chasers: [1, 2]\n")
    out = tmp_path / "sweep"
    results = run_sweep(recipe, out=out, workers=2)
    assert set(results) == {"n_chasers=1", "n_chasers=2"}
    for n in (1, 2):
        manifest = json.loads((out / f"n_chasers={n}" / "manifest.json").read_text())
        assert manifest["finished"] and manifest["recipe"]["game"]["n_chasers"] == n
        assert [p["phase"] for p in manifest["phases"]] == ["S0", "S0+", "S1"]
        assert (out / f"n_chasers={n}" / "report.md").is_file()
    before = (out / "n_chasers=1" / "manifest.json").read_text()
    again = run_sweep(resume=out, workers=1)
    assert set(again) == set(results) and (out / "n_chasers=1" / "manifest.json").read_text() == before
