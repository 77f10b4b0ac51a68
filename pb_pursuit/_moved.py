"""Module paths of the flat layout before the layers, kept importing for one release.

``import pb_pursuit.camera`` (and every other old path below) still works: a meta-path finder, consulted only
after the regular import found nothing, warns with a DeprecationWarning naming the new path and hands out the
new module itself, so old and new names are the same objects. Remove in 0.3.
"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

MOVED = {
    "pb_pursuit.aerodynamics": "pb_pursuit.core.aerodynamics",
    "pb_pursuit.ams_drl_released": "pb_pursuit.policies.released",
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


class _MovedLoader(importlib.abc.Loader):
    def create_module(self, spec):
        return None  # a placeholder module, replaced in exec_module

    def exec_module(self, module) -> None:
        new = MOVED[module.__name__]
        warnings.warn(f"{module.__name__} has moved to {new}; import it from there (the old path goes in 0.3)",
                      DeprecationWarning, stacklevel=2)
        # the import system returns whatever sys.modules holds after exec_module: the new module itself
        sys.modules[module.__name__] = importlib.import_module(new)


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.machinery.ModuleSpec(fullname, _MovedLoader())
        return None


def install() -> None:
    """Put the finder at the end of sys.meta_path (once), after the finders of real modules."""
    if not any(isinstance(finder, _MovedFinder) for finder in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
