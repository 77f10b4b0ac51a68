"""Every Python block of the README and of docs/ runs as a script, as a new user would copy it into a file:
in a fresh folder whose placeholders (an SB3 model at runs/x/runner.zip, a calibration at runs/cal/tello.yaml)
a fixture has made real."""
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def python_blocks() -> list:
    return [pytest.param(match.group(1), id=f"{page.relative_to(ROOT)}:{k}") for page in PAGES
            for k, match in enumerate(BLOCK.finditer(page.read_text(encoding="utf-8")))]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A folder holding what the examples name: runs/x/runner.zip and runs/cal/tello.yaml."""
    from stable_baselines3 import PPO

    import pb_pursuit  # noqa: F401  (registers the envs)
    from pb_pursuit import TelloParams
    from pb_pursuit.sysid import calibrate, fly_commands, write_calibration

    folder = tmp_path_factory.mktemp("docs")
    (folder / "runs" / "x").mkdir(parents=True)
    import gymnasium as gym

    env = gym.make("pb_pursuit/RunnerNav-v0", max_steps=20)
    PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, device="cpu", seed=0).learn(32).save(
        folder / "runs" / "x" / "runner.zip")
    env.close()
    t = np.arange(0, 6, 1 / 48)
    cmd = np.zeros((len(t), 4))
    cmd[:, 0] = 0.5 * np.sign(np.sin(2 * t))
    write_calibration(calibrate(fly_commands(TelloParams.from_urdf(), t, cmd)), folder / "runs" / "cal" / "tello.yaml")
    return folder


def _released_present() -> bool:
    from pb_pursuit.policies.released import find_released

    try:
        find_released("runner")
    except FileNotFoundError:
        return False
    return True


@pytest.mark.parametrize("code", python_blocks())
def test_python_block_runs_as_a_script(code, workdir, request):
    if "find_released" in code and not _released_present():
        pytest.skip("needs the authors' released ONNX files")
    script = workdir / f"{re.sub(r'[^a-z0-9]+', '_', request.node.callspec.id.lower())}.py"
    script.write_text(code, encoding="utf-8")
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("DISPLAY", None)
    done = subprocess.run([sys.executable, script.name], cwd=workdir, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, f"{script.name} failed:\n{done.stderr[-3000:]}"
    assert "has moved to" not in done.stderr, f"{script.name} uses an old module path:\n{done.stderr[-3000:]}"


def test_every_page_has_blocks_and_links_resolve():
    assert len(python_blocks()) >= 8
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for link in re.findall(r"\]\((docs/[^)#]+)", readme):
        assert (ROOT / link).is_file(), link
    for page in PAGES[1:]:
        assert f"({page.relative_to(ROOT).as_posix()}" in readme, f"the README does not link {page.name}"
