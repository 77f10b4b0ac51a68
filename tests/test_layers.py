"""The package's layers and its public surface: imports point one way (every import statement, at module level or
inside a function), policies load without PyBullet or numba, the top level is lazy, and the old module paths
still import, with a DeprecationWarning naming the new one."""
import ast
import importlib
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Each layer may import only itself and the layers before it; packages in one tuple are independent siblings.
LAYERS = (
    ("pb_pursuit.common",),
    ("pb_pursuit.core",),
    ("pb_pursuit.game",),
    ("pb_pursuit.policies",),
    ("pb_pursuit.perturb",),
    ("pb_pursuit.envs",),
    ("pb_pursuit.sysid",),
    ("pb_pursuit.eval",),
    ("pb_pursuit.training", "pb_pursuit.sim2real"),
    ("pb_pursuit.cli",),
)
# The top level (pb_pursuit/__init__.py, pursuit_evasion_v0, _moved) re-exports: above every layer.
FACADE_RANK = len(LAYERS)
# Where each installed package's files are in the checkout (setup's package_dir).
SOURCES = {"pb_pursuit": ROOT / "pb_pursuit", "pb_pursuit.training": ROOT / "training",
           "pb_pursuit.sim2real": ROOT / "sim2real"}
# What the lower layers must never need: a flight laptop runs policies without the simulator.
NO_SIMULATOR = ("pb_pursuit.common", "pb_pursuit.policies")
SIMULATOR_MODULES = ("pybullet", "numba", "pettingzoo")


def package_sources() -> dict[str, str]:
    """{module name: source} of every module of the installed package, from the checkout; a package's name
    (its ``__init__.py``) is listed in PACKAGES too."""
    sources = {}
    for package, folder in SOURCES.items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
                PACKAGES.add(".".join([package] + parts))
            name = ".".join([package] + parts)
            if name.startswith(("pb_pursuit.training", "pb_pursuit.sim2real")) and package == "pb_pursuit":
                continue
            sources[name] = path.read_text(encoding="utf-8")
    return sources


PACKAGES: set = set()  # the modules that are packages (their relative imports start at themselves)


def imported_modules(name: str, source: str, known: set) -> list[tuple[str, int]]:
    """(module, line) of every pb_pursuit module or external top-level package that ``source`` imports."""
    is_package = name in PACKAGES
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".") if is_package else name.split(".")[:-1]
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                child = f"{base}.{alias.name}"
                found.append((child if child in known else base, node.lineno))
    return found


def rank(module: str) -> tuple[int, str] | None:
    """(layer index, layer package) of a pb_pursuit module; the facade for the top level; None for data (urdf)."""
    for index, layer in enumerate(LAYERS):
        for package in layer:
            if module == package or module.startswith(package + "."):
                return index, package
    if module.startswith("pb_pursuit.urdf"):
        return None
    return FACADE_RANK, "pb_pursuit"


def loaded_with(name: str, imports: dict) -> set:
    """Every pb_pursuit module that importing ``name`` runs: what it imports, their parent packages, and so on."""
    seen, todo = set(), [name]
    while todo:
        module = todo.pop()
        parts = module.split(".")
        for k in range(1, len(parts) + 1):
            step = ".".join(parts[:k])
            if step in imports and step not in seen:
                seen.add(step)
                todo.extend(m for m, _ in imports[step] if m.split(".")[0] == "pb_pursuit")
    return seen


def violations(sources: dict[str, str]) -> list[str]:
    """Every import that runs against the layers, as 'file:line: importer imports imported (why)'."""
    known = set(sources)
    imports = {name: imported_modules(name, source, known) for name, source in sources.items()}
    found = []
    for name in sorted(sources):
        mine = rank(name)
        if mine is None:
            continue
        if any(name == p or name.startswith(p + ".") for p in NO_SIMULATOR):
            for module in sorted(loaded_with(name, imports)):
                for imported, line in imports[module]:
                    if imported.split(".")[0] in SIMULATOR_MODULES:
                        found.append(f"{name}:{line}: loads {imported} through {module} (this layer must load "
                                     f"without the simulator)")
        for imported, line in imports[name]:
            top = imported.split(".")[0]
            if top != "pb_pursuit":
                continue
            theirs = rank(imported)
            if theirs is None or mine[0] == FACADE_RANK:
                continue
            if theirs[0] > mine[0]:
                found.append(f"{name}:{line}: imports {imported}, a higher layer ({theirs[1]} above {mine[1]})")
            elif theirs[0] == mine[0] and theirs[1] != mine[1]:
                found.append(f"{name}:{line}: imports {imported}, an independent sibling of {mine[1]}")
    return found


def test_imports_point_one_way():
    sources = package_sources()
    assert {"pb_pursuit.core.simulator", "pb_pursuit.policies", "pb_pursuit.training", "pb_pursuit.sim2real",
            "pb_pursuit.cli.bench"} <= set(sources)
    assert violations(sources) == []


