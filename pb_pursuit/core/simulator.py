"""The Simulator: N Tellos in the arena, stepped by PyBullet. The only module that talks to PyBullet.

Each control step (1/ctrl_hz s) runs pyb_hz/ctrl_hz physics substeps. Every substep, for all drones at once:
one ray per drone finds the surface below (ground effect), one compiled call (`pb_pursuit.core.kernel.substep`)
runs the onboard controller, motor lag, thrust, drag and downwash, two PyBullet calls per drone apply the
resulting wrench, PyBullet steps, and the drones' new states and contacts are read back.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import sys

import numpy as np
import pybullet as p

from pb_pursuit.common.assets import urdf_path
from pb_pursuit.common.checks import check_array, check_choice, check_count
from pb_pursuit.common.vocabulary import PHYSICS
from pb_pursuit.core import controller, kernel
from pb_pursuit.core.arena import ArenaConfig
from pb_pursuit.core.camera import Camera
from pb_pursuit.core.params import GRAVITY, per_drone_params

RUNNER_COLOR = (0.95, 0.95, 0.95, 1.0)
CHASER_COLOR = (0.15, 0.35, 0.95, 1.0)
TARGET_COLOR = (0.85, 0.1, 0.1, 1.0)
TAGGED_TARGET_SIZE = (0.2, 0.2, 0.2)  # the box that target_box.urdf models, AprilTag on its four side faces
# Collision filter groups: the room and the target touch only drones (never each other, which would cost a
# narrow-phase test per substep); ground-effect rays see only the room and the target. Drones take group 1
# because a ray belongs to group 1 and a body is only hit by rays its mask admits.
_DRONE_GROUP, _STATIC_GROUP = 1, 2


@dataclasses.dataclass(frozen=True)
class SimState:
    """A snapshot of all drones: pos (n,3) m and vel (n,3) m/s in the world frame, quat (n,4) xyzw, rpy (n,3)
    rad, ang_vel (n,3) rad/s in the body frame, rpm (n,4) actual motor speeds, t s since reset."""

    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    rpy: np.ndarray
    ang_vel: np.ndarray
    rpm: np.ndarray
    t: float


class Simulator:
    """Tello drones in a PyBullet room, flown through their onboard velocity controller or per-motor rpm.

    Args:
        n_drones: number of drones (>= 1). Drone 0 is drawn white (the runner), the others blue.
        physics: "pyb" (thrust and yaw torque only), "drag", "downwash", "ground" (pyb plus that effect), or
            "full" (all three).
        pyb_hz, ctrl_hz: physics and control rates; pyb_hz must be a multiple of ctrl_hz.
        gui: open PyBullet's GUI instead of the headless DIRECT mode.
        params: None (the shipped tello.urdf), one TelloParams for all drones (or the path of a calibration
            YAML), or a list with one per drone.
        seed: seeds ``np_random``, the generator for any random draw made on the simulator's behalf.
        arena: the room (ArenaConfig); default the paper's 5 x 5 x 3 m.
        colors: one RGBA per drone, overriding the runner/chaser colours.
    """

    def __init__(self, n_drones: int, physics: str = "full", pyb_hz: int = 240, ctrl_hz: int = 48,
                 gui: bool = False, params=None, seed: int | None = None, arena: ArenaConfig | None = None,
                 colors=None):
        check_count("n_drones", n_drones, minimum=1)
        check_choice("physics", physics, PHYSICS)
        check_count("pyb_hz [Hz]", pyb_hz, minimum=1)
        check_count("ctrl_hz [Hz]", ctrl_hz, minimum=1)
        if pyb_hz % ctrl_hz:
            raise ValueError(f"pyb_hz ({pyb_hz}) must be a multiple of ctrl_hz ({ctrl_hz})")
        self.n_drones = int(n_drones)
        self.physics = physics
        self.pyb_hz, self.ctrl_hz = int(pyb_hz), int(ctrl_hz)
        self.substeps = self.pyb_hz // self.ctrl_hz
        self.dt = 1.0 / self.pyb_hz
        self.params = per_drone_params(params, self.n_drones)
        self.arena = arena if arena is not None else ArenaConfig()
        if colors is not None and len(colors) != self.n_drones:
            raise ValueError(f"colors must hold one RGBA per drone ({self.n_drones}), got {len(colors)}")
        self.np_random = np.random.default_rng(seed)

        self._flags = kernel.PHYSICS_FLAGS[physics]
        n = self.n_drones
        self._state = np.zeros((n, kernel.STATE_WIDTH))
        # the drones' state rows (n, 13) after the last step, a read-only view that later steps overwrite:
        # columns `kernel.POS` (3), `kernel.QUAT` (4, xyzw), `kernel.VEL` (3), `kernel.ANG` (3, world). For hot
        # paths that would otherwise copy positions, velocities and headings apart (an attribute, not a
        # property: the env reads it on every step)
        self.rows = self._state.view()
        self.rows.flags.writeable = False
        self._cmd = np.zeros((n, 4))
        self._rpm_cmd = np.zeros((n, 4))
        self._rpm = np.zeros((n, 4))
        self._controller_memory = np.zeros((n, controller.MEMORY_WIDTH))
        self._armed = np.ones(n, dtype=bool)
        self._ray_fraction = np.ones(n)
        self._wrench = np.zeros((n, 6))
        self._disturbance = np.zeros((n, 3))
        self._link = None
        self._substep_count = 0
        self._contacts: set = set()

        self._client = p.connect(p.GUI if gui else p.DIRECT)
        if self._client < 0:
            raise RuntimeError("PyBullet could not connect (GUI mode needs a display)")
        try:
            self._build_world(colors)
            self._apply_params(self.params)
        except Exception:
            p.disconnect(self._client)
            raise
        self.reset(self._default_positions())

    # ---------------------------------------------------------------- construction
    def _build_world(self, colors):
        c = self._client
        p.setGravity(0, 0, -GRAVITY, physicsClientId=c)
        p.setTimeStep(self.dt, physicsClientId=c)
        self._labels = {}
        for label, centre, half in self.arena.slabs():
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
            visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=(0.8, 0.8, 0.78, 1.0)
                                         if label == "floor" else (0.92, 0.92, 0.9, 0.3), physicsClientId=c)
            body = p.createMultiBody(0, shape, visual, centre, physicsClientId=c)
            self._labels[body] = label
        self.target_id = self._build_target()
        self._labels[self.target_id] = "target"
        self._target_top = self.arena.target_position[2] + float(self.arena.target_half_extents[2])
        for body in self._labels:
            p.setCollisionFilterGroupMask(body, -1, _STATIC_GROUP, _DRONE_GROUP, physicsClientId=c)
        tello = str(urdf_path("tello.urdf"))
        self.drone_ids = []
        for i in range(self.n_drones):
            # Props are visual only: merging the fixed prop links keeps each drone a single rigid body.
            with _native_stdout_silenced():  # the merge reports each link on the C library's stdout
                body = p.loadURDF(tello, (0.0, 0.0, 1.0), flags=p.URDF_MERGE_FIXED_LINKS, physicsClientId=c)
            p.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
            p.setCollisionFilterGroupMask(body, -1, _DRONE_GROUP, _STATIC_GROUP | _DRONE_GROUP,
                                          physicsClientId=c)
            color = colors[i] if colors is not None else (RUNNER_COLOR if i == 0 else CHASER_COLOR)
            p.changeVisualShape(body, -1, rgbaColor=color, physicsClientId=c)
            self._labels[body] = i
            self.drone_ids.append(body)

    def _build_target(self) -> int:
        """The target box: the shipped 20 cm cube with its AprilTag faces, or a plain red box of the arena's
        ``target_size`` when that differs (the flights' 20 x 30 x 20 cm parcel)."""
        c = self._client
        if np.allclose(self.arena.target_size, TAGGED_TARGET_SIZE):
            return p.loadURDF(str(urdf_path("target_box.urdf")), self.arena.target_position, useFixedBase=True,
                              physicsClientId=c)
        half = self.arena.target_half_extents.tolist()
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=TARGET_COLOR, physicsClientId=c)
        return p.createMultiBody(0, shape, visual, self.arena.target_position, physicsClientId=c)

    def _default_positions(self):
        """Where drones wait before the first reset, 1 m above the floor's centre: up to three on a line across
        1 m, more on a square grid 0.5 m apart (colliders never overlap)."""
        n = self.n_drones
        if n <= 3:
            return np.column_stack([np.linspace(-0.5, 0.5, n) * (n > 1), np.zeros(n), np.ones(n)])
        columns = int(np.ceil(np.sqrt(n)))
        row, column = np.divmod(np.arange(n), columns)
        rows = int(np.ceil(n / columns))
        return np.column_stack([(column - (columns - 1) / 2) * 0.5, (row - (rows - 1) / 2) * 0.5, np.ones(n)])

    # ---------------------------------------------------------------- episode control
    def reset(self, positions, yaws=None, velocities=None, target=None) -> SimState:
        """Place the drones (and optionally the target box centre) and start every motor at hover rpm.

        positions (n, 3) m inside the room, yaws (n,) rad (default 0), velocities (n, 3) m/s world frame
        (default 0), target (3,) m. Nothing changes if any argument is invalid.
        """
        n = self.n_drones
        positions = check_array("positions", positions, (n, 3))
        yaws = np.zeros(n) if yaws is None else check_array("yaws", yaws, (n,))
        velocities = np.zeros((n, 3)) if velocities is None else check_array("velocities", velocities, (n, 3))
        clear = self._clearance(yaws)
        if not self.arena.contains(positions, margin=clear):
            raise ValueError(f"positions must keep every drone's collider inside the room "
                             f"{self.arena.bounds().tolist()} (each centre at least {clear.round(3).tolist()} m from "
                             f"the walls, floor and ceiling at its heading), got {positions.tolist()}")
        if target is not None:
            target = check_array("target", target, (3,))
            if not self.arena.contains(target, margin=self.arena.target_half_extent):
                raise ValueError(f"target must lie inside the room {self.arena.bounds().tolist()}, got "
                                 f"{target.tolist()}")
            p.resetBasePositionAndOrientation(self.target_id, target.tolist(), (0, 0, 0, 1),
                                              physicsClientId=self._client)
            self._target_top = float(target[2]) + float(self.arena.target_half_extents[2])
        for body, pos, yaw, vel in zip(self.drone_ids, positions, yaws, velocities):
            quat = p.getQuaternionFromEuler((0.0, 0.0, float(yaw)))
            p.resetBasePositionAndOrientation(body, pos.tolist(), quat, physicsClientId=self._client)
            p.resetBaseVelocity(body, vel.tolist(), (0.0, 0.0, 0.0), physicsClientId=self._client)
        hover = np.array([prm.hover_rpm for prm in self.params])[:, None]
        self._rpm[:] = hover
        self._rpm_cmd[:] = hover
        self._cmd[:] = 0.0
        self._controller_memory[:] = 0.0
        self._armed[:] = True
        self._disturbance[:] = 0.0
        if self._link is not None:
            self._link.clear()
        self._substep_count = 0
        self._contacts = set()
        self._read_states()
        return self.state

    def _clearance(self, yaws) -> np.ndarray:
        """(n, 3) how far each drone's centre must stay from the room's surfaces for its level box collider,
        turned to ``yaws``, to lie inside the room."""
        hx, hy, hz = np.array([prm.collider_half_extents for prm in self.params], dtype=float).T
        c, s = np.abs(np.cos(yaws)), np.abs(np.sin(yaws))
        return np.column_stack([hx * c + hy * s, hx * s + hy * c, hz])

    def set_params(self, params) -> None:
        """Give the drones new parameters: one TelloParams for all or a list with one per drone (a domain
        randomisation draw, a calibration). Mass and inertia go to PyBullet, everything else to the kernel,
        from the next step on; call it before `reset` so that the motors start at the new hover rpm."""
        self._apply_params(per_drone_params(params, self.n_drones))

    def _apply_params(self, new: list) -> None:
        """Mass and inertia to PyBullet, the kernel's parameter rows, the ground-effect ray length."""
        rows = np.ascontiguousarray(np.stack([prm.as_row() for prm in new]))
        for body, prm in zip(self.drone_ids, new):
            p.changeDynamics(body, -1, mass=prm.mass, localInertiaDiagonal=(prm.ixx, prm.iyy, prm.izz),
                             physicsClientId=self._client)
        self.params, self._param_rows = new, rows
        self._ray_length = max(prm.ground_effect_height for prm in new)

    def set_command_link(self, link) -> None:
        """Route velocity commands through ``link`` (a `pb_pursuit.perturb.latency.CommandLink`: per-drone delays in
        substeps, drops), or directly again with None. `reset` empties the link."""
        self._link = link

    def set_disturbance(self, forces) -> None:
        """External forces (n, 3) [N, world frame] on the drones' centres of mass, held until changed or reset
        (gusts)."""
        self._disturbance[:] = check_array("forces", forces, (self.n_drones, 3))

    def step(self, vel_cmd) -> None:
        """Fly one control step with velocity commands (n, 4): body (yaw-frame, FLU) vx, vy, vz [m/s] and yaw
        rate [rad/s], tracked by each drone's onboard controller (clipped at its vmax / yaw_rate_max)."""
        self.step_prechecked(check_array("vel_cmd", vel_cmd, (self.n_drones, 4)))

    def step_prechecked(self, vel_cmd: np.ndarray) -> None:
        """`step` for a caller that has made ``vel_cmd`` a finite float64 (n, 4) array itself, as the game env
        does when it clips and scales the actions: it flies without the second check. Anything else must go
        through `step`."""
        if self._link is None:
            self._cmd[:] = vel_cmd
        else:
            self._link.send(vel_cmd, self._substep_count)
        self._advance(self._flags | kernel.CONTROLLER)

    def step_rpm(self, rpm) -> None:
        """Fly one control step with motor speed commands (n, 4) [rpm] in [0, max_rpm], through the motor lag."""
        rpm = check_array("rpm", rpm, (self.n_drones, 4))
        max_rpm = np.array([prm.max_rpm for prm in self.params])[:, None]
        if np.any(rpm < 0) or np.any(rpm > max_rpm):
            raise ValueError(f"rpm must lie in [0, max_rpm] = [0, {max_rpm.ravel().tolist()}], got {rpm.tolist()}")
        self._rpm_cmd[:] = rpm
        self._advance(self._flags)

    def cut_motors(self, drones) -> None:
        """Stop the motors of the drones selected by ``drones`` ((n,) bool mask) until the next reset, as a
        crashed drone's firmware does; the others fly on."""
        self._armed &= ~self._drone_mask(drones)

    def arm_motors(self, drones) -> None:
        """Start the motors of the drones selected by ``drones`` ((n,) bool mask) again after `cut_motors`, as a
        drone's firmware does at its next takeoff (a reset starts every drone's), their onboard controllers
        starting afresh: meanwhile their integrators wound up against motors that did not turn."""
        mask = self._drone_mask(drones)
        self._armed |= mask
        self._controller_memory[mask] = 0.0

    def _drone_mask(self, drones) -> np.ndarray:
        mask = np.asarray(drones)
        if mask.shape != (self.n_drones,) or mask.dtype != bool:
            raise ValueError(f"drones must be a boolean mask of shape ({self.n_drones},), got {mask!r}")
        return mask

    def _advance(self, flags):
        c = self._client
        apply_force, apply_torque, world = p.applyExternalForce, p.applyExternalTorque, p.WORLD_FRAME
        step, contact_points = p.stepSimulation, p.getContactPoints
        ground = flags & kernel.GROUND
        link = self._link if flags & kernel.CONTROLLER else None
        disturbed = self._disturbance.any()
        self._contacts = set()
        for _ in range(self.substeps):
            if ground:
                self._measure_rotor_height()
            if link is not None:
                self._cmd[:] = link.current(self._substep_count)
            kernel.substep(self._param_rows, self._state, self._cmd, self._rpm_cmd, self._rpm, self._controller_memory,
                           self._armed, self._ray_fraction, self._ray_length, flags, self.dt, GRAVITY, self._wrench)
            if disturbed:
                self._wrench[:, :3] += self._disturbance
            for body, w, pos in zip(self.drone_ids, self._wrench.tolist(), self._pos_rows):
                apply_force(body, -1, w[0:3], pos, world, c)
                apply_torque(body, -1, w[3:6], world, c)
            step(c)
            self._substep_count += 1
            touching = contact_points(physicsClientId=c)
            if touching:
                self._record_contacts(touching)
            self._read_states()

    def _read_states(self):
        c = self._client
        get_pose, get_velocity = p.getBasePositionAndOrientation, p.getBaseVelocity
        rows, positions = [], []
        for body in self.drone_ids:
            pos, orn = get_pose(body, c)
            lin, ang = get_velocity(body, c)
            rows.append(pos + orn + lin + ang)
            positions.append(pos)
        self._state[:] = rows
        self._pos_rows = positions

    def _measure_rotor_height(self):
        """Cast a ray straight down from each drone that could be within ray range of the floor or the target's
        top (walls and ceiling cannot be below a drone); the kernel turns hit fractions into rotor heights."""
        reach = self._ray_length
        lowest = max(0.0, self._target_top) + reach
        low = [i for i, pos in enumerate(self._pos_rows) if pos[2] < lowest]
        self._ray_fraction.fill(1.0)
        if not low:
            return
        starts = [self._pos_rows[i] for i in low]
        hits = p.rayTestBatch(starts, [(x, y, z - reach) for x, y, z in starts], numThreads=1,
                              collisionFilterMask=_STATIC_GROUP, physicsClientId=self._client)
        for i, hit in zip(low, hits):
            self._ray_fraction[i] = hit[2]

    def _record_contacts(self, touching):
        labels = self._labels
        for point in touching:
            a, b = labels[point[1]], labels[point[2]]  # every body in the world has a label
            if isinstance(a, str) and isinstance(b, str):
                continue
            if isinstance(a, str):
                a, b = b, a
            self._contacts.add((min(a, b), max(a, b)) if isinstance(b, int) else (a, b))

    # ---------------------------------------------------------------- read-out
    @property
    def state(self) -> SimState:
        """The drones' state after the last step (a snapshot: later steps do not change it)."""
        s = self._state
        rpy, ang_vel = np.empty((self.n_drones, 3)), np.empty((self.n_drones, 3))
        kernel.attitude_readout(s, rpy, ang_vel)
        return SimState(pos=s[:, kernel.POS:kernel.POS + 3].copy(), vel=s[:, kernel.VEL:kernel.VEL + 3].copy(),
                        quat=s[:, kernel.QUAT:kernel.QUAT + 4].copy(), rpy=rpy, ang_vel=ang_vel,
                        rpm=self._rpm.copy(), t=self._substep_count / self.pyb_hz)

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) world positions after the last step [m]: a copy, much cheaper than `state` when that is all
        that is needed."""
        return self._state[:, kernel.POS:kernel.POS + 3].copy()

    @property
    def velocities(self) -> np.ndarray:
        """(n, 3) world velocities after the last step [m/s], a copy."""
        return self._state[:, kernel.VEL:kernel.VEL + 3].copy()

    @property
    def yaws(self) -> np.ndarray:
        """(n,) headings after the last step [rad], as ``state.rpy[:, 2]`` but without building the state."""
        yaws = np.empty(self.n_drones)
        kernel.yaw_readout(self._state, yaws)
        return yaws

    @property
    def contacts(self) -> list:
        """What touched during the last step: (i, j) drone pairs with i < j and (i, label) with label in
        "wall", "floor", "ceiling", "target"; sorted, each pair once."""
        if not self._contacts:
            return []
        return sorted(self._contacts, key=lambda pair: (pair[0], str(pair[1])))

    @property
    def client(self) -> int:
        """The PyBullet physics client id (for rendering); RuntimeError once the simulator is closed."""
        if self._client is None:
            raise RuntimeError("the simulator is closed: it has no PyBullet client any more")
        return self._client

    def render(self, camera=None) -> np.ndarray:
        """An (height, width, 3) uint8 RGB image of the scene through ``camera`` (a `pb_pursuit.core.camera.Camera`;
        default `Camera.overlooking(self.arena)`, 320 x 240): PyBullet's TinyRenderer in DIRECT mode (headless,
        no display or GPU needed), the OpenGL renderer when the GUI is open. The runner is drawn white, the
        chasers blue, the target box red with its AprilTag."""
        camera = Camera.overlooking(self.arena) if camera is None else camera
        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a pb_pursuit.core.camera.Camera or None, got {type(camera).__name__}")
        c = self._client
        view = p.computeViewMatrix(camera.eye, camera.target, camera.up, physicsClientId=c)
        projection = p.computeProjectionMatrixFOV(np.degrees(camera.fov), camera.width / camera.height,
                                                  camera.near, camera.far, physicsClientId=c)
        gui = p.getConnectionInfo(c)["connectionMethod"] == p.GUI
        _, _, rgba, _, _ = p.getCameraImage(camera.width, camera.height, view, projection,
                                            renderer=p.ER_BULLET_HARDWARE_OPENGL if gui else p.ER_TINY_RENDERER,
                                            flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=c)
        return np.asarray(rgba, dtype=np.uint8).reshape(camera.height, camera.width, 4)[:, :, :3].copy()

    def close(self):
        if self._client is not None and p.isConnected(self._client):
            p.disconnect(self._client)
        self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@contextlib.contextmanager
def _native_stdout_silenced():
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
