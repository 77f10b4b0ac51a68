"""pb_pursuit: Tello drones in PyBullet playing the multi-pursuit-evasion game of AMS-DRL."""
import gymnasium

from pb_pursuit import pursuit_evasion_v0
from pb_pursuit.arena import ArenaConfig
from pb_pursuit.params import TelloParams
from pb_pursuit.simulator import SimState, Simulator

__all__ = ["ArenaConfig", "SimState", "Simulator", "TelloParams", "pursuit_evasion_v0"]
__version__ = "0.1.0"

for _name, _entry in (("pb_pursuit/RunnerNav-v0", "pb_pursuit.gym_envs:RunnerNavEnv"),
                      ("pb_pursuit/Runner-v0", "pb_pursuit.gym_envs:RunnerEnv")):
    if _name not in gymnasium.registry:
        gymnasium.register(_name, entry_point=_entry)
