"""The game as environments: the PettingZoo game (`pursuit_evasion`), the Gymnasium runner envs (`runner`), the
chaser team as one stable-baselines3 VecEnv (`chaser_vec_env`, with `arena_batch` and the `workers` protocol),
the frozen opponents' `pilots`, and the perturbation `wrappers`."""
