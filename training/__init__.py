"""AMS-PPO training, installed as ``pb_pursuit.training``: the asynchronous multi-stage schedule of the paper's
Algorithm 1 (S0 runner alone, then chasers and runner in turn until their success rates meet), the PPO set-up
on stable-baselines3, recipes as YAML (``recipes/``) and the shipped trained policies (``policies/<name>/``).

It sits above the envs and the system identification and below the command line, like `pb_pursuit.sim2real`,
and imports neither `pb_pursuit.sim2real` nor the command line.
"""
