# The main job (`make run`): S0 and the first two phases of AMS-PPO, evaluated, with the run's report, in at
# most 15 minutes on 2 cores. Its budgets are far below what converges (see the paper recipe): it shows the
# machinery end to end and how far each stage gets in a few minutes.
extends: paper
name: quick
description: S0 and two AMS phases on a 15-minute budget
ppo:
  n_envs: 4
  n_steps: 512
  batch_size: 1024
  n_epochs: 5
  net_arch: [64, 64]
schedule:
  cold_start_steps: 400000
  k_max: 2
  eval_episodes: 50
  checkpoint_steps: 50000
phase:
  max_steps: 150000
  min_episodes: 400
  window: 200
