# The evaluation's sweep over the runner's speed: one AMS-PPO run per runner vmax [m/s] (the chasers keep 1 m/s).
extends: paper
name: sweep_speed
description: AMS-PPO with the runner at 0.6, 0.8, 1.0 and 1.2 m/s, one independent run each
sweep:
  game.runner_vmax: [0.6, 0.8, 1.0, 1.2]
