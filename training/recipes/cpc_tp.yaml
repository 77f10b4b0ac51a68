# The paper's CPC-TP baseline (Zhang et al. 2022): an LSTM policy and value network over a 10-step observation
# history (sb3-contrib's RecurrentPPO). Its chasers are trained against a runner flying straight at random
# targets, its runner against PID chasers, after the same kind of S0 cold start as every runner here.
extends: paper
name: cpc_tp
description: the CPC-TP baseline, LSTM policies over a 10-step history, chasers vs straight, runner vs PID
game:
  history: 10
ppo_chaser:
  update_normalization: true  # a fresh LSTM chaser has no clone's statistics to hold
  frame_differences: false  # the LSTM keeps its own memory of the frames
  log_std_init: -1.0        # the paper recipe's chaser noise and learning rate are for fine-tuning a clone;
  learning_rate: 3.0e-4     # a fresh LSTM chaser learns with the runner's
ppo:
  recurrent: true
  lstm_hidden: 128
  net_arch: [128, 128]
  n_envs: 16                # the paper's buffer of 10,240 in shorter sequences: RecurrentPPO's update steps through
  n_steps: 640              # each one, 76-92 s a buffer here against 115 s with 4 x 2560 (docs/training.md)
schedule:
  kind: fixed
  imitate: {}              # CPC-TP's LSTM policies start fresh, as its paper trains them
  phases:
    - {team: chaser, opponent: straight}
    - {team: runner, opponent: pid}
