"""Training recipes: YAML files (``training/recipes/*.yaml``, or any path) read into one checked, frozen `Recipe`.

A recipe has five sections, each optional but ``name``; ``extends: OTHER`` starts from another recipe (by name
or path) and overrides it key by key, so that ``quick`` and ``smoke`` say only how they differ from ``paper``.

- ``game``: the env every phase trains and evaluates in: any `pb_pursuit.game.GameConfig` field (n_chasers
  among them), ``scenario``, ``randomization`` and ``latency`` (presets, dicts or YAML paths).
- ``shaping``: potential-based shaping (`pb_pursuit.training.shaping`): ``runner`` and ``chaser``, the scales of
  Phi = -scale * distance (0: the paper's reward), and ``terminal``.
- ``ppo``: stable-baselines3 PPO for both teams (`PPOSettings`); ``ppo_chaser`` overrides some of it for the
  chaser phases (`Recipe.ppo_for`): the learner's keys, not those the envs share (``CHASER_SHARED``).
- ``schedule``: Algorithm 1 (`ScheduleSettings`): kind, S0's budget, which team goes first, k_max, eta, the
  evaluation, checkpoints.
- ``phase``: when one phase ends (`PhaseRule`); ``phase_runner`` and ``phase_chaser`` override some of it for
  that team's phases (`Recipe.phase_for`): a runner phase's returns are bimodal (a capture costs about ten
  times what a reach pays), so its window means wander more than a chaser phase's.
- ``sweep``: ``{"section.key": [values]}``: the recipe is a set of independent runs, one per value (one key
  only), run side by side by `pb_pursuit.training.sweep`; each variant is checked like a recipe of its own.

Every error names the recipe file and the bad key (``ppo.batch_size``) and says what is accepted; unknown keys
are refused, since a misspelt key silently left at its default is a run of hours wasted.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import re
from importlib import resources
from pathlib import Path

from pb_pursuit.common.checks import (
    MAX_EPISODES,
    MAX_SEED,
    check_choice,
    check_count,
    check_keys,
    check_switch,
    is_count,
)
from pb_pursuit.common.vocabulary import ROLES, UPDATE_PRECISIONS
from pb_pursuit.common.yaml_files import excerpt, read_yaml

ACTIVATIONS = ("tanh", "relu", "sigmoid", "silu")  # silu is the released models' swish
LR_SCHEDULES = ("linear", "constant")
SCHEDULE_KINDS = ("ams", "direct", "fixed")
TERMINALS = ("keep", "zero")
GAME_EXTRAS = ("scenario", "randomization", "latency")
MAX_ROLLOUT = 2**22  # transitions of one rollout buffer (the paper's: 10,240)
MAX_TRAINING_STEPS = 10**12  # env steps of one budget (the paper trained each phase for millions)
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._=+,-]*")  # a recipe's name is its run's folder (a sweep's: NAME-KEY=V)


def recipe_names() -> list[str]:
    """The recipes shipped in ``training/recipes/``."""
    folder = resources.files("pb_pursuit.training") / "recipes"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def recipe_path(spec) -> Path:
    """The YAML file ``spec`` names: a shipped recipe's name, or a path."""
    if isinstance(spec, str) and spec in recipe_names():
        return Path(str(resources.files("pb_pursuit.training") / "recipes" / f"{spec}.yaml"))
    if not isinstance(spec, (str, Path)) or Path(spec).suffix not in (".yaml", ".yml"):
        raise ValueError(f"recipe must be one of {recipe_names()} or the path of a .yaml file, got {excerpt(spec)}")
    return Path(spec)


