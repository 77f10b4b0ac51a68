"""Latency injection: command delay with jitter and drops, stale observations, and a slower policy rate.

    latency = Latency.from_spec({"action_delay": 0.1, "action_jitter": 0.02, "obs_delay": 0.03,
                                 "drop_prob": 0.05, "action_repeat": 2})      # or "tello", "none", a YAML path

| field | meaning |
| --- | --- |
| action_delay [s] | each command reaches the drone this long after it is sent, quantised to physics substeps |
| action_jitter [s] | per episode and drone, the delay is drawn uniformly in action_delay +- action_jitter |
| obs_delay [s] | observations show the world as it was this long ago (stale motion capture), interpolated |
| drop_prob | each command is lost for each drone with this probability; the last one that arrived stays in |
| | force, and before any command has arrived the drone hovers. A command is sent every control step, so |
| | with action_repeat k an action's k sends are lost together with probability drop_prob^k only, as a |
| | flight loop that sends its sticks every tick loses them |
| action_repeat | the policy acts every k control steps (a policy rate of ctrl_hz / k); each env step flies k |
| | control steps |

Only observations are delayed: the ground truth in ``info`` never is.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from pb_pursuit.common.checks import check_count
from pb_pursuit.core.calibration import read_dead_time
from pb_pursuit.perturb.settings import naming_the_file, resolve_settings

# "tello": no published measurement of the Tello's `rc` command latency exists, so this preset is a documented
# assumption: Wi-Fi UDP to the drone plus the firmware's command pick-up, tens of milliseconds with jitter and
# a few percent of datagrams lost; motion capture (VRPN/NatNet over Ethernet) about 10 ms. `pb-pursuit
# calibrate` measures the dead time of a real drone; `Latency.from_spec({"preset": "tello", "calibration":
# "tello.yaml"})` puts it in place of the assumed action_delay.
MAX_DELAY = 10.0  # s: far beyond any network or mocap, and a bounded buffer of steps to keep
PRESETS = {
    "none": {},
    "tello": {"action_delay": 0.06, "action_jitter": 0.03, "obs_delay": 0.01, "drop_prob": 0.03,
              "action_repeat": 1},
}


@dataclasses.dataclass(frozen=True)
class Latency:
    """A checked latency setting (see the module docstring)."""

    action_delay: float = 0.0
    action_jitter: float = 0.0
    obs_delay: float = 0.0
    drop_prob: float = 0.0
    action_repeat: int = 1

    def __post_init__(self):
        for name in ("action_delay", "action_jitter", "obs_delay", "drop_prob"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"latency {name} must be a finite number >= 0, got {value!r}")
        for name in ("action_delay", "obs_delay"):
            if getattr(self, name) > MAX_DELAY:
                raise ValueError(f"latency {name} must be at most {MAX_DELAY} s (a delay buffer holds every step "
                                 f"of it), got {getattr(self, name)!r}")
        if self.action_jitter > self.action_delay:
            raise ValueError(f"latency action_jitter ({self.action_jitter}) must not exceed action_delay "
                             f"({self.action_delay}): a command cannot arrive before it is sent")
        if self.drop_prob > 1:
            raise ValueError(f"latency drop_prob must be in [0, 1], got {self.drop_prob!r}")
        check_count("latency action_repeat", self.action_repeat, minimum=1)

    @classmethod
    def from_spec(cls, spec) -> Latency:
        """``spec``: None or "none", "tello", a dict of fields (optionally with ``"preset"`` to start from and
        ``"calibration"``, the YAML that `pb-pursuit calibrate` wrote, whose dead time becomes action_delay),
        a path to a YAML file holding such a dict (optionally under a ``latency:`` key), or a Latency."""
        if isinstance(spec, Latency):
            return spec
        with naming_the_file(spec):
            return cls._from_settings(resolve_settings(spec, PRESETS, "latency", "latency"))

    @classmethod
    def _from_settings(cls, spec: dict) -> Latency:
        preset = spec.pop("preset", "none")
        if preset not in PRESETS:
            raise ValueError(f"latency preset must be one of {sorted(PRESETS)}, got {preset!r}")
        values = dict(PRESETS[preset])
        calibration = spec.pop("calibration", None)
        if calibration is not None:
            values["action_delay"] = read_dead_time(calibration)
            values["action_jitter"] = min(values.get("action_jitter", 0.0), values["action_delay"])
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(spec) - fields)
        if unknown:
            raise ValueError(f"unknown latency setting(s) {unknown}; known: {sorted(fields)} plus 'preset' and "
                             f"'calibration'")
        values.update(spec)
        return cls(**values)

    def sample_delays(self, rng: np.random.Generator, n: int, pyb_hz: int) -> np.ndarray:
        """Per-drone command delays for one episode, in physics substeps."""
        seconds = self.action_delay + rng.uniform(-self.action_jitter, self.action_jitter, size=n)
        return np.rint(seconds * pyb_hz).astype(np.int64)


class CommandLink:
    """The commands in flight to n drones: each arrives ``delays[d]`` substeps after it was sent, unless lost.

    `current(t)` is what each drone's controller tracks at substep ``t``: the newest command that has arrived,
    zero velocity (hover) before the first one.
    """

    def __init__(self, delays, drop_prob: float, rng: np.random.Generator, width: int = 4):
        self.delays = np.asarray(delays, dtype=np.int64)
        self.drop_prob = float(drop_prob)
        self.rng = rng
        self._in_force = np.zeros((len(self.delays), width))
        self._pending = []  # (arrival substep per drone (n,), command (n, width)), oldest first

    def send(self, cmd, t: int) -> None:
        arrival = t + self.delays.astype(float)
        if self.drop_prob > 0:
            arrival[self.rng.random(len(arrival)) < self.drop_prob] = np.inf
        self._pending.append((arrival, np.array(cmd, dtype=float)))

    def clear(self) -> None:
        """Forget the commands in flight and in force (a new episode: the drones hover until one arrives)."""
        self._pending.clear()
        self._in_force[:] = 0.0

    def current(self, t: int) -> np.ndarray:
        for arrival, cmd in self._pending:  # oldest first, so the newest arrival wins
            arrived = arrival <= t
            self._in_force[arrived] = cmd[arrived]
        while self._pending and np.all((self._pending[0][0] <= t) | np.isinf(self._pending[0][0])):
            self._pending.pop(0)
        return self._in_force


class StaleObservations:
    """A short history of the true state, read back ``delay`` seconds late by linear interpolation."""

    def __init__(self, delay: float, ctrl_hz: int):
        self.delay = float(delay)
        self.period = 1.0 / ctrl_hz
        self.size = int(math.ceil(self.delay * ctrl_hz)) + 2
        self._t = None

    def reset(self, t: float, pos, vel, yaw) -> None:
        """Start a history in which the drones have been where they are now for as long as the delay."""
        self._t = np.full(self.size, t) - self.period * np.arange(self.size)[::-1]
        self._pos = np.repeat(np.asarray(pos, dtype=float)[None], self.size, axis=0)
        self._vel = np.repeat(np.asarray(vel, dtype=float)[None], self.size, axis=0)
        self._yaw = np.repeat(np.asarray(yaw, dtype=float)[None], self.size, axis=0)

    def push(self, t: float, pos, vel, yaw) -> None:
        for buffer, value in ((self._t, t), (self._pos, pos), (self._vel, vel)):
            buffer[:-1] = buffer[1:]
            buffer[-1] = value
        # Unwrap yaw against the previous sample so interpolation never takes the long way round.
        previous = self._yaw[-1]
        self._yaw[:-1] = self._yaw[1:]
        self._yaw[-1] = previous + (np.asarray(yaw) - previous + np.pi) % (2 * np.pi) - np.pi

    def observe(self):
        """(pos, vel, yaw) as they were ``delay`` seconds before the newest sample."""
        t = self._t[-1] - self.delay
        k = int(np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, self.size - 2))
        w = float(np.clip((t - self._t[k]) / (self._t[k + 1] - self._t[k]), 0.0, 1.0))
        pos, vel, yaw = ((1 - w) * b[k] + w * b[k + 1] for b in (self._pos, self._vel, self._yaw))
        return pos, vel, (yaw + np.pi) % (2 * np.pi) - np.pi
