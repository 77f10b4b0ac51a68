"""Command-line arguments however wrong: every subcommand answers a bad value with exit status 2 and a message,
before any work and without a traceback (hypothesis picks the option and the value, derandomized)."""
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pb_pursuit.cli import main

BAD_COUNTS = ["0", "-3", "abc", "nan", "1.5", "", "1e999", "--", "1" + "0" * 30]  # the last: a slip, not a run
# (the valid base command, the option whose every value in BAD_COUNTS is refused)
CASES = [
    (["eval", "--runner", "apf", "--chasers", "pid", "--max-steps", "5"], "--episodes"),
    (["eval", "--runner", "apf", "--chasers", "pid", "--episodes", "1", "--max-steps", "5"], "--workers"),
    (["eval", "--runner", "apf", "--chasers", "pid", "--episodes", "1"], "--max-steps"),
    (["bench", "--repeats", "1", "--episodes", "1"], "--steps"),
    (["bench", "--steps", "10", "--episodes", "1"], "--repeats"),
    (["train", "--config", "smoke"], "--workers"),
    (["released", "--episodes", "1"], "--episodes"),
    (["view", "--max-steps", "5", "--video", "v.mp4"], "--every"),
    (["view", "--video", "v.mp4"], "--max-steps"),
    (["fly", "--twin", "--config", "sim2real/configs/flightday.yaml"], "--episodes"),
]


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=st.sampled_from(CASES), value=st.sampled_from(BAD_COUNTS))
def test_a_bad_count_is_refused_with_status_2(bounded_memory, tmp_path, monkeypatch, capsys, case, value):
    monkeypatch.chdir(tmp_path)
    base, option = case
    argv = [a if a != "sim2real/configs/flightday.yaml" else str(CONFIG) for a in base] + [f"{option}={value}"]
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's own refusal (a value that is not a number at all)
        code = exit_.code
    captured = capsys.readouterr()
    assert code == 2, (argv, captured.out[-300:], captured.err[-300:])
    assert captured.err.strip() and "Traceback" not in captured.err
    assert not list(tmp_path.iterdir())  # nothing written


CONFIG = __import__("pathlib").Path(__file__).resolve().parents[2] / "sim2real" / "configs" / "flightday.yaml"


@pytest.mark.parametrize("argv", [["eval", "--runner", "nope", "--chasers", "pid"], ["train", "--config", "papr"],
                                  ["train", "--resume", "nowhere"], ["calibrate", "missing.csv"],
                                  ["fly", "--config", "missing.yaml"], ["bench", "--drones", "1"],
                                  ["ship", "nowhere", "ams"],
                                  ["train", "--config", "smoke", "--cold-start-from", "nowhere"],
                                  ["train", "--resume", "nowhere", "--cold-start-from", "nowhere"],
                                  ["train", "--config", "smoke", "--amend", "phase.window=3"],
                                  ["train", "--resume", "nowhere", "--amend", "phase.window"],
                                  ["train", "--resume", "nowhere", "--amend", "phase.window=[3]"],
                                  ["train", "--resume", "nowhere", "--amend", "phase.window=3",
                                   "--amend", "phase.window=4"]])
def test_bad_names_and_paths_are_refused_with_status_2(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert capsys.readouterr().err.strip()
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("argv", [["eval", "--runner", "apf", "--chasers", "pid", "--seed", str(2**40)],
                                  ["bench", "--drones", str(10**6)],
                                  ["released", "--seed", str(2**40)],
                                  ["fly", "--twin", "--config", str(CONFIG), "--seed", str(2**40)]])
def test_seeds_and_sizes_beyond_their_bounds_are_refused_before_any_work(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert "must be an integer in" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def _ml_agents_named(path, obs_shape):
    """An ONNX file with the released models' input and output names, obs_0 of ``obs_shape``."""
    import onnx
    from onnx import TensorProto, helper

    graph = helper.make_graph([helper.make_node("Identity", ["obs_0"], ["continuous_actions"])], "g",
                              [helper.make_tensor_value_info("obs_0", TensorProto.FLOAT, obs_shape)],
                              [helper.make_tensor_value_info("continuous_actions", TensorProto.FLOAT, obs_shape)])
    onnx.save(helper.make_model(graph), path)
    return path


@pytest.mark.parametrize("make", ["garbage", "rank 1", "no chasers in the report"])
def test_damaged_policy_files_and_summaries_are_one_line_and_status_2(tmp_path, monkeypatch, capsys, make):
    monkeypatch.chdir(tmp_path)
    if make == "garbage":
        (tmp_path / "bad.onnx").write_bytes(b"\x08\x96\x01 not a model")
        argv = ["eval", "--runner", "mlagents:bad.onnx", "--chasers", "pid", "--episodes", "1"]
    elif make == "rank 1":
        _ml_agents_named(tmp_path / "bad.onnx", [9])
        argv = ["eval", "--runner", "bad.onnx", "--chasers", "pid", "--episodes", "1"]
    else:
        assert main(["eval", "--runner", "straight", "--chasers", "pid", "--n-chasers", "0", "--episodes", "1",
                     "--json", "solo.json"]) == 0
        capsys.readouterr()
        argv = ["report", "solo.json", "--out", "report"]
    before = sorted(tmp_path.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() and "Traceback" not in err
    assert sorted(tmp_path.iterdir()) == before  # nothing written


def test_a_chaser_spec_is_checked_with_no_chaser_to_fly_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["eval", "--runner", "straight", "--chasers", "no-such-policy", "--n-chasers", "0",
                 "--episodes", "1"]) == 2
    assert "unknown policy 'no-such-policy'" in capsys.readouterr().err


def test_json_never_overwrites_a_policy_given_by_name(tmp_path, monkeypatch, capsys):
    released = tmp_path / "released"
    released.mkdir()
    for role in ("runner", "chaser"):
        (released / f"{role}.onnx").write_bytes(b"keep me")
    monkeypatch.setenv("PB_PURSUIT_AMS_DRL_RELEASED", str(released))
    assert main(["eval", "--runner", "released", "--chasers", "pid", "--episodes", "1", "--json",
                 str(released / "runner.onnx")]) == 2
    assert "is the input" in " ".join(capsys.readouterr().err.split())
    assert (released / "runner.onnx").read_bytes() == b"keep me"
