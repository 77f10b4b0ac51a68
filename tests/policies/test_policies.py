"""File-backed policies: our ONNX exports and their metadata, SB3 .zip models, and the authors' released
ML-Agents policies behind the adapter (layouts, action mapping, noise, axis convention in the simulator)."""
import io

import gymnasium as gym
import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from onnx import numpy_helper

import pb_pursuit  # noqa: F401  (registers the envs)
from pb_pursuit import game, policies
from pb_pursuit.policies import files as policy_files
from pb_pursuit.policies import released as ams_drl_released
from pb_pursuit.policies.released import ReleasedPolicy


def _released(role):
    try:
        return ams_drl_released.find_released(role)
    except FileNotFoundError:
        return None


RUNNER_ONNX, CHASER_ONNX = _released("runner"), _released("chaser")
needs_released = pytest.mark.skipif(RUNNER_ONNX is None or CHASER_ONNX is None,
                                    reason="needs the authors' released ONNX files "
                                           "(../shared/reference/ams-drl-released or $PB_PURSUIT_AMS_DRL_RELEASED)")


# ------------------------------------------------------------------------------------------ our own files
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny PPO trained for 256 steps on RunnerNav-v0, saved as .zip and exported to .onnx."""
    from stable_baselines3 import PPO

    env = gym.make("pb_pursuit/RunnerNav-v0", max_steps=100)
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0, device="cpu",
                policy_kwargs={"net_arch": [32, 32]})
    model.learn(256)
    folder = tmp_path_factory.mktemp("policy")
    model.save(folder / "runner.zip")
    onnx_path = policy_files.export_sb3(model, folder / "runner.onnx", role="runner", n_chasers=0, frame="yaw")
    obs = np.array([env.reset(seed=s)[0] for s in range(8)] + [env.observation_space.sample() for _ in range(56)])
    env.close()
    return {"model": model, "zip": folder / "runner.zip", "onnx": onnx_path, "obs": obs, "folder": folder}


def test_sb3_zip_and_its_onnx_export_give_the_same_actions(trained):
    from_zip = policies.load(trained["zip"], role="runner", n_chasers=0)
    from_onnx = policies.load(str(trained["onnx"]), role="runner", n_chasers=0)
    assert isinstance(from_zip, policy_files.SB3Policy) and isinstance(from_onnx, policy_files.OnnxPolicy)
    obs = trained["obs"]
    expected, _ = trained["model"].predict(obs, deterministic=True)
    zip_actions, onnx_actions = from_zip.act(obs), from_onnx.act(obs)
    assert zip_actions.shape == onnx_actions.shape == (len(obs), 4)
    assert np.abs(zip_actions - expected).max() < 1e-6
    assert np.abs(onnx_actions - zip_actions).max() < 1e-5
    assert np.ptp(onnx_actions, axis=0).min() > 1e-3  # the actions depend on the observation
    assert from_onnx.frame == from_zip.frame == "yaw"
    assert policies.load(trained["zip"], role="runner", n_chasers=0, frame="world").frame == "world"
    assert from_onnx.act(obs[0]).shape == (1, 4)
    for policy in (from_zip, from_onnx):  # a drone must never be sent an action computed from NaN
        with pytest.raises(ValueError, match="non-finite observations"):
            policy.act(np.full_like(obs[:1], np.nan))


def test_onnx_metadata_round_trip_keeps_foreign_keys(trained):
    model = onnx.load(trained["onnx"])
    del model.metadata_props[:]
    entry = model.metadata_props.add()
    entry.key, entry.value = "author", "someone"
    policy_files.export_metadata(model, role="chaser", n_chasers=3, act_dim=3, frame="yaw", obs_dim=2 * 9,
                                 history=2)
    policy_files.export_metadata(model, role="chaser", n_chasers=3, act_dim=3, frame="yaw", obs_dim=3 * 12,
                                 velocities=True, history=3)
    assert policy_files.read_metadata(model) == {"role": "chaser", "n_chasers": 3, "act_dim": 3, "frame": "yaw",
                                                 "velocities": True, "history": 3, "obs_dim": 36}
    assert [p.key for p in model.metadata_props].count("pb_pursuit.obs_dim") == 1
    assert {p.key: p.value for p in model.metadata_props}["author"] == "someone"
    del model.metadata_props[:]
    assert policy_files.read_metadata(model) is None


@pytest.mark.parametrize("field, value", [("role", "pilot"), ("n_chasers", -1), ("act_dim", 2), ("frame", "body"),
                                          ("obs_dim", 5), ("obs_dim", 18), ("velocities", "yes"), ("history", 0)])
def test_export_metadata_rejects_a_bad_contract(field, value, trained):
    contract = {"role": "runner", "n_chasers": 2, "act_dim": 4, "frame": "world", "obs_dim": 9, field: value}
    model = onnx.load(trained["onnx"])
    del model.metadata_props[:]
    with pytest.raises(ValueError, match=field):
        policy_files.export_metadata(model, **contract)
    assert not model.metadata_props  # nothing half-applied


@pytest.mark.parametrize("request_kwargs, match", [
    ({"role": "chaser", "n_chasers": 0}, "role='runner'"),
    ({"role": "runner", "n_chasers": 2}, "n_chasers=0"),
    ({"role": "runner", "n_chasers": 0, "act_dim": 3}, "act_dim=4"),
])
def test_onnx_contract_mismatch_raises(trained, request_kwargs, match):
    with pytest.raises(ValueError, match=match):
        policies.load(trained["onnx"], **request_kwargs)


def test_onnx_without_metadata_or_with_a_wrong_width_raises(trained):
    model = onnx.load(trained["onnx"])
    del model.metadata_props[:]
    bare = policy_files.save_onnx(model, trained["folder"] / "bare.onnx")
    with pytest.raises(ValueError, match="no pb_pursuit metadata"):
        policies.load(bare, role="runner", n_chasers=0)
    # a 3-wide graph that claims to observe a runner with one chaser (6 values)
    policy_files.export_metadata(model, role="runner", n_chasers=1, act_dim=4, frame="world", obs_dim=6)
    liar = policy_files.save_onnx(model, trained["folder"] / "liar.onnx")
    with pytest.raises(ValueError, match="obs_dim=6"):
        policies.load(liar, role="runner", n_chasers=1)
    good = policies.load(trained["onnx"], role="runner", n_chasers=0)
    with pytest.raises(ValueError, match=r"obs_batch must have shape \(batch, 3\)"):
        good.act(np.zeros((2, 6)))


class _Planted:
    """Unpickled, it leaves a file behind: what a hostile .zip would do instead."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _rewritten_zip(source, target, edit=None, **entries):
    """A copy of the SB3 zip ``source`` whose data entry ``edit(data)`` has changed and whose entries named in
    ``entries`` (``policy_pth`` for policy.pth) hold the bytes given instead."""
    import json
    import zipfile

    replaced = {name.replace("_pth", ".pth"): content for name, content in entries.items()}
    with zipfile.ZipFile(source) as original, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as copy:
        for name in original.namelist():
            content = replaced.get(name, original.read(name))
            if name == "data" and edit is not None:
                data = json.loads(content)
                edit(data)
                content = json.dumps(data).encode()
            copy.writestr(name, content)
    return target


