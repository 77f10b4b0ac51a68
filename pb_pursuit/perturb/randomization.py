"""Domain randomisation: per-episode, per-drone draws of physical and controller parameters, sensor noise and
gusts, from laws written as plain data (a preset name, a dict, or a YAML file).

    spec = {"mass": {"rel": 0.2},                               # uniform factor in [0.8, 1.2] x nominal
            "motor_tau": {"range": [0.02, 0.08]},               # uniform absolute [s]
            "kf": {"rel_normal": 0.05, "bounds": [0.9, 1.1]},   # factor ~ N(1, 0.05), clipped to the bounds
            "obs_noise": {"normal": [0.005, 0.002], "bounds": [0.0, 0.02]}}  # absolute N(mean, std), clipped
    randomization = Randomization.from_spec(spec)     # or "tello", "none", a path to a YAML file

Names (each drawn once per episode and drone):
| name | what it sets |
| --- | --- |
| any scalar TelloParams field (mass, kf, km, motor_tau, vmax, ...) | that field |
| inertia | ixx, iyy, izz by one common factor |
| drag | rotor_drag_xy, rotor_drag_z, body_drag_area_xy, body_drag_area_z by one common factor |
| downwash | downwash_coeff |
| vel_gain, vel_tau | every onboard velocity-loop gain / time constant field by one common factor |
| obs_noise | per-step std of the observed positions [m] (mocap noise) |
| obs_bias | per-episode std of a constant bias on the observed positions [m], per axis |
| gust | std of a random disturbance force [N] per axis (Ornstein-Uhlenbeck, correlation time ``GUST_TAU``) |

Laws: ``{"rel": r}`` (0 <= r < 1), ``{"range": [lo, hi]}``, ``{"normal": [mean, std]}`` and
``{"rel_normal": std}``, the normal ones with optional ``"bounds": [lo, hi]`` (absolute for "normal",
factors for "rel_normal"; default mean +- 3 std) and clipped to them. Groups of several fields (inertia, drag,
vel_gain, vel_tau) take only relative laws. Every law is checked when it is built: unknown names or keys,
negative widths, inverted ranges and draws that could leave a parameter's valid range raise ValueError.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from pb_pursuit.core.params import TelloParams
from pb_pursuit.perturb.settings import naming_the_file, resolve_settings

GUST_TAU = 1.0  # s, correlation time of the gust force (indoor air currents drift over about a second)

_SCALAR_FIELDS = tuple(f.name for f in dataclasses.fields(TelloParams) if f.type in ("float", float))
_GROUPS = {
    "inertia": ("ixx", "iyy", "izz"),
    "drag": ("rotor_drag_xy", "rotor_drag_z", "body_drag_area_xy", "body_drag_area_z"),
    "downwash": ("downwash_coeff",),
    "vel_gain": tuple(name for name in _SCALAR_FIELDS if name.startswith("vel_gain")),
    "vel_tau": tuple(name for name in _SCALAR_FIELDS if name.startswith("vel_tau")),
}
SENSOR_NAMES = ("obs_noise", "obs_bias", "gust")
_NON_NEGATIVE = {"rotor_drag_xy", "rotor_drag_z", "body_drag_area_xy", "body_drag_area_z", "downwash_coeff",
                 "downwash_spread", "vel_ki", "prop_height"}

# "tello": centred on the calibrated (shipped) Tello parameters.
PRESETS = {
    "none": {},
    "tello": {
        # Molchanov et al. 2019 (sim-to-(multi)-real quadrotor control) randomise mass and inertia by about
        # +-20 % and still transfer; a Tello's mass varies with its battery and guards by about 10 %.
        "mass": {"rel": 0.2},
        "inertia": {"rel": 0.2},
        # Thrust-coefficient scatter between drones and propeller sets: 1-5 % in the same literature; one 5 %
        # normal factor per drone, cut at 3 sigma.
        "kf": {"rel_normal": 0.05},
        "km": {"rel": 0.2},  # a scaled assumption (see tello.urdf): wide on purpose
        "motor_tau": {"rel": 0.3},  # coreless motors: 21-39 ms around the 30 ms assumption
        "drag": {"rel": 0.3},  # drag areas are estimated from the spec sheet, +-30 %
        "downwash": {"rel": 0.3},  # the momentum-theory wake is an idealisation
        # The Tello's onboard velocity loop is identified from flight logs (pb-pursuit calibrate); +-15 %
        # covers battery sag and unit-to-unit spread around the fit.
        "vel_gain": {"rel": 0.15},
        "vel_tau": {"rel": 0.2},
        "vmax": {"rel": 0.05},
        # Motion capture: a few millimetres of jitter, up to about a centimetre of calibration bias.
        "obs_noise": {"range": [0.0, 0.005]},
        "obs_bias": {"range": [0.0, 0.01]},
        "gust": {"range": [0.0, 0.01]},  # up to about 1 % of a Tello's weight (0.85 N) indoors
    },
}
_LAW_KEYS = {"rel", "range", "normal", "rel_normal", "bounds"}


@dataclasses.dataclass(frozen=True)
class Law:
    """One parameter's law: ``kind`` in rel/range/normal/rel_normal, with its numbers."""

    name: str
    kind: str
    a: float
    b: float
    lo: float
    hi: float
    relative: bool

    def draw(self, rng: np.random.Generator, size=None) -> np.ndarray:
        """``size`` values: factors of the nominal value for relative laws, absolute values otherwise."""
        if self.kind in ("rel", "range"):
            return rng.uniform(self.lo, self.hi, size=size)
        return np.clip(rng.normal(self.a, self.b, size=size), self.lo, self.hi)


