"""What stands between the true game and a policy's world: domain randomisation (`randomization`), latency
injection (`latency`), both applied to one env by `perturbations`, from settings written as plain data
(`settings`). The wrappers that apply them to a whole env are `pb_pursuit.envs.wrappers`."""
