# For tests and CI: S0 and one phase in well under a minute. It learns nothing; it runs every part once.
extends: paper
name: smoke
description: S0 plus one phase, a few thousand steps each
game:
  max_steps: 100
  randomization: none
  latency: none
ppo:
  n_envs: 2
  n_steps: 128
  batch_size: 128
  n_epochs: 1
  net_arch: [16, 16]
schedule:
  imitation_steps: 20
  imitation_gradient_steps: 50
  cold_start_steps: 512
  k_max: 1
  min_phases: 1
  eval_episodes: 4
  eval_scenario: random
  checkpoint_steps: 256
phase:
  max_steps: 1024
  min_episodes: 10
  window: 5
  select: best
  validate_every: 512
  validate_episodes: 2