def _number(name, value, minimum=None, maximum=None, strict_minimum=False) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(float(value))
    if ok and minimum is not None:
        ok = value > minimum if strict_minimum else value >= minimum
    if ok and maximum is not None:
        ok = value <= maximum
    if not ok:
        low = "" if minimum is None else f"{'>' if strict_minimum else '>='} {minimum}"
        high = "" if maximum is None else f"<= {maximum}"
        raise ValueError(f"{name} must be a finite number {' and '.join(x for x in (low, high) if x)}, got "
                         f"{excerpt(value)}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class ShapingSettings:
    runner: float = 100.0
    chaser: float = 100.0
    terminal: str = "keep"

    def check(self, at):
        _number(f"{at}.runner", self.runner, 0)
        _number(f"{at}.chaser", self.chaser, 0)
        check_choice(f"{at}.terminal", self.terminal, TERMINALS)


@dataclasses.dataclass(frozen=True)
class PPOSettings:
    n_envs: int = 4
    n_steps: int = 1024
    batch_size: int = 1024
    n_epochs: int = 3
    learning_rate: float = 3e-4
    lr_schedule: str = "linear"
    ent_coef: float = 0.01
    clip_range: float = 0.2
    gae_lambda: float = 0.95
    gamma: float = 0.99
    net_arch: tuple = (512, 512)
    activation: str = "sigmoid"
    log_std_init: float = 0.0
    use_sde: bool = False  # gSDE: exploration noise that is a function of the state, redrawn every sde_sample_freq
    sde_sample_freq: int = -1  # steps (-1: once a rollout), so that a laggy drone feels it (Raffin et al. 2021)
    normalize: bool = True
    # whether VecNormalize's statistics keep following the rollouts (SB3's way) or stay as a phase found them:
    # a clone's fitted inputs move when they follow the learner's own rollouts (docs/training.md)
    update_normalization: bool = True
    # the network also reads how each observation frame changed from the one before (game.history >= 2):
    # `pb_pursuit.policies.frame_differences`, without which the lead chaser's clone missed the runner's motion
    frame_differences: bool = False
    recurrent: bool = False
    lstm_hidden: int = 128
    device: str = "cpu"
    torch_threads: int = 1  # the learner's; the env processes use the cores, and spinning threads cost more
    update_threads: int = 0  # the learner's while it updates (the env processes wait then); 0: one per core
    # the update's forward passes in bfloat16 under torch's CPU autocast (weights, optimizer and rollouts stay
    # float32): faster where the CPU has bfloat16 instructions (docs/training.md); the shipped policies: float32
    update_precision: str = "float32"

    def check(self, at):
        check_count(f"{at}.n_envs", self.n_envs, minimum=1, maximum=256)
        check_count(f"{at}.n_steps", self.n_steps, minimum=2, maximum=MAX_ROLLOUT)
        check_count(f"{at}.batch_size", self.batch_size, minimum=2, maximum=MAX_ROLLOUT)
        check_count(f"{at}.n_epochs", self.n_epochs, minimum=1, maximum=1000)
        if self.n_envs * self.n_steps > MAX_ROLLOUT:
            raise ValueError(f"{at}.n_envs x n_steps (the rollout buffer) must be at most {MAX_ROLLOUT} transitions, "
                             f"got {self.n_envs} x {self.n_steps}")
        _number(f"{at}.learning_rate", self.learning_rate, 0, 1, strict_minimum=True)
        check_choice(f"{at}.lr_schedule", self.lr_schedule, LR_SCHEDULES)
        _number(f"{at}.ent_coef", self.ent_coef, 0)
        _number(f"{at}.clip_range", self.clip_range, 0, 1, strict_minimum=True)
        _number(f"{at}.gae_lambda", self.gae_lambda, 0, 1)
        _number(f"{at}.gamma", self.gamma, 0, 1, strict_minimum=True)
        if not isinstance(self.net_arch, tuple) or not self.net_arch or \
                len(self.net_arch) > 16 or \
                not all(isinstance(w, int) and not isinstance(w, bool) and 1 <= w <= 4096 for w in self.net_arch):
            raise ValueError(f"{at}.net_arch must be a list of 1 to 16 layer widths in [1, 4096], got "
                             f"{excerpt(self.net_arch)}")
        check_choice(f"{at}.activation", self.activation, ACTIVATIONS)
        _number(f"{at}.log_std_init", self.log_std_init, -5, 2)
        check_switch(f"{at}.use_sde", self.use_sde)
        if not (is_count(self.sde_sample_freq) and (self.sde_sample_freq == -1 or self.sde_sample_freq >= 1)):
            raise ValueError(f"{at}.sde_sample_freq must be -1 (once a rollout) or an integer >= 1, got "
                             f"{excerpt(self.sde_sample_freq)}")
        check_switch(f"{at}.normalize", self.normalize)
        check_switch(f"{at}.update_normalization", self.update_normalization)
        check_switch(f"{at}.frame_differences", self.frame_differences)
        check_switch(f"{at}.recurrent", self.recurrent)
        if self.frame_differences and self.recurrent:
            raise ValueError(f"{at}.frame_differences is for the feed-forward network; a recurrent one (recurrent: "
                             f"true) keeps its own memory of the frames")
        check_count(f"{at}.lstm_hidden", self.lstm_hidden, minimum=1, maximum=4096)
        check_choice(f"{at}.device", self.device, ("cpu", "cuda", "auto"))
        check_count(f"{at}.torch_threads", self.torch_threads, minimum=1, maximum=256)
        check_count(f"{at}.update_threads", self.update_threads, maximum=256)
        check_choice(f"{at}.update_precision", self.update_precision, UPDATE_PRECISIONS)
        if self.recurrent and self.update_precision != "float32":
            raise ValueError(f"{at}.update_precision: a recurrent (LSTM) network updates in float32, got "
                             f"{excerpt(self.update_precision)}")
        if self.update_precision != "float32" and self.device != "cpu":
            raise ValueError(f"{at}.update_precision {excerpt(self.update_precision)} is for device cpu (torch's CPU "
                             f"autocast), got device {excerpt(self.device)}")
        rollout = self.n_envs * self.n_steps
        if rollout % self.batch_size:
            raise ValueError(f"{at}.batch_size ({self.batch_size}) must divide the rollout, n_envs x n_steps = "
                             f"{rollout}, so that every minibatch is full")

    @property
    def rollout(self) -> int:
        return self.n_envs * self.n_steps


@dataclasses.dataclass(frozen=True)
class PhaseRule:
    """A phase ends at ``max_steps``, or once it has run ``min_episodes`` and the mean return over a window of
    ``window`` episodes has not risen by ``min_delta`` above its best earlier value within the last ``window``
    episodes (`pb_pursuit.training.stopping.plateaued`).

    ``select`` says which of its policies a phase against an opponent hands on: "last" (the paper's) or "best",
    the one that did best on ``validate_episodes`` fixed validation episodes against the frozen opponent,
    measured at the start and every ``validate_every`` steps and at the end (`pb_pursuit.training.validation`).
    """

    max_steps: int = 2_000_000
    min_episodes: int = 2000
    window: int = 1000
    min_delta: float = 50.0
    select: str = "last"
    validate_every: int = 200_000
    validate_episodes: int = 100

    def check(self, at):
        check_count(f"{at}.max_steps", self.max_steps, minimum=1, maximum=MAX_TRAINING_STEPS)
        check_count(f"{at}.min_episodes", self.min_episodes, minimum=1, maximum=MAX_TRAINING_STEPS)
        check_count(f"{at}.window", self.window, minimum=1, maximum=MAX_TRAINING_STEPS)
        _number(f"{at}.min_delta", self.min_delta, 0)
        check_choice(f"{at}.select", self.select, ("last", "best"))
        check_count(f"{at}.validate_every", self.validate_every, minimum=1, maximum=MAX_TRAINING_STEPS)
        check_count(f"{at}.validate_episodes", self.validate_episodes, minimum=1, maximum=MAX_EPISODES)


@dataclasses.dataclass(frozen=True)
class ScheduleSettings:
    kind: str = "ams"
    cold_start_steps: int = 1_500_000
    first_team: str = "chaser"
    phases: tuple = ()  # kind "fixed": ({"team": ..., "opponent": ...}, ...)
    opponents: tuple = (("runner", "straight"), ("chaser", "pid"))  # who a team first meets with no trained rival
    k_max: int = 10
    eta: float = 0.1
    # the eta test from phase S<min_phases> on; the paper's is 1. S1's chasers meet S0's runner, which has never
    # seen a chaser: success rates that meet there are no equilibrium, and a schedule that stops there ships a
    # runner that cannot evade. The paper recipe sets 2 (after the runner has trained against trained chasers).
    min_phases: int = 1
    eval_episodes: int = 500
    # where the eta test and the validations are scored: the spawns the teams train on, where an equilibrium of the
    # game they play is measured; "paper-test" (the paper's fixed start, its Table's) is harder for the runner
    eval_scenario: str = "random"
    checkpoint_steps: int = 50_000
    direct_steps: int = 0  # kind "direct": rollout-sized turns when 0
    imitate: tuple = ()  # ((team, scripted policy), ...): a team's first phase starts from a clone of it
    imitation_steps: int = 3000  # vector steps of the scripted policy's rollouts to clone from
    imitation_gradient_steps: int = 1500  # of the fit to those rollouts (enough for pid and pursuit)

    def check(self, at):
        check_choice(f"{at}.kind", self.kind, SCHEDULE_KINDS)
        check_count(f"{at}.cold_start_steps", self.cold_start_steps, maximum=MAX_TRAINING_STEPS)
        check_choice(f"{at}.first_team", self.first_team, ROLES)
        check_count(f"{at}.k_max", self.k_max, minimum=1, maximum=100)
        _number(f"{at}.eta", self.eta, 0, 1)
        check_count(f"{at}.min_phases", self.min_phases, minimum=1, maximum=100)
        if self.kind == "ams" and self.min_phases > self.k_max:
            raise ValueError(f"{at}.min_phases ({self.min_phases}) must be at most k_max ({self.k_max}): the eta "
                             f"test would never be applied")
        check_count(f"{at}.eval_episodes", self.eval_episodes, minimum=1, maximum=MAX_EPISODES)
        check_choice(f"{at}.eval_scenario", self.eval_scenario, ("random", "paper-test", "flight-geometry"))
        check_count(f"{at}.checkpoint_steps", self.checkpoint_steps, minimum=1, maximum=MAX_TRAINING_STEPS)
        check_count(f"{at}.direct_steps", self.direct_steps, maximum=MAX_TRAINING_STEPS)
        check_count(f"{at}.imitation_steps", self.imitation_steps, minimum=1, maximum=MAX_ROLLOUT)
        check_count(f"{at}.imitation_gradient_steps", self.imitation_gradient_steps, minimum=1,
                    maximum=MAX_TRAINING_STEPS)
        from pb_pursuit.training.imitation import teachers

        for team, teacher in self.imitate:
            check_choice(f"{at}.imitate key", team, ROLES)
            check_choice(f"{at}.imitate.{team}", teacher, teachers())
        opponents = dict(self.opponents)
        if set(opponents) != set(ROLES) or not all(isinstance(v, str) for v in opponents.values()):
            raise ValueError(f"{at}.opponents must give a policy spec for both 'runner' and 'chaser', got "
                             f"{excerpt(opponents)}")
        for team, spec in opponents.items():
            _check_policy(f"{at}.opponents.{team}", spec, team)
        if self.kind == "fixed":
            if not self.phases:
                raise ValueError(f"{at}.phases must list the phases of a kind 'fixed' schedule, e.g. "
                                 f"[{{team: runner, opponent: pid}}]")
            for k, phase in enumerate(self.phases):
                where = f"{at}.phases[{k}]"
                if not isinstance(phase, dict) or set(phase) - {"team", "opponent"} or "team" not in phase:
                    raise ValueError(f"{where} must be {{team: runner|chaser, opponent: SPEC}}, got {excerpt(phase)}")
                check_choice(f"{where}.team", phase["team"], ROLES)
                if not isinstance(phase.get("opponent", ""), str):
                    raise ValueError(f"{where}.opponent must be a policy spec, got {excerpt(phase['opponent'])}")
                if phase.get("opponent"):
                    _check_policy(f"{where}.opponent", phase["opponent"], "chaser" if phase["team"] == "runner"
                                 else "runner")
        elif self.phases:
            raise ValueError(f"{at}.phases applies to kind 'fixed' only (kind is {self.kind!r})")

    def opponent(self, team: str) -> str:
        """The policy the other side of ``team`` flies before it has trained one."""
        return dict(self.opponents)["chaser" if team == "runner" else "runner"]


@dataclasses.dataclass(frozen=True)
class Recipe:
    name: str
    description: str = ""
    seed: int = 0
    game: tuple = ()  # (key, value) pairs: GameConfig fields, scenario, randomization, latency
    shaping: ShapingSettings = ShapingSettings()
    ppo: PPOSettings = PPOSettings()
    schedule: ScheduleSettings = ScheduleSettings()
    phase: PhaseRule = PhaseRule()
    ppo_chaser: tuple = ()  # (key, value) overrides of ppo for the chaser phases
    phase_runner: tuple = ()  # (key, value) overrides of phase for the runner's phases
    phase_chaser: tuple = ()  # and for the chasers'
    sweep: tuple = ()  # ("section.key", (values...)) or ()
    source: str = ""

    @property
    def game_settings(self) -> dict:
        """The env's keyword arguments (n_chasers included), randomisation and latency among them."""
        return dict(self.game)

    def ppo_for(self, team: str) -> PPOSettings:
        """The PPO settings of ``team``'s phases: ``ppo``, with ``ppo_chaser`` laid over it for the chasers."""
        if team == "chaser" and self.ppo_chaser:
            return dataclasses.replace(self.ppo, **dict(self.ppo_chaser))
        return self.ppo

    def phase_for(self, team: str) -> PhaseRule:
        """When ``team``'s phases end: ``phase``, with ``phase_runner`` or ``phase_chaser`` laid over it."""
        overrides = self.phase_runner if team == "runner" else self.phase_chaser
        return dataclasses.replace(self.phase, **dict(overrides)) if overrides else self.phase

    def as_dict(self) -> dict:
        """The recipe as plain data (what the manifest records and `from_dict` reads back)."""
        data = dataclasses.asdict(self)
        data["game"] = dict(self.game)
        data["ppo_chaser"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.ppo_chaser}
        for team in ROLES:
            data[f"phase_{team}"] = dict(getattr(self, f"phase_{team}"))
        data["schedule"]["opponents"] = dict(self.schedule.opponents)
        data["schedule"]["imitate"] = dict(self.schedule.imitate)
        data["schedule"]["phases"] = [dict(p) for p in self.schedule.phases]
        data["ppo"]["net_arch"] = list(self.ppo.net_arch)
        data["sweep"] = {self.sweep[0]: list(self.sweep[1])} if self.sweep else {}
        data.pop("source")
        return data

    def variants(self) -> list[tuple[str, Recipe]]:
        """(label, recipe) of each run of a sweep, e.g. ("n_chasers=3", ...); the recipe itself when it is none.
        A label names the run's folder: characters a folder name should not hold become "_" (a YAML path's
        "/"), and two labels one folder would hold on a case-insensitive file system are refused."""
        if not self.sweep:
            return [(self.name, self)]
        key, values = self.sweep
        section, field = key.split(".")
        data = self.as_dict()
        data["sweep"] = {}
        out = []
        for value in values:
            variant = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
            variant[section] = {**variant.get(section, {}), field: value}
            label = f"{field}={re.sub(r'[^A-Za-z0-9._+-]', '_', str(value))}"
            variant["name"] = f"{self.name}-{label}"
            try:
                out.append((label, from_dict(variant, source=self.source)))
            except ValueError as exc:
                raise ValueError(f"sweep {key}={value!r}: {exc}") from None
        folders = [label.lower() for label, _ in out]
        shared = sorted({label for label, _ in out if folders.count(label.lower()) > 1})
        if shared:
            raise ValueError(f"sweep {key}: the values of {shared} would share one run folder; give each its own")
        return out


SECTIONS = {"shaping": ShapingSettings, "ppo": PPOSettings, "schedule": ScheduleSettings, "phase": PhaseRule}
TEAM_PHASES = tuple(f"phase_{team}" for team in ROLES)
TOP_KEYS = ("name", "description", "seed", "extends", "game", "sweep", "ppo_chaser") + TEAM_PHASES + tuple(SECTIONS)
# PPO keys both teams share: the envs' (how many, their discount and scaling) and the machine's
CHASER_SHARED = ("n_envs", "gamma", "normalize", "device", "torch_threads", "update_threads")


def load_recipe(spec) -> Recipe:
    """The checked recipe named by ``spec`` (a shipped name or a YAML path); ValueError naming the file and key."""
    path = recipe_path(spec)
    data = _merged(path, seen=())
    try:
        recipe = from_dict(data, source=str(path))
        _check_new(recipe)
    except ValueError as exc:
        raise ValueError(f"recipe {path}: {exc}") from None
    return recipe


def _check_new(recipe: Recipe) -> None:
    """What a recipe read to start a run must also meet (a run's manifest, read to resume it elsewhere or later,
    need not): a name that can name its folder, and the policy files it names present, here and now."""
    from pb_pursuit.policies import FILE_SUFFIXES

    if not _NAME.fullmatch(recipe.name):
        raise ValueError(f"name must be a word of letters, digits and . _ - = + , (it names the run's folder), "
                         f"got {excerpt(recipe.name)}")
    named = [(f"schedule.opponents.{team}", spec) for team, spec in recipe.schedule.opponents] + [
        (f"schedule.phases[{k}].opponent", phase.get("opponent", "")) for k, phase in enumerate(recipe.schedule.phases)]
    for at, spec in named:
        if Path(spec).suffix.lower() in FILE_SUFFIXES and not Path(spec).is_file():
            raise ValueError(f"{at}: {spec} is not a file (a policy file is read when the phase that flies it "
                             f"starts)")


def _merged(path: Path, seen: tuple) -> dict:
    data = read_yaml(path, "recipe")
    if not isinstance(data, dict):
        raise ValueError(f"recipe {path} must be a mapping of sections, got {excerpt(data)}")
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if isinstance(parent, str) and parent.endswith((".yaml", ".yml")):
        parent_path = path.parent / parent
    else:
        try:
            parent_path = recipe_path(parent)
        except ValueError as exc:
            raise ValueError(f"recipe {path}: extends: {exc}") from None
    if parent_path.resolve() in seen or parent_path.resolve() == path.resolve():
        raise ValueError(f"recipe {path}: 'extends' runs in a circle through {parent_path}")
    base = _merged(parent_path, seen + (path.resolve(),))
    for key, value in data.items():
        if value is None and key != "sweep" and isinstance(base.get(key), dict):
            continue  # a section left empty (its keys commented out) keeps the parent's; sweep: null clears it
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            base[key] = {**base[key], **value}
        else:
            base[key] = value
    return base


def from_dict(data: dict, source: str = "") -> Recipe:
    """A checked `Recipe` from plain data (a recipe file's mapping, or `Recipe.as_dict`)."""
    check_keys("recipe", data, TOP_KEYS)
    if not isinstance(data.get("name"), str) or not data["name"]:
        raise ValueError("name must be a non-empty string")
    if not isinstance(data.get("description", ""), str):
        raise ValueError("description must be a string")
    seed = check_count("seed", data.get("seed", 0), maximum=MAX_SEED)
    sections = {}
    for key, cls in SECTIONS.items():
        values = dict(check_keys(key, _section(data, key), [f.name for f in dataclasses.fields(cls)], f"{key}."))
        if key == "ppo" and "net_arch" in values:
            values["net_arch"] = tuple(values["net_arch"]) if isinstance(values["net_arch"], list) \
                else values["net_arch"]
        if key == "schedule":
            if "opponents" in values:
                given = _by_team("schedule.opponents", values["opponents"])
                values["opponents"] = tuple(sorted({**dict(ScheduleSettings.opponents), **dict(given)}.items()))
            if "imitate" in values:
                values["imitate"] = _by_team("schedule.imitate", values["imitate"])
            if "phases" in values:
                if not isinstance(values["phases"], list):
                    raise ValueError(f"schedule.phases must be a list, got {excerpt(values['phases'])}")
                values["phases"] = tuple(values["phases"])
        section = cls(**values)
        section.check(key)
        sections[key] = section
    game = _section(data, "game")
    if not isinstance(game, dict):
        raise ValueError(f"game must be a mapping, got {excerpt(game)}")
    _check_game(game)
    chaser = dict(check_keys("ppo_chaser", _section(data, "ppo_chaser"),
                             [f.name for f in dataclasses.fields(PPOSettings) if f.name not in CHASER_SHARED],
                             "ppo_chaser."))
    if "net_arch" in chaser and isinstance(chaser["net_arch"], list):
        chaser["net_arch"] = tuple(chaser["net_arch"])
    dataclasses.replace(sections["ppo"], **chaser).check("ppo_chaser")
    team_phases = {}
    for key in TEAM_PHASES:
        overrides = dict(check_keys(key, _section(data, key), [f.name for f in dataclasses.fields(PhaseRule)],
                                    f"{key}."))
        dataclasses.replace(sections["phase"], **overrides).check(key)
        team_phases[key] = tuple(sorted(overrides.items()))
    recipe = Recipe(name=data["name"], description=data.get("description", ""), seed=seed,
                    game=tuple(sorted(game.items())), sweep=_sweep(data.get("sweep") or {}), source=source,
                    ppo_chaser=tuple(sorted(chaser.items())), **team_phases, **sections)
    recurrent = [team for team, _ in recipe.schedule.imitate if recipe.ppo_for(team).recurrent]
    if recurrent:
        raise ValueError(f"schedule.imitate: the {recurrent[0]}'s learner is recurrent (ppo.recurrent), and a "
                         f"recurrent learner cannot be cloned from a scripted policy; use imitate: {{}}")
    _check_teachers(recipe)
    history = int(recipe.game_settings.get("history", 1))
    if history < 2 and any(recipe.ppo_for(team).frame_differences for team in ROLES):
        section = "ppo" if recipe.ppo.frame_differences else "ppo_chaser"
        raise ValueError(f"{section}.frame_differences needs two or more observed frames to take differences of, "
                         f"but game.history is {history}; set game.history: 2 or more, or frame_differences: false")
    held = [team for team in ROLES if not recipe.ppo_for(team).update_normalization
            and team not in dict(recipe.schedule.imitate)]
    if recipe.ppo.normalize and held:
        section = "ppo_chaser" if held[0] == "chaser" and "update_normalization" in chaser else "ppo"
        raise ValueError(f"{section}.update_normalization: false holds the {held[0]}'s observation statistics "
                         f"where its first phase starts them, and only a clone (schedule.imitate: "
                         f"{{{held[0]}: ...}}) starts with statistics of its own; a fresh learner would keep "
                         f"empty ones. Set update_normalization: true, or clone the {held[0]}")
    recipe.variants()  # every run of a sweep is checked now, not when its turn comes
    return recipe


def _section(data: dict, key: str) -> dict:
    """The mapping of section ``key``: {} when it is absent or left empty (null), ValueError for anything else."""
    value = data.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"{key} must be a mapping of settings, got {excerpt(value)}")
    return value


