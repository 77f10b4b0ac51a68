"""Physical and onboard-controller parameters of one Tello, read by name from its URDF.

Every physical constant the simulator uses lives here; nothing is written inline in the physics. The kernel
receives the parameters of all drones as one float array (`TelloParams.as_row`, columns named in `COLUMNS`),
so a batch of drones can each have their own values (domain randomisation, per-drone vmax).
"""
from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from pb_pursuit.common.assets import urdf_path
from pb_pursuit.common.checks import check_number
from pb_pursuit.core.calibration import read_calibration

GRAVITY = 9.81  # m/s^2, standard gravity as in the paper (g_z = 9.81)

_PROPERTY_NAMES = (
    "kf", "km", "max_rpm", "prop_radius", "motor_tau", "rotor_drag_xy", "rotor_drag_z", "body_drag_area_xy",
    "body_drag_area_z", "air_density", "downwash_coeff", "downwash_spread", "ground_effect_height",
    "prop_height", "vmax", "yaw_rate_max", "vel_gain_xy", "vel_gain_z", "vel_gain_yaw", "vel_tau_xy", "vel_tau_z",
    "vel_tau_yaw", "vel_track_gain", "vel_ki", "max_tilt", "att_gain", "rate_gain_rp", "rate_gain_yaw",
)


