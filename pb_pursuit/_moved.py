"""Module paths of the flat layout before the layers, kept importing for one release.

``import pb_pursuit.camera`` (and every other old path below) still works: a meta-path finder, consulted only
after the regular import found nothing, warns with a DeprecationWarning naming the new path and hands out the
new module itself, so old and new names are the same objects. The one module that was split,
``pb_pursuit.ams_drl_released`` (the adapter and its trials), becomes a module that finds each name in either
new home, and ``python -m pb_pursuit.ams_drl_released`` still runs its sweep. Remove in 0.3.
"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

MOVED = {
    "pb_pursuit.aerodynamics": "pb_pursuit.core.aerodynamics",
    "pb_pursuit.arena": "pb_pursuit.core.arena",
    "pb_pursuit.assets": "pb_pursuit.common.assets",
    "pb_pursuit.atomic_write": "pb_pursuit.common.atomic_write",
    "pb_pursuit.bench": "pb_pursuit.cli.bench",
    "pb_pursuit.camera": "pb_pursuit.core.camera",
    "pb_pursuit.chaser_vec_env": "pb_pursuit.envs.chaser_vec_env",
    "pb_pursuit.controller": "pb_pursuit.core.controller",
    "pb_pursuit.demo": "pb_pursuit.cli.demo",
    "pb_pursuit.flight_log": "pb_pursuit.sysid.flight_log",
    "pb_pursuit.gym_envs": "pb_pursuit.envs.runner",
    "pb_pursuit.kernel": "pb_pursuit.core.kernel",
    "pb_pursuit.latency": "pb_pursuit.perturb.latency",
    "pb_pursuit.motors": "pb_pursuit.core.motors",
    "pb_pursuit.params": "pb_pursuit.core.params",
    "pb_pursuit.perturbation": "pb_pursuit.perturb.perturbations",
    "pb_pursuit.pilots": "pb_pursuit.envs.pilots",
    "pb_pursuit.policy_files": "pb_pursuit.policies.files",
    "pb_pursuit.randomization": "pb_pursuit.perturb.randomization",
    "pb_pursuit.simulator": "pb_pursuit.core.simulator",
    "pb_pursuit.specs": "pb_pursuit.perturb.settings",
    "pb_pursuit.tables": "pb_pursuit.cli.tables",
    "pb_pursuit.view": "pb_pursuit.cli.view",
    "pb_pursuit.wrappers": "pb_pursuit.envs.wrappers",
}


# old module -> the new modules its names now live in, searched in order
SPLIT = {"pb_pursuit.ams_drl_released": ("pb_pursuit.policies.released", "pb_pursuit.cli.released")}
# what ``python -m OLD`` runs now
RUNNABLE = {"pb_pursuit.ams_drl_released": "import sys\nfrom pb_pursuit.cli import main\n"
                                           "sys.exit(main(['released'] + sys.argv[1:]))\n"}


def _warn(old: str, new: str) -> None:
    warnings.warn(f"{old} has moved to {new}; import it from there (the old path goes in 0.3)", DeprecationWarning,
                  stacklevel=3)


class _SplitLoader(importlib.abc.InspectLoader):
    def create_module(self, spec):
        return None

    def exec_module(self, module) -> None:
        homes = SPLIT[module.__name__]
        _warn(module.__name__, " and ".join(homes))

        def __getattr__(name):
            for home in homes:
                new = importlib.import_module(home)
                if hasattr(new, name):
                    return getattr(new, name)
            raise AttributeError(f"module {module.__name__!r} has no attribute {name!r}")

        module.__getattr__ = __getattr__

    def get_source(self, fullname):
        if fullname not in RUNNABLE:
            raise ImportError(f"{fullname} cannot be run with python -m", name=fullname)
        _warn(fullname, "pb-pursuit released")
        return RUNNABLE[fullname]


class _MovedLoader(importlib.abc.Loader):
    def create_module(self, spec):
        return None  # a placeholder module, replaced in exec_module

    def exec_module(self, module) -> None:
        new = MOVED[module.__name__]
        _warn(module.__name__, new)
        # the import system returns whatever sys.modules holds after exec_module: the new module itself
        sys.modules[module.__name__] = importlib.import_module(new)


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.machinery.ModuleSpec(fullname, _MovedLoader())
        if fullname in SPLIT:
            return importlib.machinery.ModuleSpec(fullname, _SplitLoader())
        return None


def install() -> None:
    """Put the finder at the end of sys.meta_path (once), after the finders of real modules."""
    if not any(isinstance(finder, _MovedFinder) for finder in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
