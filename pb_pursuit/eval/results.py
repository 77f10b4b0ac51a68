"""Episode results summed up: success rate with its Wilson score interval, counts per outcome, mean steps to
reach, and the rows per episode."""
from __future__ import annotations

import math
from collections import Counter

from pb_pursuit.common.vocabulary import OUTCOMES

Z_95 = 1.959963984540054  # the standard normal's 97.5% quantile


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95% by default): unlike the normal approximation it stays
    inside [0, 1] and does not collapse to a point at 0 or all successes; its bound is exactly 0 with no success
    and exactly 1 with no failure (where rounding would leave 1e-17 or 0.9999999999999999)."""
    if trials <= 0:
        raise ValueError(f"trials must be >= 1, got {trials}")
    rate = successes / trials
    denominator = 1 + z * z / trials
    centre = (rate + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(rate * (1 - rate) / trials + z * z / (4 * trials * trials)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    return low, 1.0 if successes == trials else min(1.0, centre + half)


def summarise(rows: list[dict]) -> dict:
    """The summary of episode ``rows`` (each with ``seed``, ``outcome``, ``steps``, ``min_chaser_distance``):
    ``success_rate`` (the runner reached) and its Wilson 95% ``success_interval``, ``counts`` per outcome,
    ``mean_steps_to_reach`` (None when it never reached) and the rows as ``per_episode``, in seed order."""
    rows = sorted(rows, key=lambda row: row["seed"])
    counts = Counter(row["outcome"] for row in rows)
    reached = [row["steps"] for row in rows if row["outcome"] == "reached"]
    low, high = wilson_interval(len(reached), len(rows))
    return {"episodes": len(rows), "success_rate": len(reached) / len(rows), "success_interval": [low, high],
            "counts": {outcome: counts.get(outcome, 0) for outcome in OUTCOMES},
            "mean_steps_to_reach": sum(reached) / len(reached) if reached else None, "per_episode": rows}


def start_positions(target, runner, chasers) -> dict:
    """An episode's start, as its row records it (world frame, mm): {"target", "runner", "chasers"}."""
    def rounded(position):
        return [round(float(c), 3) for c in position]

    return {"target": rounded(target), "runner": rounded(runner), "chasers": [rounded(c) for c in chasers]}
