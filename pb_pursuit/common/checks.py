"""Argument checks, one home for each kind, so that every setting is refused the same way: a ValueError that
names the argument, what it got and what is accepted.

A bool is not a count (``n_chasers=True`` is refused, although ``True == 1``) and a string is not a switch.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from pb_pursuit.common.yaml_files import excerpt

# Bounds far above any real use, so that a slip (10**30 episodes) is refused at once instead of running for
# ever or allocating what the machine does not have.
MAX_CHASERS = 100  # chasers of one game (the paper flies 1 to 4)
MAX_EPISODES = 10**6  # episodes of one evaluation, sweep or flight day
MAX_WORKERS = 1024  # processes or Ray actors
MAX_SEED = 2**32 - 1  # episode e is seeded with seed + e: a 32-bit seed leaves room for every episode
MAX_BENCH_STEPS = 10**7  # control steps of one benchmark measurement
MAX_REPEATS = 100  # repeated measurements


def is_count(value) -> bool:
    """Whether ``value`` is an integer (Python or numpy) and not a bool."""
    return isinstance(value, (numbers.Integral, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_count(name: str, value, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as an int; ValueError unless it is an integer (not a bool) in [minimum, maximum]."""
    in_range = is_count(value) and value >= minimum and (maximum is None or value <= maximum)
    if not in_range:
        accepted = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ValueError(f"{name} must be an integer {accepted}, got {value!r}")
    return int(value)


def check_switch(name: str, value) -> bool:
    """``value`` as a bool; ValueError unless it is True or False (numpy's bools too)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_choice(name: str, value, choices) -> object:
    """``value`` itself; ValueError unless it is one of ``choices``."""
    if isinstance(value, (bool, np.bool_)) or value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def is_number(value) -> bool:
    """Whether ``value`` is a finite real number (Python or numpy), not a bool."""
    return (isinstance(value, (numbers.Real, np.floating, np.integer)) and not isinstance(value, (bool, np.bool_))
            and math.isfinite(float(value)))


def check_number(name: str, value) -> float:
    """``value`` as a float; ValueError unless it is a finite number (a bool or a string is not a number)."""
    if not is_number(value):
        raise ValueError(f"{name} must be a finite number, got {excerpt(value)}")
    return float(value)


def check_positive(name: str, value) -> float:
    """``value`` as a float; ValueError unless it is a finite number > 0 (a bool is not a number)."""
    if not is_number(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {excerpt(value)}")
    return float(value)


def check_array(name: str, value, shape: tuple) -> np.ndarray:
    """``value`` as a float array of ``shape``; ValueError unless it converts, has that shape and is finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not math.isfinite(arr.sum()) and not np.all(np.isfinite(arr)):  # a finite sum is the common, cheap case
        raise ValueError(f"{name} must be finite (no NaN or inf), got {arr.tolist()}")
    return arr


def check_observations(who: str, obs_batch, width: int, dtype: type = float, note: str = "") -> np.ndarray:
    """``obs_batch`` as a (batch, width) array of ``dtype`` for the policy ``who`` (a single observation is a
    batch of one); ValueError for another shape (``note`` says why that width) or a non-finite value: a drone
    must never be sent an action computed from NaN."""
    obs = np.atleast_2d(np.asarray(obs_batch, dtype=dtype))
    if obs.ndim != 2 or obs.shape[1] != width:
        raise ValueError(f"obs_batch must have shape (batch, {width}) for {who}{note}, got {np.shape(obs_batch)}")
    if not np.isfinite(obs).all():
        raise ValueError(f"{who} was given non-finite observations (NaN or inf)")
    return obs


def check_keys(where: str, mapping, accepted, prefix: str = "") -> dict:
    """``mapping`` itself; ValueError naming ``where`` unless it is a dict whose keys are all ``accepted``
    (each reported as ``prefix`` + key, e.g. "ppo.batch_sise"): a misspelt key must never sit silently at
    its default."""
    if not isinstance(mapping, dict):
        raise ValueError(f"{where} must be a mapping, got {type(mapping).__name__}")
    unknown = sorted(str(k) for k in set(mapping) - set(accepted))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {[prefix + k for k in unknown]}; accepted: "
                         f"{sorted(str(k) for k in accepted)}")
    return mapping
