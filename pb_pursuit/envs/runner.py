"""Gymnasium views of the game for the runner: ``pb_pursuit/Runner-v0`` (vs N chasers driven by a policy) and
``pb_pursuit/RunnerNav-v0`` (stage S0: the runner alone, random target).

Observation, action, reward, start and end are the runner's in `pb_pursuit.envs.pursuit_evasion`; ``info``
carries the same keys as ``infos["runner"]`` there ("pos", "target", and "outcome" at the end). The episode
terminates on "reached", "captured" or "runner_crash" and is truncated on "timeout". Arguments:
``chaser_policy`` (a name for `pb_pursuit.policies.load` or an object with ``act`` and ``frame``), ``n_chasers``
(2; RunnerNav: 0), ``scenario``, ``render_mode`` (None, "rgb_array": `render` returns the frame, "human": the
PyBullet GUI at real time), ``camera`` (a `pb_pursuit.core.camera.Camera` for "rgb_array"), and every game setting.
"""
from __future__ import annotations

import gymnasium as gym

from pb_pursuit.envs.pilots import Pilot, resolve_policy
from pb_pursuit.envs.pursuit_evasion import RENDER_MODES, PursuitEvasionEnv


class RunnerEnv(gym.Env):
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": PursuitEvasionEnv.metadata["render_fps"]}

    def __init__(self, chaser_policy="pid", n_chasers: int = 2, scenario="random", render_mode=None,
                 **game_config):
        self.game = PursuitEvasionEnv(n_chasers=n_chasers, scenario=scenario, render_mode=render_mode,
                                      **game_config)
        self.metadata = dict(type(self).metadata, render_fps=self.game.metadata["render_fps"])
        cfg = self.game.config
        try:
            chaser_policy = resolve_policy(chaser_policy, cfg, "chaser")
            self._chasers = Pilot(chaser_policy, self.game, "chaser")
        except Exception:
            self.game.close()
            raise
        self.chaser_policy = chaser_policy
        self.observation_space = self.game.observation_space("runner")
        self.action_space = self.game.action_space("runner")
        self.render_mode = render_mode

    @property
    def sim(self):
        return self.game.sim

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._chasers.seed(seed)
        obs, infos = self.game.reset(seed=seed, options=options)
        self.metadata["render_fps"] = self.game.metadata["render_fps"]  # a new action_repeat starts at a reset
        self._chasers.reset()
        return obs["runner"], infos["runner"]

    def step(self, action):
        actions = self._chasers.actions([a for a in self.game.agents if a != "runner"])
        actions["runner"] = action
        obs, rewards, terms, truncs, infos = self.game.step(actions)
        return obs["runner"], rewards["runner"], terms["runner"], truncs["runner"], infos["runner"]

    def render(self):
        """The game's `render`: the frame for "rgb_array", None for "human" (the GUI shows the flight)."""
        return self.game.render()

    def close(self):
        self.game.close()


class RunnerNavEnv(RunnerEnv):
    def __init__(self, scenario="random", render_mode=None, **game_config):
        if game_config.pop("n_chasers", 0) != 0:
            raise ValueError("RunnerNav-v0 is the runner alone (n_chasers=0); for chasers use pb_pursuit/Runner-v0")
        super().__init__(chaser_policy="random", n_chasers=0, scenario=scenario, render_mode=render_mode,
                         **game_config)