def _by_team(at: str, mapping) -> tuple:
    """``mapping`` (team -> policy) as sorted pairs; ValueError naming ``at`` for anything but a mapping, and for a
    key that is not a team (sorting would raise TypeError at one that is not a string)."""
    if not isinstance(mapping, dict):
        raise ValueError(f"{at} must map a team to a policy, e.g. {{chaser: pid}}, got {excerpt(mapping)}")
    for team in mapping:
        check_choice(f"{at} key", team, ROLES)
    return tuple(sorted(mapping.items()))


def _check_policy(at: str, spec, role: str) -> None:
    """ValueError naming ``at`` unless ``spec`` names a policy that can fly as ``role``: a built-in one of that role,
    a shipped one that has a policy of it, or an ONNX or SB3 file (`pb_pursuit.policies.load`, which reads the file
    when the phase that flies it starts), so that a misspelt opponent fails when the recipe is read, not hours in."""
    from pb_pursuit.common.assets import SHIPPED_POLICIES, shipped_policy_path
    from pb_pursuit.policies import BUILT_IN_ROLES, FILE_SUFFIXES

    built_in = sorted(name for name, roles in BUILT_IN_ROLES.items() if role in roles)
    if spec in built_in:
        return
    if spec in SHIPPED_POLICIES:
        try:
            shipped_policy_path(spec, role)
        except FileNotFoundError as exc:
            raise ValueError(f"{at}: {exc}") from None
        return
    if not (isinstance(spec, str) and Path(spec).suffix.lower() in FILE_SUFFIXES):
        raise ValueError(f"{at} must be a {role} policy: one of {built_in}, a shipped one "
                         f"({', '.join(SHIPPED_POLICIES)}) or the path of a {' or '.join(FILE_SUFFIXES)} file, got "
                         f"{excerpt(spec)}")


