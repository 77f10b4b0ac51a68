"""No command writes over a file it reads or over another of its outputs, nor under a regular file or onto a
folder: each is refused with exit status 2 before any work, and the input is left as it was."""
import pytest

from pb_pursuit.cli import main


@pytest.fixture
def blocker(tmp_path):
    path = tmp_path / "a_file"
    path.write_text("keep me")
    return path


def test_calibrate_refuses_to_write_its_json_over_the_flight_log(tmp_path, capsys):
    log = tmp_path / "flight.csv"
    log.write_text("t,drone\n")
    assert main(["calibrate", str(log), "--json", str(log), "--out", str(tmp_path / "cal")]) == 2
    assert "is the input" in " ".join(capsys.readouterr().err.split())
    assert log.read_text() == "t,drone\n" and not (tmp_path / "cal").exists()


def test_eval_refuses_to_write_its_json_over_a_policy_it_flies(tmp_path, capsys):
    policy = tmp_path / "runner.onnx"
    policy.write_bytes(b"keep me")
    for spec in (str(policy), f"mlagents:{policy}"):
        assert main(["eval", "--runner", spec, "--chasers", "pid", "--episodes", "2", "--json", str(policy)]) == 2
        assert "is the input" in " ".join(capsys.readouterr().err.split())
        assert policy.read_bytes() == b"keep me"


def test_calibrate_refuses_a_json_that_is_its_own_yaml(tmp_path, capsys):
    log = tmp_path / "flight.csv"
    log.write_text("t,drone\n")
    out = tmp_path / "cal"
    assert main(["calibrate", str(log), "--out", str(out), "--json", str(out / "tello.yaml")]) == 2
    assert "one would overwrite the other" in " ".join(capsys.readouterr().err.split())


@pytest.mark.parametrize("argv", [
    ["demo", "--out", "{blocker}"],
    ["demo", "--json", "{blocker}/x.json"],
    ["view", "--video", "{blocker}/v.mp4"],
    ["view", "--video", "{tmp}"],
    ["eval", "--runner", "apf", "--chasers", "pid", "--json", "{tmp}"],
    ["released", "--json", "{blocker}/rows.json"],
    ["train", "--config", "smoke", "--out", "{blocker}"],
    ["train", "--config", "smoke", "--out", "{blocker}/run"],
    ["ship", "{tmp}", "ams", "--out", "{blocker}"],
])
def test_outputs_under_a_file_or_onto_a_folder_are_refused_before_the_work(tmp_path, blocker, capsys, argv):
    argv = [a.format(blocker=blocker, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    message = " ".join(capsys.readouterr().err.split())
    assert "is a file, not a folder" in message or "is a folder" in message
    assert blocker.read_text() == "keep me"


@pytest.mark.parametrize("target, message", [
    ("", "--json is empty; give the path of a file"),
    ("{tmp}/newdir/", "names a folder; give the path of a file"),
    ("/dev/null", "is not a regular file (a device, a pipe or a socket)"),
    ("{link}", "is a symbolic link: writing would replace the link"),
    ("{blocker}", "exists and does not hold JSON: it would be lost"),
    ("/proc/result.json", "cannot write in /proc"),
    ("{tmp}/" + "a" * 300 + ".json", "File name too long"),
])
def test_a_json_path_that_cannot_take_a_result_is_refused_before_the_work(tmp_path, blocker, capsys, target,
                                                                          message):
    link = tmp_path / "link.json"
    link.symlink_to(blocker)
    target = target.format(tmp=tmp_path, link=link, blocker=blocker)
    assert main(["eval", "--runner", "apf", "--chasers", "pid", "--episodes", "1", "--json", target]) == 2
    assert message in " ".join(capsys.readouterr().err.split())
    assert blocker.read_text() == "keep me" and link.is_symlink() and not (tmp_path / "newdir").exists()


def test_an_empty_json_file_takes_the_result(tmp_path):
    out = tmp_path / "made-by-mktemp"
    out.write_text("")
    assert main(["eval", "--runner", "apf", "--chasers", "pid", "--episodes", "1", "--max-steps", "20",
                 "--json", str(out)]) == 0
    assert '"success_rate"' in out.read_text()


def test_view_refuses_to_write_its_json_over_a_policy_it_flies_by_name(capsys):
    from pb_pursuit.common.assets import shipped_policy_path

    policy = shipped_policy_path("ams", "runner")
    before = policy.read_bytes()
    assert main(["view", "--runner", "ams", "--chasers", "pid", "--json", str(policy)]) == 2
    assert "is the input" in " ".join(capsys.readouterr().err.split())
    assert policy.read_bytes() == before


def test_report_refuses_a_results_file_given_twice(tmp_path, capsys):
    results = tmp_path / "results.jsonl"
    results.write_text("{}\n")
    assert main(["report", str(results), str(tmp_path / "." / "results.jsonl"), "--out", str(tmp_path / "r")]) == 2
    assert "given more than once: its episodes would count twice" in " ".join(capsys.readouterr().err.split())
