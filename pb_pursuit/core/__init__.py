"""The simulator and its models: parameters read by name from the URDF, the calibration file, aerodynamics,
motors, the onboard velocity controller, the compiled substep kernel, the room, the camera, and the Simulator
(`pb_pursuit.core.simulator`, the only module of the package that talks to PyBullet)."""