@pytest.mark.parametrize("importer, source, broken", [
    ("pb_pursuit.core.kernel", "from pb_pursuit.envs.runner import RunnerEnv", "a higher layer"),
    ("pb_pursuit.game.config", "def f():\n    from pb_pursuit import policies\n", "a higher layer"),
    ("pb_pursuit.policies.files", "import numba", "without the simulator"),
    ("pb_pursuit.policies.baselines", "from pb_pursuit.common import vocabulary\nimport pb_pursuit.core.kernel",
     "loads numba through pb_pursuit.core"),
    ("pb_pursuit.training", "from ..cli import main", "a higher layer"),
    ("pb_pursuit.training", "from pb_pursuit.sim2real import twin", "independent sibling"),
    ("pb_pursuit.perturb.latency", "from ..envs import wrappers", "a higher layer"),
    ("pb_pursuit.sysid.fit", "import pb_pursuit", "a higher layer"),
])
def test_the_contract_catches_an_arrow_that_runs_back_up(importer, source, broken):
    sources = package_sources()
    sources[importer] = source
    found = violations(sources)
    assert found and all(broken in line for line in found), found
    assert any(line.startswith(f"{importer}:") for line in found)


def _imported_after(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint(sorted(m for m in "
                          f"{SIMULATOR_MODULES!r} if m in sys.modules))"], check=True, capture_output=True,
                         text=True, cwd=ROOT).stdout
    return ast.literal_eval(out.strip().splitlines()[-1])


def test_loading_a_policy_needs_neither_pybullet_nor_numba(tmp_path):
    assert _imported_after("import pb_pursuit") == []
    assert _imported_after("import pb_pursuit.policies as p\n"
                           "print(p.load('random', role='runner').act([[0.0] * 9]))") == []
    onnx_file = tmp_path / "runner.onnx"
    _zero_runner_onnx(onnx_file)
    assert _imported_after(f"import pb_pursuit.policies as p\nprint(p.load({str(onnx_file)!r}, role='runner', "
                           f"n_chasers=2).act([[1.0] * 9]))") == []
    assert _imported_after("from pb_pursuit.cli import build_parser\nbuild_parser()") == []
    assert _imported_after("from pb_pursuit import Simulator") == ["numba", "pybullet"]


def _zero_runner_onnx(path):
    """A runner policy file that answers zero velocity: obs (batch, 9) @ zeros (9, 4)."""
    import numpy as np
    import onnx
    from onnx import helper, numpy_helper

    from pb_pursuit.policies.files import export_metadata, save_onnx

    weights = numpy_helper.from_array(np.zeros((9, 4), np.float32), "w")
    graph = helper.make_graph([helper.make_node("MatMul", ["obs", "w"], ["actions"])], "zero",
                              [helper.make_tensor_value_info("obs", onnx.TensorProto.FLOAT, ["batch", 9])],
                              [helper.make_tensor_value_info("actions", onnx.TensorProto.FLOAT, ["batch", 4])],
                              [weights])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    save_onnx(export_metadata(model, role="runner", n_chasers=2, act_dim=4, frame="yaw", obs_dim=9), path)


def test_old_module_paths_still_import_and_name_the_new_one():
    from pb_pursuit._moved import MOVED

    for old, new in MOVED.items():
        sys.modules.pop(old, None)
        with pytest.warns(DeprecationWarning, match=new.replace(".", r"\.")):
            module = importlib.import_module(old)
        assert module is importlib.import_module(new)
    sys.modules.pop("pb_pursuit.chaser_vec_env")
    with pytest.warns(DeprecationWarning):
        from pb_pursuit.chaser_vec_env import ChaserVecEnv
    from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv as moved

    assert ChaserVecEnv is moved


def test_the_split_released_module_finds_each_name_in_its_new_home_and_still_runs():
    from pb_pursuit.cli import released as trials
    from pb_pursuit.policies import released as adapter

    sys.modules.pop("pb_pursuit.ams_drl_released", None)
    with pytest.warns(DeprecationWarning, match=r"pb_pursuit\.policies\.released and pb_pursuit\.cli\.released"):
        from pb_pursuit.ams_drl_released import ReleasedPolicy, runner_trial, sweep
    assert (ReleasedPolicy, runner_trial, sweep) == (adapter.ReleasedPolicy, trials.runner_trial, trials.sweep)
    with pytest.raises(ImportError):
        from pb_pursuit.ams_drl_released import no_such_name  # noqa: F401
    shown = subprocess.run([sys.executable, "-m", "pb_pursuit.ams_drl_released", "--help"], capture_output=True,
                           text=True, cwd=ROOT)
    assert shown.returncode == 0 and "--axes" in shown.stdout and "--episodes" in shown.stdout


def test_the_public_names_import_from_their_new_homes_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        import gymnasium as gym

        import pb_pursuit
        from pb_pursuit import Simulator, TelloParams, pursuit_evasion_v0
        from pb_pursuit.core.camera import Camera
        from pb_pursuit.envs.chaser_vec_env import ChaserVecEnv
        from pb_pursuit.policies import load

        assert pb_pursuit.Simulator is Simulator and TelloParams.from_urdf().mass > 0
        assert {"env", "parallel_env", "raw_env"} <= set(pursuit_evasion_v0.__all__)
        assert "Version History" in pursuit_evasion_v0.__doc__
        assert {"pb_pursuit/Runner-v0", "pb_pursuit/RunnerNav-v0"} <= set(gym.registry)
        assert callable(load) and Camera.overlooking().width == 320 and ChaserVecEnv.__module__.endswith("vec_env")
    with pytest.raises(AttributeError, match="no attribute 'Simulater'"):
        pb_pursuit.Simulater  # noqa: B018
