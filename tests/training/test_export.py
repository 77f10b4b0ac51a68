"""ONNX export of a trained actor: the observation normalisation is inside the graph, actions equal SB3's
deterministic ones; warm starts that widen the input keep the policy's actions."""
import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from pb_pursuit.policies import load
from pb_pursuit.policies.files import export_sb3, save_sb3
from pb_pursuit.training import ppo, team_envs
from pb_pursuit.training.recipe import load_recipe


def scrambled(model, seed):
    """Random weights, so that parity is shown on a network that is not near zero."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for parameter in model.policy.parameters():
            fan_in = parameter.shape[-1] if parameter.ndim > 1 else 4
            parameter.copy_(torch.randn(parameter.shape, generator=generator) / fan_in ** 0.5)
    return model


@pytest.fixture
def runner_venv():
    venv = DummyVecEnv([lambda: gym.make("pb_pursuit/Runner-v0", chaser_policy="pid", velocities=True)])
    yield venv
    venv.close()


@pytest.mark.parametrize("activation, use_sde", [("silu", False), ("sigmoid", False), ("tanh", False), ("silu", True)])
def test_export_gives_sb3s_deterministic_actions_on_raw_observations(tmp_path, runner_venv, activation, use_sde):
    recipe = load_recipe("smoke")
    settings = dataclasses_replace(recipe.ppo, activation=activation, net_arch=(64, 64), use_sde=use_sde)
    venv = team_envs.normalized(runner_venv, recipe)
    rng = np.random.default_rng(1)
    width = venv.observation_space.shape[0]
    venv.obs_rms.mean, venv.obs_rms.var = rng.normal(0, 2, width), rng.uniform(0.1, 9, width)
    model = scrambled(ppo.build_model(settings, venv, seed=0), 3)
    path = export_sb3(model, tmp_path / "runner.onnx", role="runner", n_chasers=2, frame="yaw", velocities=True,
                      normalization=team_envs.statistics_of(venv))
    policy = load(path, role="runner")
    obs = rng.normal(0, 3, (256, width)).astype(np.float32)
    expected, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    assert np.max(np.abs(policy.act(obs) - expected)) < 1e-5
    inside = np.abs(expected) < 0.99  # most actions unclipped: the test sees the network, not the clip
    assert inside.mean() > 0.5 and np.abs(expected).max() > 0.1
    # the normalisation matters: without it the file would act differently
    plain = export_sb3(model, tmp_path / "plain.onnx", role="runner", n_chasers=2, frame="yaw", velocities=True)
    assert np.max(np.abs(load(plain, role="runner").act(obs) - expected)) > 1e-2


def dataclasses_replace(settings, **changes):
    import dataclasses

    return dataclasses.replace(settings, **changes)


def test_widening_keeps_the_actions_of_the_runner_trained_alone(runner_venv):
    recipe = load_recipe("smoke")
    alone = DummyVecEnv([lambda: gym.make("pb_pursuit/RunnerNav-v0", velocities=True)])
    try:
        small = scrambled(ppo.build_model(recipe.ppo, alone, seed=0), 5)
        wide = ppo.build_model(recipe.ppo, runner_venv, seed=1)
        index = ppo.input_index(6, 12, history=1, keep=3)
        np.testing.assert_array_equal(index, [0, 1, 2, 9, 10, 11])
        ppo.warm_start(wide, small.policy.state_dict(), index)
        rng = np.random.default_rng(2)
        full = rng.normal(0, 2, (64, 12)).astype(np.float32)
        a_wide, _ = wide.predict(full, deterministic=True)
        a_small, _ = small.predict(full[:, index], deterministic=True)
        np.testing.assert_allclose(a_wide, a_small, atol=1e-6)
        # the chaser inputs start at zero weight: changing them changes nothing until the runner learns
        full[:, 3:9] += 5.0
        np.testing.assert_allclose(wide.predict(full, deterministic=True)[0], a_small, atol=1e-6)
    finally:
        alone.close()


def test_widening_with_frame_differences_keeps_the_actions():
    recipe = load_recipe("smoke")
    settings = dataclasses_replace(recipe.ppo, frame_differences=True)
    game = {"history": 2, "ctrl_hz": 48}
    alone = DummyVecEnv([lambda: gym.make("pb_pursuit/RunnerNav-v0", velocities=True, history=2)])
    chased = DummyVecEnv([lambda: gym.make("pb_pursuit/Runner-v0", chaser_policy="pid", velocities=True, history=2)])
    try:
        small = scrambled(ppo.build_model(settings, alone, seed=0, game=game), 5)
        wide = ppo.build_model(settings, chased, seed=1, game=game)
        ppo.warm_start(wide, small.policy.state_dict(), ppo.network_input_index(12, 24, 2, frame_differences=True))
        rng = np.random.default_rng(2)
        full = rng.normal(0, 2, (64, 24)).astype(np.float32)
        a_small, _ = small.predict(full[:, ppo.input_index(12, 24, history=2, keep=3)], deterministic=True)
        np.testing.assert_allclose(wide.predict(full, deterministic=True)[0], a_small, atol=1e-5)
        assert np.abs(a_small).max() > 0.1  # the network acts: the parity is not of zeros
    finally:
        alone.close()
        chased.close()


def test_input_index_with_history_moves_every_frame():
    # two frames of [target, velocity] -> two frames of [target, 2 chasers, velocity]
    np.testing.assert_array_equal(ppo.input_index(12, 24, history=2, keep=3),
                                  [0, 1, 2, 9, 10, 11, 12, 13, 14, 21, 22, 23])
    with pytest.raises(ValueError, match="widen"):
        ppo.input_index(7, 12, history=2, keep=3)


@pytest.mark.parametrize("use_sde", [False, True])
def test_a_recurrent_export_carries_the_lstm_state_like_recurrent_ppo(tmp_path, use_sde):
    from pb_pursuit.policies.recurrent import RecurrentOnnxPolicy

    recipe = load_recipe("smoke")
    settings = dataclasses_replace(recipe.ppo, recurrent=True, lstm_hidden=32, net_arch=(32, 32), use_sde=use_sde)
    venv = team_envs.normalized(DummyVecEnv([lambda: gym.make("pb_pursuit/Runner-v0", history=3)]), recipe)
    try:
        rng = np.random.default_rng(4)
        width = venv.observation_space.shape[0]
        venv.obs_rms.mean, venv.obs_rms.var = rng.normal(0, 1, width), rng.uniform(0.5, 4, width)
        model = scrambled(ppo.build_model(settings, venv, seed=0), 6)
        path = ppo.export_policy(model, tmp_path / "runner.onnx", team_envs.statistics_of(venv), role="runner",
                                 n_chasers=2, frame="yaw", history=3)
        policy = load(path, role="runner")
        assert isinstance(policy, RecurrentOnnxPolicy) and policy.state_size == 32
        batch = 8
        state, sb3_state = policy.initial_state(batch), None
        starts = np.ones(batch, dtype=bool)
        for _ in range(6):  # a sequence: the state must carry over, or later steps differ
            obs = rng.normal(0, 2, (batch, width)).astype(np.float32)
            expected, sb3_state = model.predict(venv.normalize_obs(obs), state=sb3_state, episode_start=starts,
                                                deterministic=True)
            actions, state = policy.step(obs, state)
            starts[:] = False
            assert np.max(np.abs(actions - expected)) < 1e-5
            np.testing.assert_allclose(state[0], sb3_state[0], atol=1e-5)
        fresh, _ = policy.step(obs, policy.initial_state(batch))
        assert np.max(np.abs(fresh - actions)) > 1e-3  # the state matters
        with pytest.raises(TypeError, match="recurrent"):
            policy.act(obs)
    finally:
        venv.close()


def test_a_saved_zip_carries_its_contract_and_statistics(tmp_path, runner_venv):
    from pb_pursuit.policies.files import save_sb3

    recipe = load_recipe("smoke")
    venv = team_envs.normalized(runner_venv, recipe)
    rng = np.random.default_rng(7)
    width = venv.observation_space.shape[0]
    venv.obs_rms.mean, venv.obs_rms.var = rng.normal(0, 2, width), rng.uniform(0.1, 9, width)
    model = scrambled(ppo.build_model(recipe.ppo, venv, seed=0), 8)
    statistics = team_envs.statistics_of(venv)
    contract = {"role": "runner", "n_chasers": 2, "frame": "yaw", "velocities": True}
    zipped = load(save_sb3(model, tmp_path / "model.zip", normalization=statistics, **contract), role="runner")
    onnx = load(export_sb3(model, tmp_path / "runner.onnx", normalization=statistics, **contract), role="runner")
    obs = rng.normal(0, 3, (64, width)).astype(np.float32)
    assert zipped.velocities and np.max(np.abs(zipped.act(obs) - onnx.act(obs))) < 1e-5
    # 12 wide: a runner with velocities, or a chaser of 3 with velocities; the contract tells them apart
    with pytest.raises(ValueError, match="role='runner'"):
        load(tmp_path / "model.zip", role="chaser", n_chasers=3)
    with pytest.raises(ValueError, match="trained with"):
        load(tmp_path / "model.zip", role="runner", velocities=False)


def test_frame_differences_reach_the_network_and_the_onnx_and_zip_files_hold_them(tmp_path):
    venv = DummyVecEnv([lambda: gym.make("pb_pursuit/Runner-v0", chaser_policy="pid", velocities=True, history=2)])
    try:
        recipe = load_recipe("smoke")
        settings = dataclasses_replace(recipe.ppo, net_arch=(64, 64), frame_differences=True)
        model = scrambled(ppo.build_model(settings, venv, seed=0, game={"history": 2, "ctrl_hz": 48}), 4)
        width = venv.observation_space.shape[0]
        frame = width // 2
        rng = np.random.default_rng(3)
        obs = rng.normal(0, 2, (64, width)).astype(np.float32)
        features = model.policy.extract_features(torch.as_tensor(obs), model.policy.features_extractor)
        np.testing.assert_allclose(features[:, :width].numpy(), obs)
        np.testing.assert_allclose(features[:, width:].numpy(), 48.0 * (obs[:, frame:] - obs[:, :frame]), rtol=1e-5)
        # a change between the frames alone changes the action: the network reads it through the differences
        moved = obs.copy()
        moved[:, :frame] -= 0.01
        expected, _ = model.predict(obs, deterministic=True)
        assert np.abs(model.predict(moved, deterministic=True)[0] - expected).max() > 1e-3
        contract = {"role": "runner", "n_chasers": 2, "frame": "yaw", "velocities": True, "history": 2}
        onnx_path = export_sb3(model, tmp_path / "runner.onnx", **contract)
        np.testing.assert_allclose(load(onnx_path, role="runner").act(obs), np.clip(expected, -1, 1), atol=1e-5)
        save_sb3(model, tmp_path / "runner.zip", **contract)
        np.testing.assert_allclose(load(tmp_path / "runner.zip", role="runner").act(obs), np.clip(expected, -1, 1),
                                   atol=1e-6)
    finally:
        venv.close()


def test_frame_differences_need_frames_to_take_differences_of():
    from pb_pursuit.policies.frame_differences import FrameDifferences

    with pytest.raises(ValueError, match="history >= 2"):
        FrameDifferences(gym.spaces.Box(-1, 1, (18,)), history=1, rate=48.0)
    with pytest.raises(ValueError, match="equal frames"):
        FrameDifferences(gym.spaces.Box(-1, 1, (19,)), history=2, rate=48.0)
