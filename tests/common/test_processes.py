"""Worker processes start with the modules their callers named already imported by the forkserver, and every
caller's modules count, not only the first caller's."""
import multiprocessing
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif("forkserver" not in multiprocessing.get_all_start_methods(),
                                reason="the platform has no forkserver")

SCRIPT = textwrap.dedent("""
    import sys

    from pb_pursuit.common.processes import worker_context

    def report(queue):
        queue.put(sorted(name for name in ("xml.dom.minidom", "wave") if name in sys.modules))

    if __name__ == "__main__":
        worker_context(*sys.argv[1:2])
        context = worker_context(*sys.argv[2:3])
        queue = context.Queue()
        worker = context.Process(target=report, args=(queue,))
        worker.start()
        print(queue.get(timeout=60))
        worker.join()
""")


@pytest.mark.parametrize("named, loaded", [((), "[]"), (("wave",), "['wave']"),
                                           (("xml.dom.minidom", "wave"), "['wave', 'xml.dom.minidom']")])
def test_a_worker_starts_with_the_modules_named_before_the_server_started(tmp_path, named, loaded):
    script = tmp_path / "start_worker.py"
    script.write_text(SCRIPT)
    result = subprocess.run([sys.executable, str(script), *named], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == loaded
