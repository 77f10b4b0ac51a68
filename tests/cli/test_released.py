"""`pb-pursuit released`: the authors' released models flown in the game under the adapter's default axis
convention against a wrong one, and the sweep's arguments."""
import pytest

from pb_pursuit.cli import main, released
from pb_pursuit.policies.released import DEFAULT_AXES, find_released


def _present():
    try:
        find_released("runner"), find_released("chaser")
    except FileNotFoundError:
        return False
    return True


needs_released = pytest.mark.skipif(not _present(), reason="needs the authors' released ONNX files "
                                    "(../shared/reference/ams-drl-released or $PB_PURSUIT_AMS_DRL_RELEASED)")


@needs_released
def test_default_convention_flies_the_released_runner_to_its_target():
    wrong, right = "+x+y+z", DEFAULT_AXES
    rows = released.sweep("runner", axes=[wrong, right], episodes=4, seed=100)
    assert [r["axes"] for r in rows] == [right, wrong]  # best first
    right, wrong = rows
    assert right["reached"] >= 0.75 and wrong["reached"] == 0.0
    assert right["final distance [m]"] < 0.5 < wrong["final distance [m]"] - 1.0


@needs_released
def test_default_convention_makes_the_released_chasers_close_in():
    right = released.chaser_trial(DEFAULT_AXES, episodes=4, seed=100)
    wrong = released.chaser_trial("+x+y+z", episodes=4, seed=100)
    assert right["closest gap [m]"] < 0.6 * right["start gap [m]"]
    assert right["closest gap [m]"] < wrong["closest gap [m]"] - 0.5
    assert right["captured"] > wrong["captured"]


def test_sweep_rejects_bad_arguments():
    with pytest.raises(ValueError, match="role"):
        released.sweep("pilot")
    with pytest.raises(ValueError, match="episodes"):
        released.sweep("runner", episodes=0)


@needs_released
def test_released_subcommand_prints_the_sweep_and_writes_its_rows(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    assert main(["released", "--role", "runner", "--episodes", "1", "--seed", "100", f"--axes=+x+y+z,{DEFAULT_AXES}",
                 "--json", str(out)]) == 0
    import json

    rows = json.loads(out.read_text())["rows"]
    assert [r["axes"] for r in rows] == [DEFAULT_AXES, "+x+y+z"]
    assert rows[0]["outcomes"] == ["reached"]
    assert "Released runner: 1 episodes per axis convention" in capsys.readouterr().out
