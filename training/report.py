"""A training run's report: the paper's training figures (mean reward and steps per episode, phase by phase),
the success rates after each phase, and ``report.md`` showing them with the phase table.

`write_report(run)` reads only the run directory, so it can be redrawn for a run stopped or resumed anywhere.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the headless backend first)
import numpy as np  # noqa: E402

from pb_pursuit.common.atomic_write import save_figure, write_text  # noqa: E402
from pb_pursuit.training.run_dir import RunDirectory, load_episodes  # noqa: E402
from pb_pursuit.training.stopping import window_means  # noqa: E402

FIGURES = {"reward": "reward_per_phase.png", "steps": "steps_per_phase.png", "success": "success_per_phase.png"}
COLOURS = {"runner": "tab:orange", "chaser": "tab:blue"}


def _curves(run: RunDirectory) -> list[tuple[dict, dict]]:
    curves = []
    for record in run.manifest["phases"]:
        path = run.phase_dir(record["phase"]) / "episodes.npz"
        if path.is_file():
            curves.append((record, load_episodes(path)))
    return curves


def _smoothed(values, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Episode index and the running mean over ``window`` episodes (shorter at the start)."""
    values = np.asarray(values, dtype=float)
    window = max(1, min(window, len(values)))
    means = window_means(values, window)
    return np.arange(window, len(values) + 1), means


def _phase_figure(run: RunDirectory, key: str, ylabel: str, title: str):
    fig, ax = plt.subplots(figsize=(8, 4))
    offset = 0
    window = run.recipe.phase.window
    for record, episodes in _curves(run):
        values = episodes[key]
        if not values:
            continue
        x, y = _smoothed(values, window)
        ax.plot(offset + x, y, color=COLOURS[record["team"]], lw=1.2)
        ax.axvline(offset, color="0.8", lw=0.8)
        ax.text(offset, 1.0, f" {record['phase']} {record['team']}", transform=ax.get_xaxis_transform(),
                va="top", fontsize=8)
        offset += len(values)
    ax.set_xlabel("episode (phases in order)")
    ax.set_ylabel(f"{ylabel} (mean of {window} episodes)")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def evaluated_phases(run: RunDirectory) -> list[dict]:
    """The records of the finished phases that were evaluated (S0+, S0's runner widened, is not a new one)."""
    return [r for r in run.manifest["phases"] if r.get("sr_runner") is not None and r["stop"] != "widened"]


def figure_links() -> list[str]:
    """The Markdown lines that show the run's three figures (a report or a model card beside them)."""
    return [f"![mean reward per phase]({FIGURES['reward']})", "",
            f"![steps per episode per phase]({FIGURES['steps']})", "",
            f"![success rates per phase]({FIGURES['success']})", ""]


def _success_figure(run: RunDirectory):
    records = evaluated_phases(run)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    names = [r["phase"] for r in records]
    ax.plot(names, [r["sr_runner"] for r in records], "o-", color=COLOURS["runner"], label="sr_r (runner)")
    ax.plot(names, [r["sr_chaser"] for r in records], "s-", color=COLOURS["chaser"], label="sr_c (chasers)")
    eta = run.recipe.schedule.eta
    ax.axhspan(0.5 - eta / 2, 0.5 + eta / 2, color="0.9", label=f"|sr_r - sr_c| <= {eta}")
    ax.set_ylim(0, 1)
    ax.set_ylabel("success rate after the phase")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def write_report(run: RunDirectory) -> dict:
    """Draw the figures and write ``report.md`` into the run; returns {what: path}."""
    paths = {}
    for key, (field, label, title) in {"reward": ("returns", "return", "Mean reward per phase"),
                                       "steps": ("lengths", "steps", "Steps per episode per phase")}.items():
        fig = _phase_figure(run, field, label, title)
        paths[key] = save_figure(fig, run.root / FIGURES[key], dpi=110)
        plt.close(fig)
    fig = _success_figure(run)
    paths["success"] = save_figure(fig, run.root / FIGURES["success"], dpi=110)
    plt.close(fig)
    paths["report"] = write_text(run.root / "report.md", _markdown(run))
    return paths


def phase_rows(run: RunDirectory) -> list[dict]:
    """One row per finished phase, as the report's table and the command line show them."""
    rows = []
    for r in run.manifest["phases"]:
        rows.append({"phase": r["phase"], "team": r["team"], "steps": r["steps"], "episodes": r["episodes"],
                     "wall [s]": r["wall_s"], "steps/s": r["steps_per_s"] or "", "stop": r["stop"],
                     "sr_r": "" if r.get("sr_runner") is None else f"{r['sr_runner']:.3f}",
                     "sr_c": "" if r.get("sr_chaser") is None else f"{r['sr_chaser']:.3f}",
                     "scored on": r.get("eval", {}).get("scenario", "")})
    return rows


def markdown_table(rows: list[dict]) -> str:
    """``rows`` (dicts with the same keys) as a Markdown table; "" for none."""
    if not rows:
        return ""
    header = list(rows[0])
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(str(row[k]) for k in header) + " |" for row in rows]
    return "\n".join(lines)


def _markdown(run: RunDirectory) -> str:
    manifest, recipe = run.manifest, run.recipe
    rows = phase_rows(run)
    lines = [f"# Training run: recipe `{recipe.name}`", "",
             f"{recipe.description}", "",
             f"- commit `{manifest['commit']}`, seed {recipe.seed}",
             f"- stop: {manifest['stop'] or 'still running'}"
             f" (eta {recipe.schedule.eta}, k_max {recipe.schedule.k_max})",
             f"- success rates over {recipe.schedule.eval_episodes} deterministic episodes, on the scenario of "
             f"each row (S0: the runner alone)"]
    for change in manifest.get("amendments", []):
        settings = ", ".join(f"`{key}` {change['was'].get(key)} -> {value}" for key, value in change["set"].items())
        lines.append(f"- amended after {change['after_phase'] or 'the start'}: {settings}")
    lines += ["", markdown_table(rows), "", *figure_links()]
    return "\n".join(lines)
