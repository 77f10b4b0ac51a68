"""atomic_write: a target is replaced whole or left as it was, on the disk before its name moves, and no temporary
file outlives its block; a folder appears with all its files or not at all."""
import json
import os
import threading

import pytest

from pb_pursuit.common.atomic_write import atomic_folder, atomic_path, write_bytes, write_json, write_text


def names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_write_text_creates_the_folders_and_the_target_only(tmp_path):
    target = tmp_path / "a" / "b" / "notes.txt"
    assert write_text(target, "héllo\n") == target
    assert target.read_text(encoding="utf-8") == "héllo\n"
    assert names(target.parent) == ["notes.txt"]


def test_an_existing_target_is_replaced(tmp_path):
    target = tmp_path / "data.bin"
    target.write_bytes(b"old contents, longer than the new ones")
    with atomic_path(target) as temporary:
        assert temporary != target and temporary.parent == target.parent
        temporary.write_bytes(b"new")
        assert target.read_bytes().startswith(b"old")  # nothing reaches the target before the block ends
    assert target.read_bytes() == b"new"
    assert names(tmp_path) == ["data.bin"]


def test_a_failure_mid_write_keeps_the_old_target_and_removes_the_temporary_file(tmp_path):
    target = tmp_path / "tello.yaml"
    target.write_text("mass: 0.08\n")
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_path(target) as temporary:
            temporary.write_text("mass: 0.0")  # half a file
            raise RuntimeError("disk full")
    assert target.read_text() == "mass: 0.08\n"
    assert names(tmp_path) == ["tello.yaml"]


def test_an_interrupted_first_write_leaves_no_file_at_all(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "log.csv") as temporary:
            temporary.write_text("t,drone\n")
            raise KeyboardInterrupt
    assert names(tmp_path) == []


def test_the_temporary_name_keeps_the_suffix_so_writers_that_choose_by_suffix_work(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(2, 2))
    fig.gca().plot([0, 1], [1, 0])
    try:
        for name, magic in (("plot.png", b"\x89PNG"), ("plot.pdf", b"%PDF")):
            with atomic_path(tmp_path / name) as temporary:
                assert temporary.suffix == (tmp_path / name).suffix and temporary.name != name
                fig.savefig(temporary)  # no format= given: matplotlib reads it from the suffix
            assert (tmp_path / name).read_bytes().startswith(magic)
    finally:
        plt.close(fig)
    assert names(tmp_path) == ["plot.pdf", "plot.png"]


def test_two_writers_of_one_target_get_distinct_temporary_files_and_the_last_rename_wins(tmp_path):
    target = tmp_path / "result.json"
    with atomic_path(target) as first:
        first.write_text("first")
        with atomic_path(target) as second:
            assert second != first
            second.write_text("second")
        assert target.read_text() == "second" and first.read_text() == "first"
    assert target.read_text() == "first"
    assert names(tmp_path) == ["result.json"]


def test_concurrent_writers_each_rename_a_whole_file(tmp_path):
    target, n = tmp_path / "shared.txt", 8
    contents = [f"writer {i} ".encode() * (5000 + 100 * i) for i in range(n)]
    all_inside, errors = threading.Barrier(n), []

    def writer(data):
        try:
            with atomic_path(target) as temporary:
                temporary.write_bytes(data)
                all_inside.wait(timeout=10)  # every writer has written its temporary file before any renames
        except Exception as exc:  # noqa: BLE001 - collected and asserted below
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(data,)) for data in contents]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    assert target.read_bytes() in contents
    assert names(tmp_path) == ["shared.txt"]


