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
ppo:
  recurrent: true
  lstm_hidden: 128
  net_arch: [128, 128]
schedule:
  kind: fixed
  imitate: {}              # CPC-TP's LSTM policies start fresh, as its paper trains them
  phases:
    - {team: chaser, opponent: straight}
    - {team: runner, opponent: pid}