def _law(name: str, spec) -> Law:
    if not isinstance(spec, dict) or not spec:
        raise ValueError(f"randomization[{name!r}] must be a dict like {{'rel': 0.2}}, got {spec!r}")
    unknown = sorted(set(spec) - _LAW_KEYS)
    kinds = [k for k in ("rel", "range", "normal", "rel_normal") if k in spec]
    if unknown or len(kinds) != 1:
        raise ValueError(f"randomization[{name!r}] needs exactly one of 'rel', 'range', 'normal', 'rel_normal' "
                         f"(plus 'bounds' for the normal ones), got keys {sorted(spec)}")
    kind = kinds[0]
    if "bounds" in spec and kind not in ("normal", "rel_normal"):
        raise ValueError(f"randomization[{name!r}]: 'bounds' goes with 'normal' or 'rel_normal', not {kind!r}")
    if kind == "rel":
        r = _number(name, "rel", spec["rel"])
        if not 0 <= r < 1:
            raise ValueError(f"randomization[{name!r}]['rel'] must be in [0, 1), got {r!r}")
        return Law(name, kind, r, 0.0, 1 - r, 1 + r, True)
    if kind == "range":
        lo, hi = _pair(name, "range", spec["range"])
        return Law(name, kind, lo, hi, lo, hi, False)
    if kind == "normal":
        mean, std = _pair(name, "normal", spec["normal"], ordered=False)
        relative = False
    else:
        mean, std = 1.0, _number(name, "rel_normal", spec["rel_normal"])
        relative = True
    if std < 0:
        raise ValueError(f"randomization[{name!r}]: the std must be >= 0, got {std!r}")
    lo, hi = _pair(name, "bounds", spec["bounds"]) if "bounds" in spec else (mean - 3 * std, mean + 3 * std)
    if not lo <= mean <= hi:
        raise ValueError(f"randomization[{name!r}]: bounds {[lo, hi]} must contain the mean {mean}")
    return Law(name, kind, mean, std, lo, hi, relative)


def _number(name, key, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ValueError(f"randomization[{name!r}][{key!r}] must be a finite number, got {value!r}")
    return float(value)


def _pair(name, key, value, ordered=True):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"randomization[{name!r}][{key!r}] must be a pair [a, b], got {value!r}")
    a, b = (_number(name, key, v) for v in value)
    if ordered and a > b:
        raise ValueError(f"randomization[{name!r}][{key!r}] is inverted: {a} > {b}")
    return a, b