def test_the_target_gets_the_mode_of_a_plainly_written_file(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert write_bytes(tmp_path / "atomic.txt", b"x").stat().st_mode == plain.stat().st_mode


def test_write_json_writes_indented_json_and_refuses_what_json_cannot_encode(tmp_path):
    target = tmp_path / "out" / "summary.json"
    data = {"outcome": "captured", "steps": 412, "distance [m]": 0.25, "rows": [{"a": 1}]}
    write_json(target, data)
    assert json.loads(target.read_text()) == data
    assert target.read_text() == json.dumps(data, indent=2)
    with pytest.raises(TypeError, match="not JSON serializable"):
        write_json(target, {"bad": object()})
    assert json.loads(target.read_text()) == data
    assert names(target.parent) == ["summary.json"]


def test_bad_targets_are_refused_before_any_file_is_made(tmp_path):
    with pytest.raises(TypeError, match="target must be a str or os.PathLike.*None"):
        with atomic_path(None):
            pass
    with pytest.raises(ValueError, match="target must be a file path, got the folder"):
        write_text(tmp_path, "x")
    assert names(tmp_path) == []


def test_a_killed_writers_temporary_is_removed_by_the_next_write(tmp_path):
    """SIGKILL during a write leaves the temporary beside the target; the next write of it removes it, and never
    one of a writer still running."""
    target = tmp_path / "frame.png"
    script = ("import sys, time\nfrom pb_pursuit.common.atomic_write import atomic_path\n"
              "with atomic_path(sys.argv[1]) as t:\n    t.write_bytes(b'half')\n    print(t, flush=True)\n"
              "    time.sleep(60)\n")
    orphan, pid = _killed_while_writing(script, target)
    assert orphan.exists() and orphan.name.startswith(f"frame.{pid}-") and orphan.name.endswith(".tmp.png")
    with atomic_path(target) as live:  # a writer of this process, still running: its file is left alone
        live.write_bytes(b"x")
        write_text(target, "whole")
        assert live.exists()
    assert not orphan.exists() and target.read_text() == "x"  # the outer writer renamed last
    assert names(tmp_path) == ["frame.png"]


def _record_syncs(monkeypatch, events):
    """Record each fsync (by the inode it flushed) and each rename, in order."""
    fsync, replace, rename = os.fsync, os.replace, os.rename

    def spied_fsync(fd):
        events.append(("fsync", os.fstat(fd).st_ino))
        fsync(fd)

    def spied_rename(real, name):
        def move(source, destination):
            events.append((name, os.stat(source).st_ino))
            real(source, destination)
        return move

    monkeypatch.setattr(os, "fsync", spied_fsync)
    monkeypatch.setattr(os, "replace", spied_rename(replace, "replace"))
    monkeypatch.setattr(os, "rename", spied_rename(rename, "rename"))


def test_a_write_is_on_the_disk_before_its_rename_and_the_rename_after_it(tmp_path, monkeypatch):
    target = tmp_path / "progress.json"
    target.write_text("old")
    events = []
    _record_syncs(monkeypatch, events)
    write_json(target, {"steps": 512})
    written, folder = target.stat().st_ino, tmp_path.stat().st_ino
    assert events == [("fsync", written), ("replace", written), ("fsync", folder)]


def test_a_folder_appears_with_all_its_files_or_not_at_all(tmp_path):
    target = tmp_path / "checkpoint" / "3"
    with pytest.raises(KeyboardInterrupt):
        with atomic_folder(target) as folder:
            write_bytes(folder / "model.zip", b"model")
            assert not target.exists()  # nothing under the real name while it is written
            raise KeyboardInterrupt  # before progress.json
    assert names(target.parent) == []
    with atomic_folder(target) as folder:
        write_bytes(folder / "model.zip", b"model")
        write_json(folder / "progress.json", {"steps": 512})
    assert names(target) == ["model.zip", "progress.json"] and names(target.parent) == ["3"]
    assert target.stat().st_mode == (tmp_path / "checkpoint").stat().st_mode  # a plainly made folder's mode
    with pytest.raises(FileExistsError, match="3 exists"):
        with atomic_folder(target) as folder:
            write_bytes(folder / "model.zip", b"other")
    assert (target / "model.zip").read_bytes() == b"model" and names(target.parent) == ["3"]


def test_a_folder_is_on_the_disk_before_its_rename_and_the_rename_after_it(tmp_path, monkeypatch):
    target = tmp_path / "best-512"
    events = []
    _record_syncs(monkeypatch, events)
    with atomic_folder(target) as folder:
        write_bytes(folder / "score.json", b"{}")
        events.clear()  # the file's own flushes: the test above
    assert events == [("fsync", target.stat().st_ino), ("rename", target.stat().st_ino),
                      ("fsync", tmp_path.stat().st_ino)]


def test_a_killed_writers_temporary_folder_is_removed_by_the_next_write(tmp_path):
    target = tmp_path / "7"
    script = ("import sys, time\nfrom pb_pursuit.common.atomic_write import atomic_folder\n"
              "with atomic_folder(sys.argv[1]) as t:\n    (t / 'model.zip').write_bytes(b'half')\n"
              "    print(t, flush=True)\n    time.sleep(60)\n")
    orphan, pid = _killed_while_writing(script, target)
    assert orphan.is_dir() and orphan.name.startswith(f"7.{pid}-") and not target.exists()
    with atomic_folder(target) as folder:
        write_bytes(folder / "model.zip", b"whole")
    assert names(tmp_path) == ["7"] and (target / "model.zip").read_bytes() == b"whole"


def _killed_while_writing(script: str, target) -> tuple:
    """(the temporary it printed, its pid) of a child running ``script`` on ``target``, killed with SIGKILL once it
    has printed where it writes."""
    import signal
    import subprocess
    import sys
    from pathlib import Path

    child = subprocess.Popen([sys.executable, "-c", script, str(target)], stdout=subprocess.PIPE, text=True)
    orphan = Path(child.stdout.readline().strip())
    os.kill(child.pid, signal.SIGKILL)
    child.wait()
    child.stdout.close()
    return orphan, child.pid
