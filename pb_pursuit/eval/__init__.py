"""Evaluation: episodes between two policies on a process pool or a Ray cluster, and their results with
intervals (`pb-pursuit eval`).

    from pb_pursuit.eval import evaluate
    result = evaluate("apf", "pid", episodes=500, scenario="paper-test", workers=2)
    result["success_rate"], result["success_interval"]   # the runner reached, with its Wilson 95% interval

Episode e is seeded with ``seed + e`` wherever it runs, so the same call gives the same result, bit for bit,
with any number of workers and on either backend.
"""
from pb_pursuit.eval.evaluate import evaluate
from pb_pursuit.eval.results import wilson_interval

__all__ = ["evaluate", "wilson_interval"]