def _saved_weights(trained, change):
    """policy.pth's bytes with the trained model's weights as ``change(state_dict)`` returns them."""
    import torch

    buffer = io.BytesIO()
    torch.save(change(dict(trained["model"].policy.state_dict())), buffer)
    return buffer.getvalue()


def _kwargs(change):
    """_rewritten_zip's arguments for a zip whose policy_kwargs ``change(kwargs)`` has changed."""
    def edit(data):
        change(data["policy_kwargs"])
    return {"edit": edit}


def _nested(depth: int) -> bytes:
    return b'{"policy_class": ' + b"[" * depth + b"]" * depth + b"}"


def _unsupported_compression(path):
    """The zip at ``path`` with its data entry marked compressed by method 99 (AES), in both of its headers."""
    import struct
    import zipfile

    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("data")
        local, central = info.header_offset + 8, archive.start_dir
    raw = bytearray(path.read_bytes())
    raw[local:local + 2] = struct.pack("<H", 99)
    at = raw.index(b"PK\x01\x02", central)
    while raw[at + 46:at + 50] != b"data":
        at = raw.index(b"PK\x01\x02", at + 4)
    raw[at + 10:at + 12] = struct.pack("<H", 99)
    path.write_bytes(bytes(raw))
    return path


HOSTILE_ZIPS = {  # _rewritten_zip's arguments for the trained zip, and what the refusal says
    "a zip bomb in its data": (lambda t: {"data": b" " * (17 * 2**20)},
                               "data entry unpacks to 17825792 bytes, more than"),
    "data nested too deep": (lambda t: {"data": _nested(200_000)},
                             r"unreadable stable-baselines3 data \(RecursionError"),
    "a number too long": (lambda t: {"data": b'{"seed": ' + b"9" * 5000 + b"}"}, "unreadable stable-baselines3 data"),
    "weights of garbage": (lambda t: {"policy_pth": b"hello world"}, "unreadable policy weights"),
    "weights that are a list": (lambda t: {"policy_pth": _saved_weights(t, lambda w: list(w.values()))},
                                "its policy weights are list, not a state dict"),
    "a NaN weight": (lambda t: {"policy_pth": _saved_weights(
        t, lambda w: {**w, "action_net.bias": w["action_net.bias"] * float("nan")})},
        "policy weight action_net.bias holds NaN or infinity"),
    "a complex weight": (lambda t: {"policy_pth": _saved_weights(
        t, lambda w: {**w, "log_std": w["log_std"].to(torch.complex64)})},
        "policy weight log_std is a torch.complex64 tensor"),
    "a keyword the policy does not take": (lambda t: _kwargs(lambda kw: kw.update(bogus=1)),
                                           r"'bogus', which ActorCriticPolicy does not take \(it takes \["),
    "an activation that is a string": (lambda t: _kwargs(lambda kw: kw.update(activation_fn="relu")),
                                       "activation_fn='relu', not a class this loader rebuilds"),
    "a negative width": (lambda t: _kwargs(lambda kw: kw.update(net_arch=[-5])), "net_arch=.-5.; SB3 takes a list"),
    "widths its weights cannot fill": (lambda t: _kwargs(lambda kw: kw.update(net_arch=[20000, 20000])),
                                       r"net_arch=\[20000, 20000\] needs at least 400\d+ parameters, and its "
                                       r"weights hold \d+"),
    "a shape of floats": (lambda t: {"edit": lambda data: data["observation_space"].update(_shape=[3.9])},
                          r"observation space cannot be read \(its shape \[3.9\] is not a list of sizes"),
}