@dataclasses.dataclass(frozen=True)
class Randomization:
    """A checked set of laws; `sample` draws one episode's values for n drones."""

    laws: tuple = ()

    @classmethod
    def from_spec(cls, spec, nominal: TelloParams | None = None) -> Randomization:
        """``spec``: None or "none" (nothing randomised), "tello", a dict of laws, a path to a YAML file holding
        such a dict (optionally under a ``randomization:`` key), or a Randomization. Ranges are checked
        against ``nominal`` (default the shipped Tello)."""
        if isinstance(spec, Randomization):
            return spec
        with naming_the_file(spec):
            return cls._from_settings(resolve_settings(spec, PRESETS, "randomization", "randomization"), nominal)

    @classmethod
    def _from_settings(cls, spec: dict, nominal: TelloParams | None) -> Randomization:
        known = set(_SCALAR_FIELDS) | set(_GROUPS) | set(SENSOR_NAMES)
        unknown = sorted(set(spec) - known)
        if unknown:
            raise ValueError(f"unknown randomization parameter(s) {unknown}; known: {sorted(known)}")
        laws = tuple(_law(name, law) for name, law in spec.items())
        nominal = nominal if nominal is not None else TelloParams.from_urdf()
        for law in laws:
            _check_reach(law, nominal)
        return cls(laws)

    @property
    def names(self) -> tuple:
        return tuple(law.name for law in self.laws)

    def sample(self, rng: np.random.Generator, nominal: list) -> Draw:
        """One episode: per drone, the randomised TelloParams and the sensor/gust values."""
        n = len(nominal)
        changes = [{} for _ in range(n)]
        reported = [{} for _ in range(n)]
        sensor = {name: np.zeros(n) for name in SENSOR_NAMES}
        for law in self.laws:
            values = law.draw(rng, size=n)
            for k in range(n):
                value = float(values[k])
                if law.name in SENSOR_NAMES:
                    sensor[law.name][k] = value
                    reported[k][law.name] = value
                    continue
                for field in _GROUPS.get(law.name, (law.name,)):
                    base = getattr(nominal[k], field)
                    changes[k][field] = base * value if law.relative else value
                    reported[k][field] = changes[k][field]
        bias = rng.normal(size=(n, 3)) * sensor["obs_bias"][:, None]
        if "obs_bias" in self.names:
            for k in range(n):
                reported[k].update({f"obs_bias_{axis}": float(bias[k, j]) for j, axis in enumerate("xyz")})
        params = [prm.replace(**change) if change else prm for prm, change in zip(nominal, changes)]
        return Draw(params=params, reported=reported, obs_noise=sensor["obs_noise"], obs_bias=bias,
                    gust=sensor["gust"])


@dataclasses.dataclass
class Draw:
    """One episode's draw: ``params`` per drone, ``reported`` per drone (what goes to info["params"]),
    ``obs_noise`` (n,) m, ``obs_bias`` (n, 3) m, ``gust`` (n,) N."""

    params: list
    reported: list
    obs_noise: np.ndarray
    obs_bias: np.ndarray
    gust: np.ndarray


def _check_reach(law: Law, nominal: TelloParams) -> None:
    """Both ends of the law must give valid parameters (a drone that can still hover, positive masses...)."""
    if law.name in SENSOR_NAMES:
        if law.lo < 0:
            raise ValueError(f"randomization[{law.name!r}] must stay >= 0, but its law reaches {law.lo}")
        return
    fields = _GROUPS.get(law.name, (law.name,))
    if len(fields) > 1 and not law.relative:
        raise ValueError(f"randomization[{law.name!r}] sets several fields {list(fields)}: use a relative law "
                         f"('rel' or 'rel_normal')")
    if not fields:
        raise ValueError(f"randomization[{law.name!r}]: these parameters do not have such fields")
    for end in (law.lo, law.hi):
        change = {f: getattr(nominal, f) * end if law.relative else end for f in fields}
        if any(f in _NON_NEGATIVE and v < 0 for f, v in change.items()):
            raise ValueError(f"randomization[{law.name!r}] reaches {end}, which makes {list(fields)} negative")
        try:
            nominal.replace(**change)
        except ValueError as exc:
            raise ValueError(f"randomization[{law.name!r}] reaches {end}, an invalid value: {exc}") from None
