"""Sim2Real, installed as ``pb_pursuit.sim2real``: the Tello SDK command link, the motion-capture adapter, the
AprilTag target localizer, the flight-day runner and a Tello/mocap digital twin, so that the same policies fly
in simulation and on hardware.

Empty for now: the sim2real issue fills it. It uses the policies, the parameters, the flight-log format and,
for the twin only, the Simulator; nothing but the command line (lazily) imports it.
"""