@pytest.mark.parametrize("case", HOSTILE_ZIPS)
def test_a_hostile_or_damaged_zip_is_refused_naming_the_file_before_it_costs_much(bounded_memory, trained,
                                                                                   tmp_path, case):
    build, message = HOSTILE_ZIPS[case]
    path = _rewritten_zip(trained["zip"], tmp_path / "hostile.zip", **build(trained))
    with pytest.raises(ValueError, match=message) as refused:
        policies.load(path, role="runner", n_chasers=0)
    assert str(refused.value).startswith(str(path))


def test_a_zip_compressed_by_a_method_zipfile_lacks_is_refused_naming_the_file(trained, tmp_path):
    path = _unsupported_compression(_rewritten_zip(trained["zip"], tmp_path / "aes.zip"))
    with pytest.raises(ValueError, match=r"aes.zip: a damaged or unsupported zip archive \(NotImplementedError"):
        policies.load(path, role="runner", n_chasers=0)


def test_a_zip_is_loaded_without_unpickling_anything_in_it(trained, tmp_path):
    import base64

    import cloudpickle

    marker = tmp_path / "unpickled"
    planted = base64.b64encode(cloudpickle.dumps(_Planted(marker))).decode()

    def plant(data):  # every serialized object of the zip replaced by the payload; the descriptions kept
        for entry in data.values():
            if isinstance(entry, dict) and ":serialized:" in entry:
                entry[":serialized:"] = planted

    hostile = _rewritten_zip(trained["zip"], tmp_path / "hostile.zip", plant)
    pi = policies.load(hostile, role="runner", n_chasers=0)
    assert not marker.exists()
    expected, _ = trained["model"].predict(trained["obs"], deterministic=True)
    assert np.abs(pi.act(trained["obs"]) - expected).max() < 1e-6  # rebuilt from the descriptions, the same model

    def rename(data):  # a policy class this loader does not know
        data["policy_class"] = {k: v.replace("ActorCriticPolicy.", "Planted.") if isinstance(v, str) else v
                                for k, v in data["policy_class"].items()}

    with pytest.raises(ValueError, match="not one this loader rebuilds.*export the model to ONNX"):
        policies.load(_rewritten_zip(trained["zip"], tmp_path / "other.zip", rename), role="runner", n_chasers=0)
    assert not marker.exists()


