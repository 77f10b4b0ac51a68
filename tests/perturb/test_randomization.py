"""Domain randomisation laws: parsing, checking, drawing, and the presets."""
import numpy as np
import pytest
import yaml

from pb_pursuit import TelloParams
from pb_pursuit.perturb.randomization import PRESETS, Randomization


@pytest.fixture(scope="module")
def nominal():
    return TelloParams.from_urdf()


def test_each_law_kind_draws_inside_its_range(nominal):
    spec = {"mass": {"rel": 0.2}, "motor_tau": {"range": [0.02, 0.08]},
            "kf": {"rel_normal": 0.05, "bounds": [0.9, 1.1]},
            "obs_noise": {"normal": [0.005, 0.002], "bounds": [0, 0.02]},
            "inertia": {"rel": 0.1}}
    rnd = Randomization.from_spec(spec, nominal)
    draws = [rnd.sample(np.random.default_rng(s), [nominal] * 4) for s in range(50)]
    params = [prm for d in draws for prm in d.params]
    mass = np.array([prm.mass for prm in params])
    assert mass.min() >= 0.8 * nominal.mass and mass.max() <= 1.2 * nominal.mass and mass.std() > 0.05 * nominal.mass
    tau = np.array([prm.motor_tau for prm in params])
    assert tau.min() >= 0.02 and tau.max() <= 0.08
    kf = np.array([prm.kf for prm in params]) / nominal.kf
    assert kf.min() >= 0.9 and kf.max() <= 1.1 and abs(kf.std() - 0.05) < 0.01
    # one factor for the whole group
    ratios = np.array([[prm.ixx / nominal.ixx, prm.iyy / nominal.iyy, prm.izz / nominal.izz] for prm in params])
    np.testing.assert_allclose(ratios, np.repeat(ratios[:, :1], 3, axis=1))
    noise = np.concatenate([d.obs_noise for d in draws])
    assert noise.min() >= 0 and abs(noise.mean() - 0.005) < 0.0007
    # per drone: the drones of one episode differ
    assert len({prm.mass for prm in draws[0].params}) == 4
    assert draws[0].reported[2]["mass"] == draws[0].params[2].mass


def test_same_seed_same_draws(nominal):
    rnd = Randomization.from_spec("tello", nominal)
    a, b = (rnd.sample(np.random.default_rng(3), [nominal] * 3) for _ in range(2))
    assert a.reported == b.reported
    np.testing.assert_array_equal(a.obs_bias, b.obs_bias)


def test_none_changes_nothing(nominal):
    draw = Randomization.from_spec(None).sample(np.random.default_rng(0), [nominal] * 2)
    assert draw.params == [nominal, nominal] and draw.reported == [{}, {}]
    assert not draw.obs_noise.any() and not draw.obs_bias.any() and not draw.gust.any()


def test_tello_preset_is_centred_on_the_calibrated_parameters(nominal):
    rnd = Randomization.from_spec("tello", nominal)
    params = [prm for s in range(40) for prm in rnd.sample(np.random.default_rng(s), [nominal] * 5).params]
    for field in ("mass", "kf", "izz", "rotor_drag_xy", "vel_tau_xy"):
        values = np.array([getattr(prm, field) for prm in params])
        assert abs(values.mean() / getattr(nominal, field) - 1) < 0.05, field
    assert set(PRESETS["tello"]) <= set(rnd.names)


def test_a_yaml_file_is_a_spec(tmp_path, nominal):
    path = tmp_path / "dr.yaml"
    path.write_text(yaml.safe_dump({"randomization": {"mass": {"rel": 0.1}}}))
    assert Randomization.from_spec(path, nominal).names == ("mass",)


@pytest.mark.parametrize("spec, match", [
    ({"mas": {"rel": 0.2}}, "unknown randomization"),
    ({"mass": {"rel": -0.1}}, r"\[0, 1\)"),
    ({"mass": {"rel": 1.0}}, r"\[0, 1\)"),
    ({"motor_tau": {"range": [0.08, 0.02]}}, "inverted"),
    ({"motor_tau": {"range": [-0.01, 0.02]}}, "invalid"),
    ({"kf": {"normal": [9e-10, -1e-11]}}, "std"),
    ({"inertia": {"range": [1e-5, 2e-5]}}, "relative"),
    ({"obs_noise": {"range": [-0.01, 0.01]}}, ">= 0"),
    ({"mass": {"rel": 0.2, "range": [0.08, 0.09]}}, "exactly one"),
    ({"mass": {"range": [0.08, 0.09], "bounds": [0, 1]}}, "bounds"),
    ({"mass": 0.2}, "dict"),
    ({"mass": {"rel": "wide"}}, "number"),
    ("tilted", "presets"),
])
def test_bad_specs_raise(spec, match, nominal):
    with pytest.raises(ValueError, match=match):
        Randomization.from_spec(spec, nominal)
