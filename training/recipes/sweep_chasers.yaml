# The evaluation's sweep over the number of chasers: one AMS-PPO run per team size (paper: 1 to 4 chasers).
extends: paper
name: sweep_chasers
description: AMS-PPO with 1, 2, 3 and 4 chasers, one independent run each
sweep:
  game.n_chasers: [1, 2, 3, 4]
