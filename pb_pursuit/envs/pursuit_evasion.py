"""The multi-pursuit-evasion game as a PettingZoo ParallelEnv: one runner, N chasers, one target box.

    from pb_pursuit import pursuit_evasion_v0
    env = pursuit_evasion_v0.parallel_env(n_chasers=2, scenario="random")

(`pb_pursuit.pursuit_evasion_v0` re-exports this module's `env`, `parallel_env` and `raw_env`.)

## Agents
"runner" (drone 0, white) and "chaser_0" ... "chaser_{N-1}" (drones 1..N, blue). N = 0 is the cold-start stage.

## Observation space (float32; each agent's own yaw frame)
| agent | shape | content |
| --- | --- | --- |
| runner | 3 (N + 1) | p_g - p_r, then p_cj - p_r for each chaser j |
| chaser i | 3 N | p_cj - p_ci for each other chaser j in order, then p_r - p_ci |
``velocities=True`` appends the agent's own velocity; ``history=k`` stacks the last k frames, newest last (the
first frame is repeated at reset).

Why the yaw frame (``frame="yaw"``, the default): drones spawn with a random heading and their actions move
them in their own yaw frame, so world-frame relative positions without the heading leave the drone guessing
which way a command takes it, and the problem cannot be learned. The paper's formulation is this one: its
relative positions "are obtained from the egocentric observations". ``frame="world"`` is accepted only with
``yaw_spawn="zero"`` and ``action_dim=3``: every drone then faces +x and never turns, so the frames agree.

## Action space
Box(-1, 1, (4,)) per agent: [vx, vy, vz] x vmax (the runner's own ``runner_vmax`` if given) and yaw rate x
omega_max, in the body yaw frame, tracked by the drone's onboard controller (whose limits are set to vmax and
omega_max). ``action_dim=3`` drops the yaw rate (held at 0), like the authors' released models.

## Rewards (w1 = 10000, T_max = max_steps = 1000, C1 = C2 = 1000, d_eps = 0.5 m)
Every step, each agent still in the game: -w1 / T_max. Runner: +C1 on reaching the target, -C2 on a crash
(a chaser, a wall, the floor or the ceiling), C1 (1 - |p_rg,T| / |p_rg,0|) at the timeout. Chaser i: +C1
when the team captures the runner or drives it into a wall, -C2 when it crashes (wall, floor, ceiling, target
or a teammate: it then leaves the game), -C2 each time it comes closer than d_eps to a teammate
(``too_close="per_approach"``, the default; ``"per_step"``: on every step it is that close, as the paper's
Heaviside term reads, which makes a chaser's crash cost up to -10^6 for crashing not to pay). With
``crash_cost="remaining"`` (the default) a crash also costs what staying in could still have cost (the
remaining step penalties, and per step the most too-close penalties left), the runner's timeout term is held
at >= -C2 and the chasers pay their remaining step penalties when the runner reaches, so that crashing never
pays; ``crash_cost="paper"`` is the literal rule, under which a learner is paid to crash early.
``chaser_existential="at_capture"`` pays the chasers' existential penalty as one sum instead: nothing per step,
and a capture also earns w1/T_max per step it saved, to the chasers still in the game (with
``crash_cost="remaining"``, every chaser return is its per-step return plus w1). See `pb_pursuit.game.referee`
for why each open case was decided so.

## Starting state
Scenario "random": target, runner and chasers uniform in the room, at least ``spawn_clearance`` (0.4 m) from
every surface and ``spawn_separation`` (1 m) apart, yaws uniform (``yaw_spawn="zero"``: all 0); velocities
zero, motors at hover.
"paper-test": the paper's fixed target and runner (shifted into the room, see `pb_pursuit.game.scenarios`),
chasers random. "flight-geometry" (or `pb_pursuit.game.FlightGeometry(angle=, point=)`): the paper's flights,
in their 8 x 7 x 4 m room with the 20 x 30 x 20 cm box, the chasers mirrored about the runner-target line and
outcomes judged by distance as the flights were; the scenario brings that room and rule unless ``arena=`` or
``judge=`` are given. A callable (rng, config) -> `pb_pursuit.game.Spawn` is a custom scenario.

## Episode end
Terminated for all on "reached", "captured" or "runner_crash"; truncated for all at max_steps ("timeout");
a crashed chaser is terminated alone. ``infos[agent]["outcome"]`` holds the outcome at the end.

## Infos
``infos[agent]["pos"]``: the drone's true world position; ``infos["runner"]["target"]``: the target centre;
with randomisation, ``infos[agent]["params"]``: the scalars drawn for that drone this episode (read-only).
Infos are ground truth: never delayed or noised.

## Randomisation and latency
``randomization=`` (`pb_pursuit.perturb.randomization`: a preset "none" / "tello", laws as a dict, or a YAML path)
draws each drone's physical and controller parameters, sensor noise and gusts per episode; ``latency=``
(`pb_pursuit.perturb.latency`) delays and drops commands (at physics-substep resolution), delays observations and
repeats each action for ``action_repeat`` control steps (rewards summed; ``max_steps`` counts control steps).
`set_perturbations` changes either from the next reset; `pb_pursuit.envs.wrappers` does it as a wrapper.

## Rendering
``render_mode="rgb_array"``: `render()` returns an (H, W, 3) uint8 frame from ``camera`` (a
`pb_pursuit.core.camera.Camera`, default the 3/4 view of the room at 320 x 240), drawn headless by PyBullet's
TinyRenderer. ``render_mode="human"`` flies in PyBullet's GUI window (a display is needed) and `step` keeps
the episode at real time (``metadata["render_fps"]`` = ctrl_hz / action_repeat, one frame per env step).

## Arguments
n_chasers=2, scenario="random", render_mode=None, camera=None, params=None (the drones' TelloParams: None for
the shipped tello.urdf, a TelloParams, or the path of a `pb-pursuit calibrate` YAML; randomisation is centred
on them), randomization=None, latency=None, seed via reset(seed=...), and every GameConfig field:
vmax, runner_vmax, omega_max, action_dim, max_steps, w1, c1, c2, d_eps, frame, yaw_spawn, velocities, history,
spawn_clearance, spawn_separation, dynamics ("tello" or "paper", below), physics (the dynamics' own: "full"
for "tello", "pyb" for "paper"), pyb_hz (240), ctrl_hz (48), arena, too_close, crash_cost, chaser_existential, judge,
capture_distance, arrival_distance.

## Dynamics
``dynamics="tello"`` (the default): the Tello-like onboard response (`pb_pursuit.core.controller`) with drag,
downwash and ground effect. ``dynamics="paper"``: the paper's Unity drones, which follow the commanded velocity
almost perfectly, weigh 100 g and feel no aerodynamic effect (`pb_pursuit.core.params.DYNAMICS`,
``physics="pyb"``). Every experiment can be run both ways.
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Mapping

import gymnasium
import numba
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils import parallel_to_aec

from pb_pursuit import game
from pb_pursuit.common.checks import check_count
from pb_pursuit.core.camera import Camera
from pb_pursuit.core.params import DYNAMICS, as_params
from pb_pursuit.core.simulator import Simulator
from pb_pursuit.game import quiet_step
from pb_pursuit.perturb.perturbations import Perturbations

RENDER_MODES = ("human", "rgb_array")
_KEEP = object()


def env(**kwargs):
    """The AEC version (PettingZoo's parallel_to_aec) of `parallel_env`."""
    return parallel_to_aec(parallel_env(**kwargs))


def raw_env(**kwargs):
    """The AEC version without further wrappers; the game has none, so this is `env`."""
    return env(**kwargs)


def parallel_env(n_chasers: int = 2, scenario="random", render_mode=None, **game_config):
    """The game as a PettingZoo ParallelEnv (`PursuitEvasionEnv`; arguments in the module docstring)."""
    return PursuitEvasionEnv(n_chasers=n_chasers, scenario=scenario, render_mode=render_mode, **game_config)


class PursuitEvasionEnv(ParallelEnv):
    """See the module docstring for the MDP.

    A step costs the Simulator's step plus a fixed handful of numpy calls whatever the number of agents: the
    actions are stacked into one command array (clipped and scaled in one compiled call, so the Simulator need
    not check it again), and after a step in which nothing happened (nothing touched, or only chasers that
    crashed earlier) one `game.quiet_step` call judges it, advances the history by every drone's new frame and
    gathers the agents' observations out of it. Other steps, and every step of an env that repeats actions,
    perturbs its observations or judges by distance, go through `game.Referee.judge` and
    `game.ObservationLayout` one by one, with the same results.
    """

    metadata = {"name": "pursuit_evasion_v0", "render_modes": list(RENDER_MODES), "render_fps": 48,
                "is_parallelizable": True}

    def __init__(self, n_chasers: int = 2, scenario="random", render_mode=None, camera: Camera | None = None,
                 params=None, randomization=None, latency=None, **game_config):
        unknown = sorted(set(game_config) - {f.name for f in dataclasses.fields(game.GameConfig)})
        if unknown:
            raise ValueError(f"unknown game setting(s) {unknown}; known: "
                             f"{[f.name for f in dataclasses.fields(game.GameConfig)]}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {list(RENDER_MODES)}, got {render_mode!r}")
        if camera is not None and not isinstance(camera, Camera):
            raise TypeError(f"camera must be a pb_pursuit.core.camera.Camera or None, got {type(camera).__name__}")
        self.scenario = game.resolve_scenario(scenario)
        self.config = cfg = game.GameConfig(n_chasers=n_chasers, **{**dict(self.scenario.settings), **game_config})
        self.scenario.check(cfg)
        self.spawner = self.scenario.spawn
        if render_mode == "human":
            _require_display()
        self.render_mode = render_mode
        self.camera = camera if camera is not None else Camera.overlooking(cfg.arena)
        self.possible_agents = ["runner"] + [f"chaser_{i}" for i in range(cfg.n_chasers)]
        self.agents = []
        base = as_params(params).replace(**DYNAMICS[cfg.dynamics])
        params = [base.replace(vmax=float(v), yaw_rate_max=cfg.omega_max) for v in cfg.speed_limits]
        self.perturbations = Perturbations(randomization, latency, params, cfg.pyb_hz, cfg.ctrl_hz)
        self._next_perturbations = None  # set_perturbations' settings, taken up at the next reset
        self._action_repeat = self.perturbations.action_repeat  # control steps per env step
        self.metadata = dict(type(self).metadata, render_fps=cfg.ctrl_hz / self._action_repeat)
        self.sim = Simulator(cfg.n_drones, physics=cfg.physics, pyb_hz=cfg.pyb_hz, ctrl_hz=cfg.ctrl_hz,
                             params=params, arena=cfg.arena, gui=render_mode == "human")
        try:
            self._layout = game.ObservationLayout(cfg)
            self._row = {agent: k for k, agent in enumerate(self.possible_agents)}
            widths = [cfg.frame_width("runner")] + [cfg.frame_width("chaser")] * cfg.n_chasers
            self._observation_spaces = dict(zip(self.possible_agents, _observation_spaces(cfg, widths)))
            self._action_spaces = {agent: gymnasium.spaces.Box(-1.0, 1.0, (cfg.action_dim,), dtype=np.float32)
                                   for agent in self.possible_agents}
            self._history = game.FrameHistory(cfg.n_drones, cfg.history, self._layout.width)
            self._gather, self._obs_slice = self._observation_gather(widths)
            self._obs_slices = tuple(self._obs_slice.items())  # every agent's, in order, when all are in the game
            self._referee = game.Referee(cfg)
            self._quiet = game.QuietStep(self._layout, self._referee, self._history, self._gather)
        except Exception:
            self.sim.close()
            raise
        self._scale = np.column_stack([np.repeat(cfg.speed_limits[:, None], 3, axis=1),
                                       np.full(cfg.n_drones, cfg.omega_max)])[:, :cfg.action_dim]
        self._cmd = np.zeros((cfg.n_drones, 4))
        self._live_rows = np.arange(cfg.n_drones)  # the drones of `agents`, for the commands
        self._cmd_actions = self._cmd[:, :cfg.action_dim]  # the yaw-rate column stays 0 with action_dim=3
        self._action_shape = (cfg.action_dim,)
        self._last_quiet_step = 0  # the last step of this episode that may be quiet (`game.quiet_step`)
        self._reports_params = False  # whether this episode's infos hold the drawn parameters
        self._np_random = np.random.default_rng()
        self._wall_start = None
        self._state = None  # `state`, built when first asked for after each reset or step
        self._steps = None  # control steps flown this episode; None before the first reset
        self._closed = False

    def _observation_gather(self, widths):
        """Agent k's observation is history[k, :, :width_k] flattened: the indices of one gather of all of them
        out of the flattened history, and each agent's slice of the result."""
        history = self.config.history
        flat = np.arange(self._history.frames.size).reshape(self._history.frames.shape)
        gather = np.concatenate([flat[k, :, :w].ravel() for k, w in enumerate(widths)])
        ends = np.cumsum([history * w for w in widths])
        return gather, {agent: slice(end - history * w, end)
                        for agent, w, end in zip(self.possible_agents, widths, ends)}

    @property
    def sim_state(self):
        """The simulator's state (`pb_pursuit.core.simulator.SimState`) after the last reset or step. Not named
        ``state``: PettingZoo's `state()` is a method (a global observation), which this env does not offer."""
        if self._state is None:
            self._state = self.sim.state
        return self._state

    @property
    def commands(self) -> np.ndarray:
        """(n, 4) the velocity commands the last step sent to the simulator: body vx, vy, vz [m/s] and yaw rate
        [rad/s], zero for the drones out of the game; a copy."""
        return self._cmd.copy()

    def set_perturbations(self, randomization=_KEEP, latency=_KEEP) -> None:
        """Change the randomisation and/or the latency (specs as for the constructor) from the next reset; the
        episode under way keeps its own. A bad spec raises ValueError and changes nothing."""
        old = self._next_perturbations or self.perturbations
        new = Perturbations(old.randomization if randomization is _KEEP else randomization,
                            old.latency if latency is _KEEP else latency, old.nominal, old.pyb_hz, old.ctrl_hz)
        new.continue_stream(old)
        self._next_perturbations = new

    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ episode
    def reset(self, seed=None, options=None):
        self._require_open()
        if seed is not None:
            check_count("seed", seed)
        if self._next_perturbations is not None:
            self.perturbations, self._next_perturbations = self._next_perturbations, None
            self._action_repeat = self.perturbations.action_repeat
            self.metadata["render_fps"] = self.config.ctrl_hz / self._action_repeat
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
            self.perturbations.seed(seed)
        spawn = self.spawner(self._np_random, self.config)
        positions = np.vstack([spawn.runner, spawn.chasers]) if self.config.n_chasers else spawn.runner[None]
        self.perturbations.begin(self.sim)
        self._scale[:, :3] = np.array([prm.vmax for prm in self.sim.params])[:, None]  # a full action: full stick
        self.sim.reset(positions, yaws=spawn.yaws, target=spawn.target)
        self.target = np.asarray(spawn.target, dtype=float)
        self._referee.start(positions[0], self.target)
        self.agents = list(self.possible_agents)
        self._live_rows = np.arange(self.config.n_drones)  # the drones of `agents`, for the commands
        self._steps = 0
        self._wall_start = None
        self._state = None
        self.perturbations.started(self.sim)
        one_step_true_view = self._action_repeat == 1 and not self.perturbations.corrupts_observations
        self._last_quiet_step = self._referee.last_quiet_step if one_step_true_view else 0
        self._reports_params = bool(self.perturbations.randomization.laws)
        pos = self.sim.positions
        self._history.start(self._frames())
        return self._observations(self.agents, self._gathered()), self._infos(pos, self.agents)

    def step(self, actions):
        """The common step (quiet: nothing touched but chasers out of the game, and not the last step) runs in
        this one function: right after the physics step every further call on that path starts from cold
        caches and costs more than its work. Any other step is judged call by call (`_judged`), and so is every
        step of an env that repeats actions, perturbs its observations or judges by distance."""
        live = self.agents
        if not live:
            self._require_open()
            raise RuntimeError("step() needs a running episode: call reset() first" if self._steps is None else
                               "the episode has ended (every agent is done): call reset() before stepping again")
        # the live agents' actions, clipped to [-1, 1] and scaled to m/s and rad/s, into ``_cmd`` (the others'
        # rows zero); each checked on its own first: stacked, a boolean would pass for a number
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise TypeError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        if len(actions) != len(live):
            self._check_agents(actions, live)
        try:
            values = [actions[a] for a in live]
        except KeyError:
            raise ValueError(f"step needs an action for every live agent; missing "
                             f"{[a for a in live if a not in actions]}") from None
        shape = self._action_shape
        for value in values:
            if type(value) is not np.ndarray or value.dtype.kind not in "fiu" or value.shape != shape:
                self._check_actions(live, values)  # names the malformed one, or finds them all convertible
                break
        if not _clip_and_scale(np.array(values, dtype=float), self._scale, self._live_rows, self._cmd_actions):
            self._refuse_non_finite(live, values)

        if self._steps >= self._last_quiet_step:  # the last step, or an env whose every step is judged
            return self._judged(live, *self._fly())
        sim = self.sim
        sim.step_prechecked(self._cmd)  # finite and in range: made so above
        self._steps += 1
        self._state = None
        # (no `perturbations.after_step`: an env whose perturbations keep a history has no quiet steps)
        if self.perturbations.gusty:
            self.perturbations.advance_gusts(sim)
        contacts = sim.contacts
        if contacts and not self._referee.no_event(contacts):
            return self._judged(live, *self._judge_control_step())
        quiet = self._quiet
        entries, points = np.empty(quiet.entries_size, dtype=np.float32), np.empty(quiet.points_shape)
        quiet_step(sim.rows, self.target, entries, points, *quiet.held)
        all_rewards = quiet.rewards
        if len(live) == len(all_rewards):
            rewards = dict(zip(live, all_rewards.tolist()))
            observations = {agent: entries[where] for agent, where in self._obs_slices}
            infos = {agent: {"pos": row} for agent, row in zip(live, points)}
        else:  # as `_infos` builds them
            all_rewards = all_rewards.tolist()
            rewards = {a: all_rewards[self._row[a]] for a in live}
            observations = self._observations(live, entries)
            infos = {a: {"pos": points[self._row[a]]} for a in live}
        if self._reports_params:
            self._report_params(infos)
        infos["runner"]["target"] = points[-1]  # a copy; the runner is in the game until the episode ends
        terminations = dict.fromkeys(live, False)
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, terminations.copy(), infos

    def _judged(self, live, total, result, crashed, pos):
        """What `step` returns after a step judged call by call: the summed rewards ``total`` (n,), the last
        control step's `game.StepResult` ``result``, the chasers that crashed and the new positions."""
        all_rewards = total.tolist()
        rewards = (dict(zip(live, all_rewards)) if len(live) == self.config.n_drones
                   else {a: all_rewards[self._row[a]] for a in live})
        outcome = result.outcome
        observations = self._observations(live, self._advance_history())
        infos = self._infos(pos, live)
        if outcome is None and not crashed:  # nothing ended: everyone flies on
            terminations = dict.fromkeys(live, False)
            truncations = terminations.copy()
        else:
            terminations = dict.fromkeys(live, outcome is not None and outcome != "timeout")
            truncations = dict.fromkeys(live, outcome == "timeout")
            for k in crashed:
                terminations[self.possible_agents[k]] = True
            if outcome is not None:
                for a in live:
                    infos[a]["outcome"] = outcome
                self.agents = []
            else:
                self.agents = [a for a in live if not terminations[a]]
                self._live_rows = np.array([self._row[a] for a in self.agents])
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _fly(self):
        """Fly the commands for ``action_repeat`` control steps, or until the episode ends; the summed rewards
        (n,), the last step's `game.StepResult`, the chasers that crashed and the new positions."""
        total, crashed = None, []
        for _ in range(self._action_repeat):
            self._fly_control_step()
            rewards, result, step_crashed, pos = self._judge_control_step()
            total = rewards if total is None else total + rewards
            crashed.extend(step_crashed)
            if result.outcome is not None:
                break
        return total, result, crashed, pos

    def _fly_control_step(self) -> None:
        """Fly the commands for one control step (finite and in range: `step` made them so)."""
        perturbations = self.perturbations
        self.sim.step_prechecked(self._cmd)
        self._steps += 1
        self._state = None
        if perturbations.gusty:
            perturbations.advance_gusts(self.sim)
        if perturbations.keeps_history:
            perturbations.after_step(self.sim_state)

    def _judge_control_step(self):
        """The referee's verdict on the control step just flown: its rewards (n,), the `game.StepResult`, the
        chasers that crashed (their motors are cut) and the new positions."""
        pos = self.sim.positions
        result = self._referee.judge(self.sim.contacts, pos, self._steps)
        if result.crashed:
            self.sim.cut_motors(~self._referee.active)
        return result.rewards, result, result.crashed, pos

    def render(self):
        """"rgb_array": the frame (H, W, 3) uint8 through ``camera``; "human": waits until the wall clock has
        caught up with the simulated time, so that the GUI shows the episode at real speed (returns None)."""
        self._require_open()
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.render_mode == "rgb_array":
            return self.sim.render(self.camera)
        now = time.perf_counter()
        if self._wall_start is None:  # first frame since reset
            self._wall_start = now - self._steps / self.config.ctrl_hz
        lag = self._wall_start + self._steps / self.config.ctrl_hz - now
        if lag > 0:
            time.sleep(lag)
        return None

    def close(self):
        self.sim.close()
        self._closed = True
        self.agents = []  # `step` then says the env is closed (its check costs nothing on the common step)

    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("the env is closed: make a new one")

    # ------------------------------------------------------------------ helpers
    def _refuse_non_finite(self, live, values) -> None:
        """ValueError naming the agents whose actions hold NaN or inf (which clipping would hide)."""
        bad = [a for a, value in zip(live, values) if not np.isfinite(np.asarray(value, dtype=float)).all()]
        raise ValueError(f"actions must be finite numbers (clipped to [-1, 1]); NaN or inf in the action of {bad}")

    def _check_agents(self, actions, live) -> None:
        """ValueError naming the agents missing from ``actions`` or not in the game."""
        missing = [a for a in live if a not in actions]
        if missing:
            raise ValueError(f"step needs an action for every live agent; missing {missing}")
        extra = sorted(str(a) for a in actions if a not in live)
        raise ValueError(f"actions for agents that are not in the game: {extra}; the live agents are {live}")

    def _check_actions(self, live, values) -> None:
        """ValueError naming the first agent whose action is not ``action_dim`` numbers; returns if every one
        converts to them (a list of numbers, say)."""
        for agent, value in zip(live, values):
            self._checked_action(agent, value)

    def _checked_action(self, agent, action) -> None:
        try:
            action = np.asarray(action)
            if action.dtype.kind not in "fiu":
                raise TypeError
        except (TypeError, ValueError):
            raise ValueError(f"action of {agent} must be {self.config.action_dim} numbers in [-1, 1], "
                             f"got {action!r}") from None
        if action.shape != (self.config.action_dim,):
            raise ValueError(f"action of {agent} must have shape ({self.config.action_dim},), got {action.shape}")

    def _frames(self, out=None):
        """The observation frames from the Simulator's true state, or from the perturbed view of it when
        observations are delayed or noisy; written to ``out`` (n, width) if given."""
        if self.perturbations.corrupts_observations:
            pos, vel, yaws = self.perturbations.observe(self.sim_state)
            return self._layout.frames(self.target, pos, vel, yaws, out=out)
        if out is None:
            out = np.empty((self.config.n_drones, self._layout.width))
        return self._layout.frames_from_rows(self.target, self.sim.rows, out)

    def _advance_history(self) -> np.ndarray:
        """The history advanced by this step's frames, then `_gathered` (in one call unless observations are
        perturbed)."""
        if self.perturbations.corrupts_observations:
            self._frames(out=self._history.advance())
            return self._gathered()
        return self._layout.advance_from_rows(self.target, self.sim.rows, self._history, self._gather)

    def _gathered(self) -> np.ndarray:
        """Every agent's observation entries out of the history, at the flat indices of ``_gather``: a fresh
        array, which later steps do not change."""
        return self._history.frames.reshape(-1)[self._gather]

    def _observations(self, agents, flat):
        return {agent: flat[self._obs_slice[agent]] for agent in agents}

    def _infos(self, pos, agents):
        """The infos, holding views of ``pos``, a copy of the simulator's positions made for this step (the quiet
        step in `step` builds the same)."""
        if len(agents) == self.config.n_drones:
            infos = {agent: {"pos": row} for agent, row in zip(agents, pos)}
        else:
            infos = {agent: {"pos": pos[self._row[agent]]} for agent in agents}
        if self._reports_params:
            self._report_params(infos)
        if "runner" in infos:
            infos["runner"]["target"] = self.target.copy()
        return infos

    def _report_params(self, infos) -> None:
        for agent, info in infos.items():
            info["params"] = dict(self.perturbations.reported[self._row[agent]])


@numba.njit(cache=True)
def _clip_and_scale(actions, scale, rows, out):
    """out[rows[k]] = clip(actions[k], -1, 1) * scale[rows[k]], the other rows 0, in one compiled call; False, and
    ``out`` left as it was, if any action is NaN or infinite (which clipping would hide)."""
    for k in range(rows.shape[0]):
        for j in range(actions.shape[1]):
            if not math.isfinite(actions[k, j]):
                return False
    out[:] = 0.0
    for k in range(rows.shape[0]):
        i = rows[k]
        for j in range(actions.shape[1]):
            a = actions[k, j]
            out[i, j] = (-1.0 if a < -1.0 else (1.0 if a > 1.0 else a)) * scale[i, j]
    return True


def _observation_spaces(cfg, widths) -> list:
    """One Box per agent of the given frame widths, repeated for each frame of the history: in the world frame,
    relative positions bounded by the room and velocities by twice the fastest vmax; in the yaw frame, where a
    rotated vector can point anywhere, every entry by the room's diagonal."""
    extent = np.asarray(cfg.arena.size)
    spaces = []
    for width in widths:
        positions = np.tile(extent, (width - (3 if cfg.velocities else 0)) // 3)
        velocities = np.full(3, 2.0 * float(cfg.speed_limits.max())) if cfg.velocities else np.zeros(0)
        bound = np.tile(np.concatenate([positions, velocities]), cfg.history)
        if cfg.frame == "yaw":
            bound = np.full_like(bound, float(np.linalg.norm(extent)))
        bound = bound.astype(np.float32)
        spaces.append(gymnasium.spaces.Box(-bound, bound, dtype=np.float32))
    return spaces


def _require_display() -> None:
    """Raise RuntimeError unless a GUI can open: on Linux PyBullet's GUI without an X display ends the whole
    process (exit status 1) instead of raising, so ask before connecting."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError("render_mode='human' opens PyBullet's GUI, which needs a display, and DISPLAY is not "
                           "set; render headless with render_mode='rgb_array' (or record a video: pb-pursuit "
                           "view --video out.mp4), or run under xvfb-run")
