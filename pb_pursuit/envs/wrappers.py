"""Domain randomisation and latency injection as wrappers around any of the game's envs.

    env = domain_randomization(gym.make("pb_pursuit/Runner-v0"), "tello")         # Gymnasium
    env = latency_injection(env, {"action_delay": 0.1, "drop_prob": 0.05})
    game = domain_randomization(pursuit_evasion_v0.parallel_env(), {"mass": {"rel": 0.2}})  # PettingZoo
    venv = latency_injection(ChaserVecEnv(n_arenas=4), "tello")                  # stable-baselines3 VecEnv

Each returns a wrapper of the env's own kind (gymnasium.Wrapper, a PettingZoo parallel wrapper, an SB3
VecEnvWrapper) that configures every arena of the game underneath, effective from the next reset. The same
settings are reachable as ``randomization=`` and ``latency=`` on every env's constructor; a wrapper changes
only its own part, so the two stack in either order. See `pb_pursuit.perturb.randomization` and
`pb_pursuit.perturb.latency` for what a spec may be. The draws are reported in ``info["params"]``.
"""
from __future__ import annotations

import gymnasium
from pettingzoo.utils import BaseParallelWrapper

from pb_pursuit.envs.pursuit_evasion import PursuitEvasionEnv
from pb_pursuit.perturb.latency import Latency
from pb_pursuit.perturb.randomization import Randomization


def domain_randomization(env, spec="tello"):
    """``env`` with its drones' parameters, sensor noise and gusts drawn per episode from ``spec``."""
    return _wrap(env, {"randomization": spec})


def latency_injection(env, spec="tello"):
    """``env`` with command delay, drops, stale observations and action repeat from ``spec``."""
    return _wrap(env, {"latency": spec})


class PerturbedEnv(gymnasium.Wrapper):
    """A Gymnasium env whose game has been given perturbation settings."""

    def __init__(self, env, settings: dict):
        super().__init__(env)
        _game(env.unwrapped).set_perturbations(**settings)  # builds the new settings first: a bad spec changes nothing


class PerturbedParallelEnv(BaseParallelWrapper):
    """A PettingZoo parallel game that has been given perturbation settings."""

    def __init__(self, env, settings: dict):
        super().__init__(env)
        _game(env.unwrapped).set_perturbations(**settings)


def _wrap(env, settings):
    if isinstance(env, gymnasium.Env):
        return PerturbedEnv(env, settings)
    if hasattr(env, "env_method") and hasattr(env, "step_wait"):  # a stable-baselines3 VecEnv
        from pb_pursuit.envs.chaser_vec_env import PerturbedVecEnv  # stable-baselines3 only when it is used

        _check(settings)  # in this process: a ValueError, not a worker's RuntimeError
        return PerturbedVecEnv(env, settings)
    if isinstance(getattr(env, "unwrapped", None), PursuitEvasionEnv):
        return PerturbedParallelEnv(env, settings)
    raise TypeError(f"cannot wrap {type(env).__name__}: expected a pb_pursuit Gymnasium env, the PettingZoo "
                    f"game (pursuit_evasion_v0.parallel_env) or a pb_pursuit ChaserVecEnv")


def _game(env) -> PursuitEvasionEnv:
    game = env if isinstance(env, PursuitEvasionEnv) else getattr(env, "game", None)
    if not isinstance(game, PursuitEvasionEnv):
        raise TypeError(f"{type(env).__name__} is not a pb_pursuit env (it has no pursuit-evasion game inside)")
    return game


def _check(settings):
    """Build the settings once, so that a bad spec fails here, before any arena is configured."""
    if "randomization" in settings:
        Randomization.from_spec(settings["randomization"])
    if "latency" in settings:
        Latency.from_spec(settings["latency"])
