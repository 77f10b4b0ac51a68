# AMS-PPO as the paper trains it (Table "Parameters of AMS-PPO"), with the budgets scaled to a 2-core machine.
#
#                     paper (18 Unity arenas)        here
#   S0 cold start     not stated                     1.5M steps
#   phase stop test   after 1M episodes, l_sw 1000   after 12,000 episodes, window 1000 episodes
#   phase budget      not stated                     3M steps
#   ws, eta, k_max    500, 0.1, 10                   500, 0.1, 10
#   eta test from     S1                             S2 (S1 meets S0's runner, which has never seen a chaser)
#
# Where the paper's settings do not learn S0 here (docs/training.md has the measurements), the working choice
# is set and the paper's value named beside it.
name: paper
description: AMS-PPO with the paper's PPO table, tello randomisation and latency, potential shaping
seed: 0
game:
  n_chasers: 2
  frame: yaw
  velocities: true          # the drone's own velocity: the Tello's lagging response is not observable without it
  history: 2                # the paper: 1. Two frames show how the others move, which the lead teacher reads
  scenario: random
  randomization: tello
  latency: tello
  too_close: per_approach   # the game's default; per_step (the paper's) drowned the chasers' capture signal
  chaser_existential: at_capture  # the chasers' -w1/T_max paid as one sum at a capture: the same returns plus w1,
                            # without the part a chaser cannot see coming (when the runner reaches its target)
shaping:
  runner: 100.0             # Phi = -100 d; 0 is the paper's sparse reward, which S0 does not learn from here
  chaser: 100.0
  terminal: keep
ppo:
  n_envs: 16                # buffer 10240 = 16 envs x 640 (the paper: 18 arenas). Each forward pass of the learner
  n_steps: 640              # then serves 16 observations, not 4: 4 x 2560 trained at 0.38-0.51 of the raw env
                            # rate, 16 x 640 at 0.51-0.71 (docs/training.md, "Throughput")
  batch_size: 1024
  n_epochs: 10              # paper 3: with 3, S0 had reached in 13 of its last 200 training episodes at 512k steps
  learning_rate: 3.0e-4
  lr_schedule: linear
  ent_coef: 0.0             # paper 0.01: with it the runner's action noise grows and S0 does not learn
  clip_range: 0.2
  gae_lambda: 0.95
  gamma: 0.99
  net_arch: [512, 512]
  activation: silu          # the paper's text says sigmoid; its released models use swish (silu)
  log_std_init: -1.0        # SB3's default 0 (std 1 at vmax) crashes the runner into walls before it learns
  normalize: true
ppo_chaser:
  frame_differences: true   # the network also reads how each frame changed: the lead clone's action error fell
                            # from 0.15 to 0.002 (docs/training.md, "Seeing how the runner moves")
  log_std_init: -2.3        # action noise std 0.1 (the runner's: 0.37): with 0.37 the first lead clone held a runner
  learning_rate: 3.0e-5     # to 81% instead of 59%; with 0.1 and the runner's 3e-4, PPO undid the clone within
                            # 40k steps (validation 0.80 -> 0.22), with 3e-5 it kept it (0.81 after 205k)
  update_normalization: false  # SB3 keeps VecNormalize's statistics following the rollouts; the pursuit clone's
                            # inputs then drift: the clone alone, its statistics after 100k steps of its own
                            # rollouts, held the S0 runner to 33.5% instead of 50.5% (docs/training.md)
schedule:
  kind: ams
  cold_start_steps: 1500000
  first_team: chaser
  k_max: 10
  eta: 0.1
  min_phases: 2
  eval_episodes: 500
  eval_scenario: random     # the game as trained: the paper's converged S5 pair reached 37.1% on its fixed test
                            # (|sr_r - sr_c| = 0.26), so its eta test cannot have been on that test, whose start
                            # the paper says "will decrease the navigation performance compared to the training"
  checkpoint_steps: 100000
  imitate: {chaser: lead}   # the first chaser phase starts from a clone of the lead-pursuit chaser; the paper's
  imitation_steps: 1500     # random network hovered (4 captures in 100 test episodes after 1.6M steps, with
  imitation_gradient_steps: 16000  # gSDE), and PPO lifted neither a clone of PID nor one of pursuit (kp 8),
                            # which a runner learnt to evade (docs/training.md). 1500 vector steps of 16 arenas:
                            # the 48,000 chaser transitions that 6000 steps of 4 arenas gave
phase:
  max_steps: 3000000
  min_episodes: 12000       # 2000 and 6000 ended chaser phases at 819k and 881k steps, the chasers still hovering
  window: 1000
  min_delta: 50.0
  select: best              # the paper hands on a phase's last policy; this run's first chaser phase ended
  validate_every: 200000    # weaker than the clone it started from (docs/training.md): keep the policy that did
  validate_episodes: 100    # best on 100 validation episodes against the frozen opponent
