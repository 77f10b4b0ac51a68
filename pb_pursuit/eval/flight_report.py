"""The paper's real-flight analysis from episode rows: the runner's success per chaser angle (its table
"Navigation Performance of Runner in Real-Time Flight") and the success-rate heatmap over the chasers' start
positions (its figure of the testing result distribution: (a) the cases, (b) the heatmap).

The rows come from flight days (``results.jsonl``: one JSON summary a line, appended by `pb-pursuit fly`) or
from simulated evaluations (``pb-pursuit eval --json``, best of the ``flight-geometry`` scenario), so that a
flight day and its simulation are read the same way. Each row's ``starts`` gives the geometry, in the
horizontal plane (the flights start level): the chaser's angle from the runner's line of sight to the target,
its distance from the runner, and its position in the runner's frame (x along the line of sight, y across
it; the chasers are mirrored about the line, so one side shows both). Aborted flights are left out: they were
neither a success nor a capture.

The heatmap follows the paper: along each angle's line, the episodes sorted by the chaser's distance are taken
``group`` (8) at a time, and each group is drawn at its mean start position, coloured by its success rate.
"""
from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from pb_pursuit.common.atomic_write import atomic_path
from pb_pursuit.common.text_files import read_text
from pb_pursuit.eval.results import wilson_interval

MAX_FILE_BYTES = 64 * 2**20  # a results file is a few kB a flight day: anything larger is not one
GROUP = 8  # episodes per heatmap cell, as in the paper


def read_episodes(paths) -> list[dict]:
    """Every episode row of the results files ``paths`` (``.jsonl`` flight-day tables or ``.json`` eval
    results) with its geometry (`geometry`) and its ``source`` file, aborted ones left out. ValueError naming
    the file (and line) for one that is not such a file, or whose rows carry no start positions."""
    rows = []
    for path in paths:
        path = Path(path)
        for line, summary in _summaries(path):
            where = f"{path}, line {line}" if line else str(path)
            episodes = summary.get("per_episode") if isinstance(summary, dict) else None
            if not isinstance(episodes, list):
                raise ValueError(f"{where}: not an evaluation or flight-day summary (no per_episode list)")
            for row in episodes:
                if not (isinstance(row, dict) and isinstance(row.get("outcome"), str)):
                    raise ValueError(f"{where}: an episode row without an outcome")
                if row["outcome"] == "aborted":
                    continue
                try:
                    rows.append({**row, **geometry(row["starts"]), "source": str(path)})
                except (KeyError, IndexError, TypeError, ValueError) as exc:
                    raise ValueError(f"{where}: episode {row.get('seed')!r} has no usable start positions "
                                     f"(written before they were recorded, or without chasers?): {exc}") from None
    return rows


def _summaries(path: Path):
    """(line number or 0, parsed JSON) of each summary in the file."""
    text = read_text(path, "results file", MAX_FILE_BYTES)
    try:
        if path.suffix == ".jsonl":
            return [(k, json.loads(line)) for k, line in enumerate(text.splitlines(), start=1) if line.strip()]
        return [(0, json.loads(text))]
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: not JSON ({str(exc)[:120]})") from None


def geometry(starts: dict) -> dict:
    """The chaser's start relative to the runner's, in the horizontal plane: ``angle`` [deg] from the line of
    sight to the target, ``distance`` [m], and ``x``/``y`` [m] along and across that line (y >= 0)."""
    target, runner = (np.asarray(starts[k], dtype=float)[:2] for k in ("target", "runner"))
    chaser = np.asarray(starts["chasers"][0], dtype=float)[:2]
    sight, offset = target - runner, chaser - runner
    if not (np.isfinite(sight).all() and np.isfinite(offset).all()) or np.linalg.norm(sight) == 0:
        raise ValueError("the target, runner and chaser starts must be finite, the target apart from the runner")
    along = sight / np.linalg.norm(sight)
    x = float(offset @ along)
    y = abs(float(offset @ np.array([-along[1], along[0]])))
    return {"angle": round(math.degrees(math.atan2(y, x)), 1), "distance": round(math.hypot(x, y), 3),
            "x": round(x, 3), "y": round(y, 3)}


