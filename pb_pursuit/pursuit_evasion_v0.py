"""The multi-pursuit-evasion game as a PettingZoo ParallelEnv: one runner, N chasers, one target box.

    from pb_pursuit import pursuit_evasion_v0
    env = pursuit_evasion_v0.parallel_env(n_chasers=2, scenario="random")

## Agents
"runner" (drone 0, white) and "chaser_0" ... "chaser_{N-1}" (drones 1..N, blue). N = 0 is the cold-start stage.

## Observation space (float32; world frame by default, each agent's yaw frame with ``frame="yaw"``)
| agent | shape | content |
| --- | --- | --- |
| runner | 3 (N + 1) | p_g - p_r, then p_cj - p_r for each chaser j |
| chaser i | 3 N | p_cj - p_ci for each other chaser j in order, then p_r - p_ci |
``velocities=True`` appends the agent's own world (or yaw-frame) velocity; ``history=k`` stacks the last k
frames, newest last (the first frame is repeated at reset).

## Action space
Box(-1, 1, (4,)) per agent: [vx, vy, vz] x vmax (the runner's own ``runner_vmax`` if given) and yaw rate x
omega_max, in the body yaw frame, tracked by the drone's onboard controller (whose limits are set to vmax and
omega_max). ``action_dim=3`` drops the yaw rate (held at 0), like the authors' released models.

## Rewards (w1 = 10000, T_max = max_steps = 1000, C1 = C2 = 1000, d_eps = 0.5 m)
Every step, each agent still in the game: -w1 / T_max. Runner: +C1 on reaching the target, -C2 on a crash
(a chaser, a wall, the floor or the ceiling), C1 (1 - |p_rg,T| / |p_rg,0|) at the timeout. Chaser i: +C1
when the team captures the runner or drives it into a wall, -C2 when it crashes (wall, floor, ceiling, target
or a teammate: it then leaves the game), -C2 when it comes closer than d_eps to a teammate (once per approach).
See `pb_pursuit.game` for why each open case was decided so.

## Starting state
Scenario "random": target, runner and chasers uniform in the room, at least ``spawn_clearance`` (0.4 m) from
every surface and ``spawn_separation`` (1 m) apart, yaws uniform; velocities zero, motors at hover.
"paper-test": the paper's fixed target and runner (shifted into the room, see `pb_pursuit.game`), chasers
random. A callable (rng, config) -> `pb_pursuit.game.Spawn` is a custom scenario.

## Episode end
Terminated for all on "reached", "captured" or "runner_crash"; truncated for all at max_steps ("timeout");
a crashed chaser is terminated alone. ``infos[agent]["outcome"]`` holds the outcome at the end.

## Infos
``infos[agent]["pos"]``: the drone's true world position; ``infos["runner"]["target"]``: the target centre.

## Arguments
n_chasers=2, scenario="random", render_mode=None, seed via reset(seed=...), and every GameConfig field:
vmax, runner_vmax, omega_max, action_dim, max_steps, w1, c1, c2, d_eps, frame, velocities, history,
spawn_clearance, spawn_separation, physics ("full"), pyb_hz (240), ctrl_hz (48), arena.
"""
from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from pb_pursuit import game
from pb_pursuit.params import TelloParams
from pb_pursuit.simulator import Simulator


def env(**kwargs):
    """The AEC version (PettingZoo's parallel_to_aec)."""
    return parallel_to_aec(parallel_env(**kwargs))


def parallel_env(n_chasers: int = 2, scenario="random", render_mode=None, **game_config):
    return PursuitEvasionEnv(n_chasers=n_chasers, scenario=scenario, render_mode=render_mode, **game_config)


