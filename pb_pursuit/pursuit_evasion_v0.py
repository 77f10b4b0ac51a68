"""The multi-pursuit-evasion game, version 0, as PettingZoo's versioned env modules are: ``env()`` (AEC),
``parallel_env()`` and ``raw_env()``. The MDP is documented in `pb_pursuit.envs.pursuit_evasion`.

    from pb_pursuit import pursuit_evasion_v0
    env = pursuit_evasion_v0.parallel_env(n_chasers=2)

Version History
---------------
* v0: the game of the AMS-DRL paper: one runner, N chasers, a target box in a 5 x 5 x 3 m room, Tello
  dynamics through the onboard velocity controller, randomisation and latency as options (initial release).
"""
from pb_pursuit.envs.pursuit_evasion import RENDER_MODES, PursuitEvasionEnv, env, parallel_env, raw_env

__all__ = ["RENDER_MODES", "PursuitEvasionEnv", "env", "parallel_env", "raw_env"]
