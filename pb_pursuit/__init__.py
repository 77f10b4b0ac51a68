"""pb_pursuit: Tello drones in PyBullet playing the multi-pursuit-evasion game of AMS-DRL.

The top level is lazy (PEP 562): ``import pb_pursuit`` loads neither PyBullet nor numba, so that a flight
laptop that only runs a policy pays for what it uses. `Simulator`, `TelloParams`, `pursuit_evasion_v0` and
the other public names are imported when first touched; the Gymnasium ids are registered by entry-point
string, which imports nothing until `gymnasium.make`.
"""
from __future__ import annotations

import importlib

import gymnasium

from pb_pursuit import _moved

__version__ = "0.1.0"

# public name -> the module that defines it
_PUBLIC = {
    "ArenaConfig": "pb_pursuit.core.arena",
    "SimState": "pb_pursuit.core.simulator",
    "Simulator": "pb_pursuit.core.simulator",
    "TelloParams": "pb_pursuit.core.params",
}
_SUBMODULES = ("pursuit_evasion_v0", "common", "core", "game", "policies", "perturb", "envs", "sysid", "eval", "cli",
               "training", "sim2real", "urdf")
__all__ = sorted(_PUBLIC) + ["pursuit_evasion_v0"]


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__) | set(_SUBMODULES))


for _name, _entry in (("pb_pursuit/RunnerNav-v0", "pb_pursuit.envs.runner:RunnerNavEnv"),
                      ("pb_pursuit/Runner-v0", "pb_pursuit.envs.runner:RunnerEnv")):
    if _name not in gymnasium.registry:
        gymnasium.register(_name, entry_point=_entry)

_moved.install()