@dataclasses.dataclass(frozen=True)
class TelloParams:
    """One drone's parameters (SI units; rpm for motor speeds). Build with `from_urdf`, vary with `replace`."""

    mass: float
    ixx: float
    iyy: float
    izz: float
    motor_xy: tuple  # ((x, y), ...) of prop0..prop3 in the body frame [m]
    spin: tuple  # +1 counter-clockwise seen from above, per motor
    collider_half_extents: tuple  # box collider half sizes [m]
    kf: float  # thrust per rpm^2 [N/rpm^2]
    km: float  # drag torque per rpm^2 [N m/rpm^2]
    max_rpm: float
    prop_radius: float
    motor_tau: float  # first-order motor time constant [s]
    rotor_drag_xy: float  # rotor drag [N s/m per rpm of the rotor speed sum]
    rotor_drag_z: float
    body_drag_area_xy: float  # Cd*A [m^2]
    body_drag_area_z: float
    air_density: float
    downwash_coeff: float
    downwash_spread: float
    ground_effect_height: float  # no ground effect at or above this rotor height [m]
    prop_height: float  # rotor plane above the centre of mass [m]
    vmax: float  # onboard controller speed limit per axis [m/s]
    yaw_rate_max: float  # [rad/s]
    vel_gain_xy: float  # velocity response static gains, achieved / commanded (yaw: of the yaw rate)
    vel_gain_z: float
    vel_gain_yaw: float
    vel_tau_xy: float  # velocity response time constants [s]
    vel_tau_z: float
    vel_tau_yaw: float
    vel_track_gain: float  # gain of the loop that tracks the velocity reference [1/s]
    vel_ki: float  # integral gain of that loop [1/s^2]
    max_tilt: float  # [rad]
    att_gain: float  # attitude loop [1/s]
    rate_gain_rp: float  # body-rate loops [1/s]
    rate_gain_yaw: float

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, tuple):
                continue
            check_number(f"TelloParams.{field.name}", value)
        positive = ("mass", "ixx", "iyy", "izz", "kf", "km", "max_rpm", "prop_radius", "motor_tau", "vmax",
                    "yaw_rate_max", "vel_gain_xy", "vel_gain_z", "vel_gain_yaw", "vel_tau_xy", "vel_tau_z",
                    "vel_tau_yaw", "vel_track_gain", "max_tilt", "att_gain", "rate_gain_rp",
                    "rate_gain_yaw", "air_density", "ground_effect_height")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"TelloParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("rotor_drag_xy", "rotor_drag_z", "body_drag_area_xy", "body_drag_area_z",
                     "downwash_coeff", "downwash_spread", "vel_ki"):
            if getattr(self, name) < 0:
                raise ValueError(f"TelloParams.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 < self.max_tilt < np.pi / 2:
            raise ValueError(f"TelloParams.max_tilt must be in (0, pi/2) rad, got {self.max_tilt!r}")
        if len(self.motor_xy) != 4 or len(self.spin) != 4:
            raise ValueError("TelloParams needs exactly four motors (motor_xy and spin of length 4)")
        if np.linalg.matrix_rank(self.mixer()) < 4:
            raise ValueError(f"TelloParams: the motors at {self.motor_xy} with spins {self.spin} cannot produce every "
                             f"thrust and torque (a singular mixer); place them around the centre of mass with "
                             f"alternating spins")
        if self.thrust_to_weight <= 1:
            raise ValueError(f"TelloParams: thrust-to-weight {self.thrust_to_weight:.2f} cannot hover (needs > 1)")

    @classmethod
    def from_urdf(cls, path: str | os.PathLike | None = None) -> TelloParams:
        """Read a Tello URDF (default: the shipped ``tello.urdf``); every value is looked up by name."""
        path = Path(path) if path is not None else urdf_path("tello.urdf")
        if not path.is_file():
            raise ValueError(f"URDF {path} does not exist")
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise ValueError(f"{path} is not a URDF (not well-formed XML: {exc})") from None
        values = {}
        for param in root.iter("param"):
            values[param.get("name")] = param.get("value")
        missing = [name for name in _PROPERTY_NAMES + ("spin",) if name not in values]
        if missing:
            raise ValueError(f"{path}: <properties> lacks {', '.join(missing)}")
        base = _find(root, "link", "base_link", path)
        if base.find("inertial/inertia") is None or base.find("collision/geometry/box") is None \
                or base.find("inertial/mass") is None:
            raise ValueError(f"{path}: base_link needs <inertial><mass/><inertia/></inertial> and a box <collision>")
        motor_xy = []
        for k in range(4):
            x, y, _ = (float(v) for v in _attribute(_find(root, "joint", f"prop{k}", path), "origin", "xyz",
                                                    path).split())
            motor_xy.append((x, y))
        inertia = {axis: float(_attribute(base, "inertial/inertia", axis, path)) for axis in ("ixx", "iyy", "izz")}
        return cls(
            mass=float(_attribute(base, "inertial/mass", "value", path)), **inertia, motor_xy=tuple(motor_xy),
            spin=tuple(float(s) for s in str(values["spin"]).split()),
            collider_half_extents=tuple(0.5 * float(v) for v in _attribute(base, "collision/geometry/box", "size",
                                                                             path).split()),
            **{name: float(str(values[name])) for name in _PROPERTY_NAMES},
        )

    @classmethod
    def from_calibration(cls, path: str | os.PathLike, urdf: str | os.PathLike | None = None) -> TelloParams:
        """The fields a `pb-pursuit calibrate` YAML fitted, on top of the URDF it was calibrated against (the one
        it records; the shipped ``tello.urdf`` if it records none) or of ``urdf`` where given. Unknown keys in
        the YAML, or a recorded URDF that no longer exists, raise ValueError."""
        calibration = read_calibration(path)
        if urdf is None and calibration.urdf is not None:
            urdf = calibration.urdf
            if not Path(urdf).is_file():
                raise ValueError(f"{path} was calibrated against the URDF {urdf}, which no longer exists; pass "
                                 f"urdf= (its new path) to TelloParams.from_calibration")
        return cls.from_urdf(urdf).replace(**calibration.params)

    def replace(self, **changes) -> TelloParams:
        """A copy with some fields changed (validated like the original)."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            known = [f.name for f in dataclasses.fields(self)]
            raise ValueError(f"unknown TelloParams field(s) {unknown}; known: {known}")
        return dataclasses.replace(self, **changes)

    @property
    def arm(self) -> float:
        """Mean distance from the centre of mass to a motor [m]."""
        return float(np.mean(np.hypot(*np.asarray(self.motor_xy).T)))

    @property
    def hover_rpm(self) -> float:
        """Motor speed at which four motors carry the weight: sqrt(m g / 4 kf)."""
        return float(np.sqrt(self.mass * GRAVITY / (4 * self.kf)))

    @property
    def thrust_to_weight(self) -> float:
        return 4 * self.kf * self.max_rpm**2 / (self.mass * GRAVITY)

    def mixer(self) -> np.ndarray:
        """Matrix M with [T, tau_x, tau_y, tau_z] = M @ f for per-motor thrusts f (body frame)."""
        x, y = np.asarray(self.motor_xy, dtype=float).T
        return np.vstack([np.ones(4), y, -x, -np.asarray(self.spin) * self.km / self.kf])

    def as_row(self) -> np.ndarray:
        """The parameters as one kernel row; `COLUMNS` names its entries."""
        row = np.empty(N_COLUMNS)
        for name, index in COLUMNS.items():
            if name.startswith(("motor_x", "motor_y", "spin", "mixer_inv")):
                continue
            row[index] = getattr(self, name)
        x, y = np.asarray(self.motor_xy, dtype=float).T
        row[COLUMNS["motor_x0"]:COLUMNS["motor_x0"] + 4] = x
        row[COLUMNS["motor_y0"]:COLUMNS["motor_y0"] + 4] = y
        row[COLUMNS["spin0"]:COLUMNS["spin0"] + 4] = self.spin
        row[COLUMNS["mixer_inv0"]:COLUMNS["mixer_inv0"] + 16] = np.linalg.inv(self.mixer()).ravel()
        return row


# Parameter changes of each dynamics preset (`pb_pursuit.common.vocabulary.DYNAMICS`) on top of the drone's own.
# "paper": the paper's Unity drones "precisely following" the velocity commands (its "high-bandwidth
# controller") with the 100 g of its Table I: a reference model of 50 ms, attitude and rate loops twice the
# Tello's and faster motors, within what stays stable under the released models' noisy, step-to-step commands
# on 100 g with Tello motors (stiffer loops saturate the motors and tip the drone over); a tilt limit of 29
# degrees (the Tello's 20 raised).
DYNAMICS = {
    "tello": {},
    "paper": {"mass": 0.1, "vel_tau_xy": 0.05, "vel_tau_z": 0.05, "vel_tau_yaw": 0.05, "vel_track_gain": 6.0,
              "vel_ki": 2.0, "att_gain": 20.0, "rate_gain_rp": 60.0, "rate_gain_yaw": 20.0, "max_tilt": 0.5,
              "motor_tau": 0.01},
}


def as_params(spec) -> TelloParams:
    """The parameters ``spec`` names: None (the shipped ``tello.urdf``), a TelloParams, or the path of a
    `pb-pursuit calibrate` YAML (`TelloParams.from_calibration`)."""
    if spec is None:
        return TelloParams.from_urdf()
    if isinstance(spec, TelloParams):
        return spec
    if isinstance(spec, (str, os.PathLike)):
        return TelloParams.from_calibration(spec)
    raise ValueError(f"params must be None, a TelloParams or the path of a calibration YAML, got {spec!r}")


def per_drone_params(spec, n_drones: int) -> list:
    """One TelloParams per drone: ``spec`` as for `as_params` (the same for every drone), or a list of
    ``n_drones`` TelloParams."""
    if spec is None or isinstance(spec, (TelloParams, str, os.PathLike)):
        return [as_params(spec)] * n_drones
    try:
        params = list(spec)
    except TypeError:
        params = None
    if params is None or len(params) != n_drones or not all(isinstance(prm, TelloParams) for prm in params):
        raise ValueError(f"params must be None, a TelloParams, the path of a calibration YAML or a list of "
                         f"{n_drones} TelloParams, got {spec!r}")
    return params


def _attribute(element, child: str, name: str, path) -> str:
    """Attribute ``name`` of the element at ``child`` below ``element``; ValueError naming the file if absent."""
    found = element.find(child)
    value = None if found is None else found.get(name)
    if value is None:
        raise ValueError(f"{path}: <{element.tag} name={element.get('name')!r}> lacks <{child} {name}=...>")
    return value


def _find(root, tag, name, path):
    for element in root.iter(tag):
        if element.get("name") == name:
            return element
    raise ValueError(f"{path}: no <{tag} name={name!r}>")


_SCALARS = ("mass", "ixx", "iyy", "izz") + _PROPERTY_NAMES
COLUMNS = {name: i for i, name in enumerate(_SCALARS)}
for _prefix, _count in (("motor_x", 4), ("motor_y", 4), ("spin", 4), ("mixer_inv", 16)):
    for _k in range(_count):
        COLUMNS[f"{_prefix}{_k}"] = len(COLUMNS)
N_COLUMNS = len(COLUMNS)
