# The paper's "PPO" baseline: a runner trained once against PID chasers, with no chaser training. It starts
# from the same S0 cold start as AMS-PPO, so that the comparison isolates what the chaser phases add.
extends: paper
name: ppo_vs_pid
description: the PPO baseline, a runner trained once against PID chasers (after the same S0)
schedule:
  kind: fixed
  phases:
    - {team: runner, opponent: pid}
phase:
  max_steps: 6000000
