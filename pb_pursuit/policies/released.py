"""The AMS-DRL authors' released policies (``runner.onnx``, ``chaser.onnx``: Unity ML-Agents exports) as
pb_pursuit policies: the game's observations go in, the game's normalised actions come out.

The released graphs (see NOTES.md beside them) read ``obs_0`` and answer ``continuous_actions`` (batch, 3):
runner: [p_r - p_g, p_r - p_c1, p_r - p_c2] (9, two chasers only); chaser i: [p_ci - p_r, p_ci - p_cj,
|p_ci - p_cj|] (7, one teammate only). `ReleasedPolicy` builds these from the game's observations (each
drone's yaw frame, ``frame = "yaw"``: the drones' headings during the flights are unknown, and the flights
flew no yaw) with every 3-vector expressed in the released frame by the axis convention ``axes``, and maps
the released action ``a`` back through the authors' flight script: Twist ``linear = (a[1], a[2], a[0])``, their
Tello driver's sticks roll = linear.x, pitch = linear.y, throttle = linear.z, and the Tello's stick axes (roll
right, pitch forward, throttle up), so that in the body yaw frame FLU: vx = a[2], vy = -a[1], vz = a[0], yaw
rate 0, as normalised actions. In the simulator a released action of 1 means vmax, as for every policy: the
flights' half stick (their driver scaled every stick by 0.5) belongs to the hardware link, which maps a
normalised action to sticks, not to the policy.

The axis convention is the one unknown of the flights: how the frame the observations were expressed in sat
relative to the drone (the Unity training frame is left-handed and Y up, the mocap's was re-ordered by the
flight script, and the drones' headings on the floor are not recorded). ``axes`` is a signed permutation
written as three signed axes of our yaw frame, one per released axis: "-y+z+x" means released x = -y
(right), released y = +z (up), released z = +x (forward). The action side needs no such parameter because
the sticks act in the drone's own frame; ``axes`` is the relation between the two. The default, "-y+z+x"
(Unity's left-handed frame seen from the drone: x right, y up, z forward), is the convention the sweep over
all 48 found to work for both policies (`pb-pursuit released`; the README gives the figures).

Noise: the released output is a sample mean + sigma * RandomNormalLike, clipped to +-3 and divided by 3. In
the original graph the noise is drawn inside onnxruntime from a generator it seeds once per process, and it
cannot be fed. The adapter rewires that node, in memory, into a second graph input, so the noise is still
N(0, 1) per component as in the flights but comes from ``rng`` (seeded by ``seed``, and by the Gymnasium env's
reset): same seed, same episode. ``deterministic=True`` feeds zeros, i.e. the mean action clip(mu, -3, 3) / 3.
The default is the stochastic sample the flights used.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from pb_pursuit.common.assets import find_shared
from pb_pursuit.common.checks import check_choice, check_observations
from pb_pursuit.common.vocabulary import ACT_DIMS, ROLES
from pb_pursuit.policies.files import onnx_session

ML_AGENTS_INPUT, ML_AGENTS_OUTPUT = "obs_0", "continuous_actions"
NOISE_INPUT = "noise"
OBS_WIDTHS = {"runner": 9, "chaser": 7}
RELEASED_DIR_ENV = "PB_PURSUIT_AMS_DRL_RELEASED"
RELEASED_DIR = Path("reference") / "ams-drl-released"  # inside shared/
_AXIS_LETTERS = "xyz"
ALL_AXES = tuple(
    "".join(("+" if s > 0 else "-") + _AXIS_LETTERS[i] for s, i in zip(signs, perm))
    for perm in itertools.permutations(range(3)) for signs in itertools.product((1, -1), repeat=3)
)
DEFAULT_AXES = "-y+z+x"
# released action a -> sticks (roll, pitch, throttle) = (a[1], a[2], a[0]) -> FLU (pitch, -roll, throttle)
FLIGHT_ACTION_TO_FLU = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


def is_ml_agents(model) -> bool:
    """Whether an onnx.ModelProto is an ML-Agents export (input obs_0, output continuous_actions)."""
    return (any(i.name == ML_AGENTS_INPUT for i in model.graph.input)
            and any(o.name == ML_AGENTS_OUTPUT for o in model.graph.output))


def axes_matrix(axes) -> np.ndarray:
    """The (3, 3) signed permutation for ``axes`` (a name such as "-y+z+x", or a matrix): row k is released
    axis k in our yaw frame, so a vector v of ours is ``axes_matrix(axes) @ v`` in the released frame."""
    if isinstance(axes, str):
        if axes not in ALL_AXES:
            raise ValueError(f"axes must be three signed axes such as {DEFAULT_AXES!r} (each of x, y, z once), "
                             f"got {axes!r}")
        matrix = np.zeros((3, 3))
        for row in range(3):
            sign, letter = axes[2 * row], axes[2 * row + 1]
            matrix[row, _AXIS_LETTERS.index(letter)] = 1.0 if sign == "+" else -1.0
        return matrix
    matrix = np.asarray(axes, dtype=float)
    if matrix.shape != (3, 3) or not (np.all(np.isin(matrix, (-1.0, 0.0, 1.0)))
                                      and np.all(np.abs(matrix).sum(axis=0) == 1)
                                      and np.all(np.abs(matrix).sum(axis=1) == 1)):
        raise ValueError(f"axes must be a name such as {DEFAULT_AXES!r} or a 3x3 signed permutation matrix, "
                         f"got {axes!r}")
    return matrix


def axes_name(matrix) -> str:
    """The name of a signed permutation matrix (inverse of `axes_matrix`)."""
    m = axes_matrix(matrix)
    return "".join(("+" if m[r].sum() > 0 else "-") + _AXIS_LETTERS[int(np.flatnonzero(m[r])[0])] for r in range(3))


def find_released(role: str) -> Path:
    """The released ``runner.onnx`` or ``chaser.onnx``: in $PB_PURSUIT_AMS_DRL_RELEASED, else in
    shared/reference/ams-drl-released in or beside the checkout or the working directory."""
    check_choice("role", role, ROLES)
    return find_shared(RELEASED_DIR, RELEASED_DIR_ENV, f"{role}.onnx")


def noise_fed_graph(model) -> bytes:
    """The released graph with its RandomNormalLike node turned into the input ``noise`` (batch, 3) and only
    ``continuous_actions`` as output (serialised; ``model`` is left untouched)."""
    import onnx
    from onnx.utils import Extractor

    graph_model = onnx.ModelProto()
    graph_model.CopyFrom(model)
    graph = graph_model.graph
    samplers = [n for n in graph.node if n.op_type == "RandomNormalLike"]
    if len(samplers) != 1:
        raise ValueError(f"expected one RandomNormalLike node in the released graph, found {len(samplers)}")
    sampled = samplers[0].output[0]
    graph.node.remove(samplers[0])
    for node in graph.node:
        for k, name in enumerate(node.input):
            if name == sampled:
                node.input[k] = NOISE_INPUT
    graph.input.append(onnx.helper.make_tensor_value_info(NOISE_INPUT, onnx.TensorProto.FLOAT, ["batch", 3]))
    extracted = Extractor(graph_model).extract_model([ML_AGENTS_INPUT, NOISE_INPUT], [ML_AGENTS_OUTPUT])
    return extracted.SerializeToString()


class ReleasedPolicy:
    """One of the authors' released policies behind the game's interface (see the module docstring).

    Args:
        path: the released .onnx file. role: "runner" (obs_0 width 9) or "chaser" (width 7).
        n_chasers: must be 2, the released layout. act_dim: 3 or 4 (yaw rate 0).
        seed: seeds ``rng``, which draws the action noise. axes: the axis convention (default
        `DEFAULT_AXES`, the finding).
        deterministic: feed zero noise, i.e. act with the mean. model: the file's onnx.ModelProto if
        already read.
    """

    frame = "yaw"
    velocities = False
    history = 1

    def __init__(self, path, role: str, n_chasers: int = 2, act_dim: int = 4, seed=None, axes=DEFAULT_AXES,
                 deterministic: bool = False, intra_op_threads: int = 1,
                 model=None):
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        if n_chasers != 2:
            raise ValueError(f"the released {role} observes exactly two chasers (its layout has one teammate per "
                             f"chaser and two chaser vectors per runner); n_chasers must be 2, got {n_chasers!r}")
        if act_dim not in ACT_DIMS:
            raise ValueError(f"act_dim must be one of {ACT_DIMS}, got {act_dim!r}")
        if not isinstance(deterministic, bool):
            raise TypeError(f"deterministic must be True or False, got {deterministic!r}")
        rot = axes_matrix(axes)
        if model is None:
            import onnx

            model = onnx.load(path)
        if not is_ml_agents(model):
            raise ValueError(f"{path} is not an ML-Agents export (input {ML_AGENTS_INPUT}, output {ML_AGENTS_OUTPUT})")
        obs_input = next(i for i in model.graph.input if i.name == ML_AGENTS_INPUT)
        dims = obs_input.type.tensor_type.shape.dim
        if len(dims) != 2:
            raise ValueError(f"{path}: its input {ML_AGENTS_INPUT} has {len(dims)} dimension(s); a released model's "
                             f"is (batch, observation width)")
        width = dims[1].dim_value
        if width != OBS_WIDTHS[role]:
            played = {w: r for r, w in OBS_WIDTHS.items()}.get(width, "unknown")
            raise ValueError(f"{path} observes {width} values: a released {played} policy, not a {role} "
                             f"(released runner: {OBS_WIDTHS['runner']}, chaser: {OBS_WIDTHS['chaser']})")
        self.path, self.role, self.n_chasers, self.act_dim = Path(path), role, n_chasers, act_dim
        self.axes, self.deterministic = axes_name(rot), deterministic
        self.rng = np.random.default_rng(seed)
        self.session = onnx_session(noise_fed_graph(model), intra_op_threads, str(path))
        # observation of the game @ _obs_map = released observation, less the chaser's separation norm
        if role == "runner":
            self._obs_map = np.kron(np.eye(3), -rot.T)
        else:  # game [p_cj - p_ci, p_r - p_ci] -> released [p_ci - p_r, p_ci - p_cj]
            self._obs_map = np.kron(np.array([[0.0, 1.0], [1.0, 0.0]]), -rot.T)
        self._act_map = np.zeros((3, act_dim))
        self._act_map[:, :3] = FLIGHT_ACTION_TO_FLU.T

    def released_observations(self, obs_batch) -> np.ndarray:
        """The game's observations (batch, 9 runner | 6 chaser), yaw frame, as the released ``obs_0``."""
        obs = check_observations(self.path.name, obs_batch, self._obs_map.shape[0],
                                 note=f" (the {self.role} observation of a game with 2 chasers, velocities=False, "
                                      f"history=1)")
        released = obs @ self._obs_map
        if self.role == "chaser":
            released = np.concatenate([released, np.linalg.norm(obs[:, :3], axis=1, keepdims=True)], axis=1)
        return released.astype(np.float32)

    def game_actions(self, released_actions) -> np.ndarray:
        """Released actions (batch, 3) in [-1, 1] as the game's normalised (batch, act_dim) actions."""
        return (np.asarray(released_actions, dtype=float) @ self._act_map).astype(np.float32)

    def released_actions(self, obs_batch) -> np.ndarray:
        """The released graph's own output (batch, 3) for the game's observations."""
        obs = self.released_observations(obs_batch)
        noise = (np.zeros((len(obs), 3), np.float32) if self.deterministic
                 else self.rng.standard_normal((len(obs), 3), dtype=np.float32))
        return np.asarray(self.session.run([ML_AGENTS_OUTPUT], {ML_AGENTS_INPUT: obs, NOISE_INPUT: noise})[0])

    def act(self, obs_batch) -> np.ndarray:
        return self.game_actions(self.released_actions(obs_batch))

    def __repr__(self):
        return (f"ReleasedPolicy({str(self.path)!r}, role={self.role!r}, axes={self.axes!r}, "
                f"deterministic={self.deterministic})")