def angle_table(rows: list[dict]) -> list[dict]:
    """One row per chaser angle, widest first: successes (reached), captures, other endings, total and the
    success rate with its Wilson 95% interval."""
    by_angle = defaultdict(list)
    for row in rows:
        by_angle[row["angle"]].append(row["outcome"])
    table = []
    for angle in sorted(by_angle, reverse=True):
        outcomes = by_angle[angle]
        success, capture = outcomes.count("reached"), outcomes.count("captured")
        low, high = wilson_interval(success, len(outcomes))
        table.append({"angle [deg]": angle, "success": success, "capture": capture,
                      "other": len(outcomes) - success - capture, "total": len(outcomes),
                      "success rate": success / len(outcomes), "95% interval": [low, high]})
    return table


def heatmap_cells(rows: list[dict], group: int = GROUP) -> list[dict]:
    """The heatmap's cells: per angle, the episodes by the chaser's distance, ``group`` at a time (the last
    cell takes the rest), each at its mean start position with its success rate."""
    by_angle = defaultdict(list)
    for row in rows:
        by_angle[row["angle"]].append(row)
    cells = []
    for angle, members in sorted(by_angle.items()):
        members = sorted(members, key=lambda r: r["distance"])
        for first in range(0, len(members), group):
            chunk = members[first:first + group]
            cells.append({"angle": angle, "x": float(np.mean([r["x"] for r in chunk])),
                          "y": float(np.mean([r["y"] for r in chunk])),
                          "distance": float(np.mean([r["distance"] for r in chunk])), "episodes": len(chunk),
                          "success_rate": sum(r["outcome"] == "reached" for r in chunk) / len(chunk)})
    return cells


def plot_heatmap(rows: list[dict], path, title: str = "") -> Path:
    """The paper's two panels as a PNG at ``path``: (a) every case at its chaser start (success or capture),
    (b) the success-rate heatmap of `heatmap_cells`. The runner starts at the origin, the target on +x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (cases, heat) = plt.subplots(1, 2, figsize=(11, 5.4), sharex=True, sharey=True)
    styles = {"reached": ("o", "tab:green", "success"), "captured": ("x", "tab:red", "capture")}
    for outcome, (marker, colour, label) in styles.items():
        chosen = [r for r in rows if r["outcome"] == outcome]
        cases.scatter([r["x"] for r in chosen], [r["y"] for r in chosen], marker=marker, c=colour, s=22,
                      label=f"{label} ({len(chosen)})")
    others = [r for r in rows if r["outcome"] not in styles]
    if others:
        cases.scatter([r["x"] for r in others], [r["y"] for r in others], marker="s", c="tab:grey", s=16,
                      label=f"other ({len(others)})")
    cells = heatmap_cells(rows)
    drawn = heat.scatter([c["x"] for c in cells], [c["y"] for c in cells], c=[c["success_rate"] for c in cells],
                         cmap="RdYlGn", vmin=0.0, vmax=1.0, s=[60 + 25 * c["episodes"] for c in cells],
                         edgecolors="black", linewidths=0.5)
    figure.colorbar(drawn, ax=heat, label="runner success rate")
    reach = max([math.hypot(r["x"], r["y"]) for r in rows] + [1.0])
    for axes, name in ((cases, "(a) cases"), (heat, f"(b) success rate, {GROUP} episodes a cell")):
        for angle in sorted({r["angle"] for r in rows}):  # the lines the chasers start on
            rad = math.radians(angle)
            axes.plot([0, reach * math.cos(rad)], [0, reach * math.sin(rad)], c="grey", lw=0.6, alpha=0.5)
        axes.plot([0], [0], marker="*", c="black", ms=12, ls="none", label="runner start")
        axes.set_title(name)
        axes.set_xlabel("chaser start along the line of sight to the target [m]")
        axes.set_aspect("equal")
        axes.grid(alpha=0.3)
    cases.set_ylabel("across it [m] (the chasers are mirrored)")
    cases.legend(loc="best", fontsize=8)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    path = Path(path)
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=110)
    plt.close(figure)
    return path
