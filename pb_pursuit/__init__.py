"""pb_pursuit: Tello drones in PyBullet playing the multi-pursuit-evasion game of AMS-DRL."""
from pb_pursuit.arena import ArenaConfig
from pb_pursuit.params import TelloParams
from pb_pursuit.simulator import SimState, Simulator

__all__ = ["ArenaConfig", "SimState", "Simulator", "TelloParams"]
__version__ = "0.1.0"