def _check_teachers(recipe: Recipe) -> None:
    """ValueError when a teacher of ``schedule.imitate`` reads more of the observation than the game gives."""
    from pb_pursuit.policies import load
    from pb_pursuit.training.imitation import teacher_view

    game = recipe.game_settings
    n_chasers = int(game.get("n_chasers", 2))
    for team, teacher in recipe.schedule.imitate:
        try:
            teacher_view(load(teacher, role=team, n_chasers=n_chasers), team, n_chasers, game)
        except ValueError as exc:
            raise ValueError(f"schedule.imitate.{team}: {exc}; set game.history and game.velocities to "
                             f"what it reads") from None


def _sweep(sweep) -> tuple:
    if not isinstance(sweep, dict) or len(sweep) > 1:
        raise ValueError(f"sweep must map one 'section.key' to a list of values, got {excerpt(sweep)}")
    if not sweep:
        return ()
    (key, values), = sweep.items()
    sections = ("game",) + tuple(SECTIONS)
    if not isinstance(key, str) or key.count(".") != 1 or key.split(".")[0] not in sections:
        raise ValueError(f"sweep key must be 'section.key' with a section of {list(sections)}, got {excerpt(key)}")
    if not isinstance(values, list) or not values or len(set(map(repr, values))) != len(values):
        raise ValueError(f"sweep {key} must list distinct values, got {excerpt(values)}")
    return key, tuple(values)


def _check_game(game: dict) -> None:
    """Build what the game settings name, so that a bad one fails now and not hours into a run."""
    from pb_pursuit.game import GameConfig
    from pb_pursuit.game.scenarios import resolve_scenario
    from pb_pursuit.perturb.latency import Latency
    from pb_pursuit.perturb.randomization import Randomization

    fields = {f.name for f in dataclasses.fields(GameConfig)}
    check_keys("game (GameConfig fields and scenario, randomization, latency)", game, fields | set(GAME_EXTRAS),
               "game.")
    try:
        GameConfig(**{k: v for k, v in game.items() if k in fields})
        resolve_scenario(game.get("scenario", "random"))
        Randomization.from_spec(game.get("randomization"))
        Latency.from_spec(game.get("latency"))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"game: {exc}") from None