class PursuitEvasionEnv(ParallelEnv):
    """See the module docstring for the MDP."""

    metadata = {"name": "pursuit_evasion_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, n_chasers: int = 2, scenario="random", render_mode=None, **game_config):
        unknown = sorted(set(game_config) - {f.name for f in dataclasses.fields(game.GameConfig)})
        if unknown:
            raise ValueError(f"unknown game setting(s) {unknown}; known: "
                             f"{[f.name for f in dataclasses.fields(game.GameConfig)]}")
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (rendering comes with a later release), got {render_mode!r}")
        self.config = game.GameConfig(n_chasers=n_chasers, **game_config)
        self.spawner = game.scenario_spawner(scenario)
        self.render_mode = render_mode
        cfg = self.config
        self.possible_agents = ["runner"] + [f"chaser_{i}" for i in range(cfg.n_chasers)]
        self.agents = []
        base = TelloParams.from_urdf()
        params = [base.replace(vmax=float(v), yaw_rate_max=cfg.omega_max) for v in cfg.speed_limits]
        self.sim = Simulator(cfg.n_drones, physics=cfg.physics, pyb_hz=cfg.pyb_hz, ctrl_hz=cfg.ctrl_hz,
                             params=params, arena=cfg.arena)
        extent = np.asarray(cfg.arena.size)
        self._observation_spaces, self._action_spaces = {}, {}
        for agent in self.possible_agents:
            role = "runner" if agent == "runner" else "chaser"
            width = cfg.frame_width(role)
            bound = np.tile(np.concatenate([np.tile(extent, (width - (3 if cfg.velocities else 0)) // 3),
                                            np.full(3, 2.0 * float(cfg.speed_limits.max())) if cfg.velocities
                                            else np.zeros(0)]), cfg.history)
            if cfg.frame == "yaw":
                bound = np.full_like(bound, float(np.linalg.norm(extent)))
            bound = bound.astype(np.float32)
            self._observation_spaces[agent] = gymnasium.spaces.Box(-bound, bound, dtype=np.float32)
            self._action_spaces[agent] = gymnasium.spaces.Box(-1.0, 1.0, (cfg.action_dim,), dtype=np.float32)
        self._scale = np.column_stack([np.repeat(cfg.speed_limits[:, None], 3, axis=1),
                                       np.full(cfg.n_drones, cfg.omega_max)])
        self._np_random = np.random.default_rng()
        self._history = None
        self.state = None  # the simulator's state after the last reset or step

    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ episode
    def reset(self, seed=None, options=None):
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
        spawn = self.spawner(self._np_random, self.config)
        positions = np.vstack([spawn.runner, spawn.chasers]) if self.config.n_chasers else spawn.runner[None]
        self.sim.reset(positions, yaws=spawn.yaws, target=spawn.target)
        self.target = np.asarray(spawn.target, dtype=float)
        self.agents = list(self.possible_agents)
        self._active = np.ones(self.config.n_drones, dtype=bool)
        self._too_close = np.zeros(self.config.n_drones, dtype=bool)
        self._steps = 0
        self._start_distance = float(np.linalg.norm(self.target - positions[0]))
        self._cmd = np.zeros((self.config.n_drones, 4))
        self.state = state = self.sim.state
        frame = self._frames(state)
        self._history = np.repeat(frame[:, None, :], self.config.history, axis=1)
        return self._observations(), self._infos(state)

    def step(self, actions):
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"step needs an action for every live agent; missing {missing}")
        cmd = self._cmd
        cmd[:] = 0.0
        for k, agent in enumerate(self.possible_agents):
            if agent in self.agents:
                action = np.asarray(actions[agent], dtype=float)
                if action.shape != (self.config.action_dim,):
                    raise ValueError(f"action of {agent} must have shape ({self.config.action_dim},), "
                                     f"got {action.shape}")
                cmd[k, :self.config.action_dim] = np.clip(action, -1.0, 1.0)
        cmd *= self._scale
        self.sim.step(cmd)
        self._steps += 1
        self.state = state = self.sim.state
        result = game.judge(self.config, self.sim.contacts, state.pos, self.target, self._active,
                            self._too_close, self._start_distance, self._steps)
        live = list(self.agents)
        rewards = {a: float(result.rewards[self.possible_agents.index(a)]) for a in live}
        ended = result.outcome is not None
        terminations = {a: ended and result.outcome != "timeout" for a in live}
        truncations = {a: result.outcome == "timeout" for a in live}
        for k in np.flatnonzero(result.crashed):
            terminations[self.possible_agents[k]] = True
            self._active[k] = False
        self.sim.cut_motors(~self._active)
        frame = self._frames(state)
        self._history = np.concatenate([self._history[:, 1:], frame[:, None, :]], axis=1)
        observations = self._observations(live)
        infos = self._infos(state, live)
        if ended:
            for a in live:
                infos[a]["outcome"] = result.outcome
        self.agents = [] if ended else [a for a in live if not terminations[a]]
        return observations, rewards, terminations, truncations, infos

    def close(self):
        self.sim.close()

    # ------------------------------------------------------------------ helpers
    def _frames(self, state):
        frames = game.observation_frames(self.config, self.target, state.pos, state.vel, state.rpy[:, 2])
        return frames.astype(np.float32)

    def _observations(self, agents=None):
        out = {}
        for agent in agents if agents is not None else self.agents:
            k = self.possible_agents.index(agent)
            width = self.config.frame_width("runner" if k == 0 else "chaser")
            out[agent] = self._history[k, :, :width].reshape(-1).copy()
        return out

    def _infos(self, state, agents=None):
        infos = {}
        for agent in agents if agents is not None else self.agents:
            k = self.possible_agents.index(agent)
            infos[agent] = {"pos": state.pos[k].copy()}
        if "runner" in infos:
            infos["runner"]["target"] = self.target.copy()
        return infos
