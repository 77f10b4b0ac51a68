# The paper's "Direct" ablation: both teams learn at once, with no cold start and no stop rule. Here they
# learn in alternating turns of direct_steps each (one PPO learner per team cannot share one rollout), and
# only the last turn is evaluated.
extends: paper
name: direct
description: the Direct ablation, both teams trained at once (short alternating turns), no S0
schedule:
  kind: direct
  cold_start_steps: 0
  first_team: runner
  direct_steps: 102400
  k_max: 15
