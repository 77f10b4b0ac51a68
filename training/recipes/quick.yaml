# The main job (`make run`): S0 and the first two phases of AMS-PPO, evaluated, with the run's report, in at
# most 15 minutes on 2 cores. Its budgets are far below what converges (see the paper recipe): it shows the
# machinery end to end and how far each stage gets in a few minutes.
extends: paper
name: quick
description: S0 and two AMS phases on a 15-minute budget
game:
  history: 1                # the paper recipe's two frames and lead teacher are not yet timed within the 15
ppo_chaser:
  frame_differences: false  # one frame: no differences to take
ppo:
  n_envs: 4
  n_steps: 1024
  batch_size: 1024
  n_epochs: 10
  net_arch: [64, 64]        # the small network learns S0 in half the steps of the paper's, at twice the rate
schedule:
  imitate: {chaser: pursuit}  # minutes: make run keeps one frame and the pursuit teacher, whose clone fits
  imitation_steps: 500        # in 1,500 gradient steps
  imitation_gradient_steps: 1500
  cold_start_steps: 750000  # 400k steps with 5 epochs over 512-step rollouts reached 2 of 50 targets
  k_max: 2
  eval_episodes: 50
  checkpoint_steps: 50000
phase:
  max_steps: 100000
  min_episodes: 400
  window: 200
  validate_episodes: 50     # the phases are short: 50 episodes at the start and at the end of each