@pytest.mark.parametrize("algorithm", ["A2C", "SAC", "TD3"])
def test_zips_of_the_other_sb3_algorithms_load_as_their_own_policy(algorithm, tmp_path):
    import stable_baselines3
    import torch

    env = gym.make("pb_pursuit/RunnerNav-v0", max_steps=20)
    model = getattr(stable_baselines3, algorithm)("MlpPolicy", env, seed=0, device="cpu",
                                                  policy_kwargs={"net_arch": [16, 16], "activation_fn": torch.nn.Tanh})
    model.save(tmp_path / "model.zip")
    obs = np.array([env.observation_space.sample() for _ in range(16)])
    env.close()
    pi = policies.load(tmp_path / "model.zip", role="runner", n_chasers=0)
    expected, _ = model.predict(obs, deterministic=True)
    assert np.abs(pi.act(obs) - expected).max() < 1e-6


def test_a_zip_of_the_net_arch_form_before_sb3_1_8_loads_and_one_its_class_rejects_is_refused(tmp_path):
    import warnings

    from stable_baselines3 import PPO, SAC

    env = gym.make("pb_pursuit/RunnerNav-v0", max_steps=20)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3's deprecation of the form
        model = PPO("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [dict(pi=[16], vf=[16])]})
        model.save(tmp_path / "old.zip")
        loaded = policies.load(tmp_path / "old.zip", role="runner", n_chasers=0)  # SB3 warns again when it builds
    obs = np.array([env.observation_space.sample() for _ in range(8)])
    expected, _ = model.predict(obs, deterministic=True)
    assert np.abs(loaded.act(obs) - expected).max() < 1e-6
    SAC("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [16]}).save(tmp_path / "sac.zip")
    env.close()

    def actor_only(data):  # SAC asserts its net_arch mapping has a qf head
        data["policy_kwargs"]["net_arch"] = {"pi": [16]}

    with pytest.raises(ValueError, match="its policy_kwargs do not build its policy .AssertionError"):
        policies.load(_rewritten_zip(tmp_path / "sac.zip", tmp_path / "bad.zip", actor_only), role="runner",
                      n_chasers=0)


def test_zip_space_mismatch_raises(trained):
    with pytest.raises(ValueError, match="obs_dim 3 does not match a runner with 2 chaser"):
        policies.load(trained["zip"], role="runner", n_chasers=2)
    with pytest.raises(ValueError, match="act_dim=4"):
        policies.load(trained["zip"], role="runner", n_chasers=0, act_dim=3)
    with pytest.raises(ValueError, match="frame"):
        policies.load(trained["zip"], role="runner", n_chasers=0, frame="body")
    with pytest.raises(ValueError, match="velocities must be True or False, got 'false'"):
        policies.load(trained["zip"], role="runner", n_chasers=0, velocities="false")


def test_bad_specs_raise_clearly(tmp_path, trained):
    with pytest.raises(ValueError, match=r"unknown policy 'amz'.*\.onnx or \.zip"):
        policies.load("amz", role="runner")
    with pytest.raises(ValueError, match="unknown policy .*policy.pt"):
        policies.load(tmp_path / "policy.pt", role="runner")
    with pytest.raises(FileNotFoundError, match="nope.onnx"):
        policies.load(tmp_path / "nope.onnx", role="runner")
    (tmp_path / "junk.onnx").write_bytes(b"not a model at all")
    with pytest.raises(ValueError, match="not a readable ONNX model"):
        policies.load(tmp_path / "junk.onnx", role="runner")
    (tmp_path / "junk.zip").write_bytes(b"not a zip either")
    with pytest.raises(ValueError, match="junk.zip is not a zip file"):
        policies.load(tmp_path / "junk.zip", role="runner")
    with pytest.raises(ValueError, match=r"takes no options, got \['deterministic'\]"):
        policies.load("pid", role="chaser", deterministic=True)
    with pytest.raises(ValueError, match=r"\['axes'\] do not apply .*accepted: \['frame', 'velocities', 'history'\]"):
        policies.load(trained["zip"], role="runner", n_chasers=0, axes="+x+y+z")
    with pytest.raises(ValueError, match="role"):
        policies.load(trained["onnx"], role="pilot")
    with pytest.raises(ValueError, match="intra_op_threads"):
        policies.load(trained["onnx"], role="runner", n_chasers=0, intra_op_threads=0)


# ------------------------------------------------------------------------------------------ released policies
def released_mean(path, obs):
    """The released network's mean action from its weights, in numpy: clip(mu, -3, 3) / 3."""
    w = {i.name: numpy_helper.to_array(i) for i in onnx.load(path).graph.initializer}
    body, head = "network_body._body_endoder.seq_layers", "action_model._continuous_distribution.mu"
    swish = lambda x: x / (1.0 + np.exp(-x))  # noqa: E731
    h = swish(obs @ w[f"{body}.0.weight"].T + w[f"{body}.0.bias"])
    h = swish(h @ w[f"{body}.2.weight"].T + w[f"{body}.2.bias"])
    mu = h @ w[f"{head}.weight"].T + w[f"{head}.bias"]
    return np.clip(mu, -3.0, 3.0) / 3.0


@needs_released
def test_released_files_are_detected_and_checked():
    runner = policies.load(RUNNER_ONNX, role="runner", seed=0)
    assert isinstance(runner, ReleasedPolicy) and runner.frame == "yaw" and runner.axes == ams_drl_released.DEFAULT_AXES
    with pytest.raises(ValueError, match="a released runner policy, not a chaser"):
        policies.load(RUNNER_ONNX, role="chaser")
    with pytest.raises(ValueError, match="n_chasers must be 2, got 3"):
        policies.load(CHASER_ONNX, role="chaser", n_chasers=3)
    with pytest.raises(ValueError, match=r"option\(s\) \['stick_scale'\] do not apply"):
        policies.load(RUNNER_ONNX, role="runner", stick_scale=0.5)  # the hardware link's business, not the policy's
    with pytest.raises(TypeError, match="deterministic"):
        policies.load(RUNNER_ONNX, role="runner", deterministic="yes")
    with pytest.raises(ValueError, match="shape \\(batch, 9\\)"):
        runner.act(np.zeros((1, 12)))


def test_axes_names_and_matrices():
    assert len(set(ams_drl_released.ALL_AXES)) == 48
    for name in ams_drl_released.ALL_AXES:
        m = ams_drl_released.axes_matrix(name)
        assert abs(np.linalg.det(m)) == pytest.approx(1.0) and ams_drl_released.axes_name(m) == name
    assert ams_drl_released.axes_matrix("-y+z+x") @ np.array([1.0, 2.0, 3.0]) == pytest.approx([-2.0, 3.0, 1.0])
    for bad in ("+x+x+z", "xyz", [[1, 0, 0], [0, 1, 0], [0, 1, 0]], np.eye(3) * 2):
        with pytest.raises(ValueError, match="axes"):
            ams_drl_released.axes_matrix(bad)


@needs_released
def test_released_runner_observation_layout():
    p_r, p_g, p_c1, p_c2 = np.array([0.5, -1.0, 1.2]), np.array([2.0, 1.0, 0.3]), np.array([-1.0, 0.0, 2.0]), \
        np.array([1.0, -2.0, 0.8])
    cfg = game.GameConfig(n_chasers=2, frame="yaw")
    frames = game.ObservationLayout(cfg).frames(p_g, np.array([p_r, p_c1, p_c2]), np.zeros((3, 3)), np.zeros(3))
    runner_obs = frames[0, :cfg.frame_width("runner")]
    plain = policies.load(RUNNER_ONNX, role="runner", axes="+x+y+z")
    expected = np.concatenate([p_r - p_g, p_r - p_c1, p_r - p_c2])
    assert plain.released_observations(runner_obs[None])[0] == pytest.approx(expected, abs=1e-6)
    # default convention: released (x, y, z) = our (-y, z, x)
    default = policies.load(RUNNER_ONNX, role="runner")
    swapped = np.concatenate([[-v[1], v[2], v[0]] for v in (p_r - p_g, p_r - p_c1, p_r - p_c2)])
    assert default.released_observations(runner_obs[None])[0] == pytest.approx(swapped, abs=1e-6)


@needs_released
def test_released_chaser_observation_layout():
    p_r, p_c1, p_c2 = np.array([0.0, 0.0, 1.0]), np.array([1.0, 2.0, 1.5]), np.array([-1.0, 2.5, 0.5])
    cfg = game.GameConfig(n_chasers=2, frame="yaw")
    frames = game.ObservationLayout(cfg).frames(np.zeros(3), np.array([p_r, p_c1, p_c2]), np.zeros((3, 3)),
                                                np.zeros(3))
    width = cfg.frame_width("chaser")
    chaser = policies.load(CHASER_ONNX, role="chaser", axes="+x+y+z")
    released = chaser.released_observations(frames[1:, :width])
    for i, (me, mate) in enumerate(((p_c1, p_c2), (p_c2, p_c1))):
        assert released[i] == pytest.approx(np.concatenate([me - p_r, me - mate, [np.linalg.norm(me - mate)]]),
                                            abs=1e-6)
    mirrored = policies.load(CHASER_ONNX, role="chaser", axes="+x-y+z").released_observations(frames[1:, :width])
    assert mirrored[0] == pytest.approx(released[0] * [1, -1, 1, 1, -1, 1, 1], abs=1e-6)


@needs_released
def test_released_action_mapping_on_unit_vectors():
    pi = policies.load(RUNNER_ONNX, role="runner")
    # a[0] -> throttle (up), a[1] -> roll (right = -y), a[2] -> pitch (forward); a released 1 is vmax, as for
    # every policy in the simulator
    assert pi.game_actions(np.eye(3)) == pytest.approx(np.array([[0, 0, 1.0, 0], [0, -1.0, 0, 0], [1.0, 0, 0, 0]]))
    three = policies.load(RUNNER_ONNX, role="runner", act_dim=3)
    assert three.game_actions(-np.eye(3)) == pytest.approx(np.array([[0, 0, -1.0], [0, 1.0, 0], [-1.0, 0, 0]]))


@needs_released
def test_released_mean_and_noise_match_the_original_graph():
    rng = np.random.default_rng(0)
    game_obs = rng.uniform(-3, 3, size=(64, 9))
    det = policies.load(RUNNER_ONNX, role="runner", deterministic=True)
    released_obs = det.released_observations(game_obs)
    mean = released_mean(RUNNER_ONNX, released_obs)
    assert det.released_actions(game_obs) == pytest.approx(mean, abs=1e-5)
    # the adapter's samples against the untouched released graph's own, where the mean is least saturated
    k = int(np.argmin(np.abs(mean).max(axis=1)))
    original = ort.InferenceSession(str(RUNNER_ONNX), providers=["CPUExecutionProvider"])
    theirs = original.run(["continuous_actions"], {"obs_0": np.repeat(released_obs[k:k + 1], 4000, axis=0)})[0]
    same_obs = np.repeat(game_obs[k:k + 1], 4000, axis=0)
    ours = policies.load(RUNNER_ONNX, role="runner", seed=7).released_actions(same_obs)
    assert ours.mean(axis=0) == pytest.approx(theirs.mean(axis=0), abs=0.04)
    assert ours.std(axis=0) == pytest.approx(theirs.std(axis=0), abs=0.04)
    assert ours.std(axis=0).min() > 0.1
    assert np.array_equal(ours, policies.load(RUNNER_ONNX, role="runner", seed=7).released_actions(same_obs))
    assert not np.array_equal(ours, policies.load(RUNNER_ONNX, role="runner", seed=8).released_actions(same_obs))
