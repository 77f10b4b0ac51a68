"""`pb-pursuit released`: the authors' released ML-Agents models flown in the game, and the sweep over every axis
convention that found the adapter's default (`pb_pursuit.policies.released`).

`runner_trial` flies the released runner against two chasers on seeded random spawns of Runner-v0 and reports
how often it reaches and how far from the target it ends; `chaser_trial` flies two released chasers against a
runner flying straight to its target and reports how often they capture it and how close they came; `sweep`
runs either for every one of the 48 conventions, best first.
"""
from __future__ import annotations

from collections import Counter

import gymnasium as gym
import numpy as np

from pb_pursuit.cli.output import add_json_option, check_outputs, console, fail, progress, write_result
from pb_pursuit.cli.tables import results_table
from pb_pursuit.common.checks import MAX_EPISODES, MAX_SEED, check_choice, check_count
from pb_pursuit.policies import StraightRunner, load
from pb_pursuit.policies.released import ALL_AXES, DEFAULT_AXES, ReleasedPolicy, find_released


class _Parked:
    """Chasers that hover where they spawned: obstacles the released runner sees but that never chase."""

    role, n_chasers, frame, velocities, history = "chaser", 2, "yaw", False, 1

    def __init__(self, act_dim: int):
        self.act_dim = act_dim

    def __repr__(self):
        return f"parked chasers (act_dim={self.act_dim})"

    def act(self, obs_batch):
        return np.zeros((len(obs_batch), self.act_dim), np.float32)


def _episodes(env, runner, episodes: int, seed: int, measure, progress=None) -> list:
    """Fly ``episodes`` seeded episodes (seeds seed, seed + 1, ...) of a Runner-v0 ``env`` with ``runner``
    flying the runner, then close ``env``. Per episode: the outcome and the list of ``measure(game)``, taken
    after the reset and after every step."""
    game = env.unwrapped.game
    results = []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            seen, done = [measure(game)], False
            while not done:
                obs, _, term, trunc, info = env.step(runner.act(obs[None])[0])
                seen.append(measure(game))
                done = term or trunc
            results.append((info["outcome"], seen))
            if progress:
                progress()
    finally:
        env.close()
    return results


def runner_trial(axes=DEFAULT_AXES, episodes: int = 5, seed: int = 0, deterministic: bool = False,
                 chasers="parked", progress=None, **game_config) -> dict:
    """The released runner under ``axes`` against two chasers on ``episodes`` seeded random spawns of
    pb_pursuit/Runner-v0 (seeds seed, seed + 1, ...): how often it reaches the target and how far from it it
    ends. ``chasers``: "parked" (hovering where they spawned) or a `pb_pursuit.policies.load` spec for the
    chaser role (a built-in, or a file such as the released chaser)."""
    act_dim = game_config.setdefault("action_dim", 3)
    runner = ReleasedPolicy(find_released("runner"), role="runner", act_dim=act_dim, seed=seed, axes=axes,
                            deterministic=deterministic)
    opponents = _Parked(act_dim) if chasers == "parked" else load(chasers, role="chaser", n_chasers=2,
                                                                             act_dim=act_dim, seed=seed)
    env = gym.make("pb_pursuit/Runner-v0", chaser_policy=opponents, n_chasers=2, frame="yaw", **game_config)
    results = _episodes(env, runner, episodes, seed, lambda game: np.linalg.norm(game.target - game.sim.positions[0]),
                        progress)
    outcomes = [outcome for outcome, _ in results]
    return {"axes": runner.axes, "chasers": str(chasers), "reached": outcomes.count("reached") / episodes,
            "start distance [m]": float(np.mean([seen[0] for _, seen in results])),
            "final distance [m]": float(np.mean([seen[-1] for _, seen in results])), "outcomes": outcomes}


def chaser_trial(axes=DEFAULT_AXES, episodes: int = 5, seed: int = 0, deterministic: bool = False,
                 runner_vmax: float = 1.0, progress=None, **game_config) -> dict:
    """Two released chasers under ``axes`` against a runner flying straight to its target at
    ``runner_vmax`` (1 m/s: the chasers' own speed) on seeded random spawns of pb_pursuit/Runner-v0:
    how often they capture it, and their closest approach (mean over episodes)."""
    act_dim = game_config.setdefault("action_dim", 3)
    chasers = ReleasedPolicy(find_released("chaser"), role="chaser", act_dim=act_dim, seed=seed, axes=axes,
                             deterministic=deterministic)
    env = gym.make("pb_pursuit/Runner-v0", chaser_policy=chasers, n_chasers=2, frame="yaw",
                   runner_vmax=runner_vmax, **game_config)

    def gap(game):
        pos = game.sim.positions
        return np.linalg.norm(pos[1:] - pos[0], axis=1).min()

    results = _episodes(env, StraightRunner("runner", 2, act_dim=act_dim), episodes, seed, gap, progress)
    outcomes = [outcome for outcome, _ in results]
    return {"axes": chasers.axes, "captured": outcomes.count("captured") / episodes,
            "start gap [m]": float(np.mean([seen[0] for _, seen in results])),
            "closest gap [m]": float(np.mean([min(seen) for _, seen in results])), "outcomes": outcomes}


TRIALS = {"runner": runner_trial, "chaser": chaser_trial}


def sweep(role: str = "runner", axes=ALL_AXES, episodes: int = 10, seed: int = 100, progress=None) -> list[dict]:
    """`runner_trial` or `chaser_trial` for every convention in ``axes`` (default all 48), best first."""
    check_choice("role", role, sorted(TRIALS))
    check_count("episodes", episodes, minimum=1, maximum=MAX_EPISODES)
    check_count("seed", seed, maximum=MAX_SEED)
    rows = [TRIALS[role](a, episodes=episodes, seed=seed, progress=progress) for a in axes]
    success, distance = ("reached", "final distance [m]") if role == "runner" else ("captured", "closest gap [m]")
    return sorted(rows, key=lambda r: (-r[success], r[distance]))


def register(sub) -> None:
    parser = sub.add_parser("released", help="the authors' released models in the game: the axis-convention sweep "
                                             "as a table")
    parser.add_argument("--role", default="runner", choices=sorted(TRIALS))
    parser.add_argument("--episodes", type=int, default=10, help="seeded episodes per convention")
    parser.add_argument("--seed", type=int, default=100, help="first episode seed")
    parser.add_argument("--axes", type=lambda text: text.split(","), default=list(ALL_AXES), metavar="A,B,...",
                        help="conventions to try, comma-separated: --axes=-y+z+x,+x+y+z (default: all 48)")
    add_json_option(parser, "the rows")
    parser.set_defaults(func=run)


def run(args) -> int:
    description = f"released {args.role}, {len(args.axes)} axis conventions"
    try:
        check_outputs(args)
        with progress(description, len(args.axes) * args.episodes) as advance:
            rows = sweep(args.role, axes=args.axes, episodes=args.episodes, seed=args.seed, progress=advance)
    except (ValueError, FileNotFoundError) as exc:
        return fail(exc)
    table_rows = [{**{k: v for k, v in r.items() if k != "outcomes"},
                   "outcomes": ", ".join(f"{o} {n}" for o, n in Counter(r["outcomes"]).most_common())} for r in rows]
    console.print(results_table(f"Released {args.role}: {args.episodes} episodes per axis convention, "
                                f"seed {args.seed}", table_rows))
    write_result(args, {"role": args.role, "episodes": args.episodes, "seed": args.seed, "rows": rows})
    return 0
