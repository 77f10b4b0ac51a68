"""CPC-TP's LSTM policy runs each sequence of an update in one LSTM call and computes what sb3-contrib's
step-by-step loop computes."""
import gymnasium
import numpy as np
import pytest
import torch
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from stable_baselines3.common.env_util import make_vec_env

from pb_pursuit.training.recurrent import SegmentedLstmPolicy

SEQUENCES, LENGTH, INPUTS, HIDDEN = 6, 9, 5, 8


def _sequences(starts: np.ndarray):
    generator = torch.Generator().manual_seed(3)
    lstm = torch.nn.LSTM(INPUTS, HIDDEN)
    features = torch.randn(SEQUENCES * LENGTH, INPUTS, generator=generator)
    states = (torch.randn(1, SEQUENCES, HIDDEN, generator=generator),
              torch.randn(1, SEQUENCES, HIDDEN, generator=generator))
    return features, states, torch.as_tensor(starts.reshape(-1), dtype=torch.float32), lstm


@pytest.mark.parametrize("inside", [False, True], ids=["starts-first", "start-inside"])
def test_the_lstm_output_and_state_are_those_of_the_step_by_step_loop(inside):
    starts = np.zeros((SEQUENCES, LENGTH))
    starts[[0, 2, 3], 0] = 1.0  # what the rollout buffer makes: an episode starts only at a sequence's first step
    if inside:
        starts[4, 5] = 1.0  # not from the buffer: the loop must handle it
    features, states, episode_starts, lstm = _sequences(starts)
    with torch.no_grad():
        fast, fast_states = SegmentedLstmPolicy._process_sequence(features, states, episode_starts, lstm)
        loop, loop_states = RecurrentActorCriticPolicy._process_sequence(features, states, episode_starts, lstm)
        unreset, _ = RecurrentActorCriticPolicy._process_sequence(features, states, torch.zeros_like(episode_starts),
                                                                  lstm)
    assert fast.shape == (SEQUENCES * LENGTH, HIDDEN)
    torch.testing.assert_close(fast, loop, atol=1e-6, rtol=1e-5)
    for mine, theirs in zip(fast_states, loop_states):
        torch.testing.assert_close(mine, theirs, atol=1e-6, rtol=1e-5)
    assert not torch.allclose(fast, unreset, atol=1e-3)  # the resets changed the outputs: the check can fail


def test_an_update_leaves_the_weights_sb3_contrib_s_own_policy_leaves(monkeypatch):
    """One rollout of episodes shorter than the rollout, then RecurrentPPO's update, from the same seed with
    either policy class: the same weights to float precision, and ours never fell back on the loop."""
    loop, fallbacks = RecurrentActorCriticPolicy._process_sequence, []

    def counted(*args):
        fallbacks.append(len(args[0]))
        return loop(*args)

    weights, threads = [], torch.get_num_threads()
    torch.set_num_threads(1)  # batches this small only lose from more threads
    try:
        for policy in (SegmentedLstmPolicy, "MlpLstmPolicy"):
            if policy is SegmentedLstmPolicy:
                monkeypatch.setattr(RecurrentActorCriticPolicy, "_process_sequence", staticmethod(counted))
            else:
                monkeypatch.undo()
            venv = make_vec_env(lambda: gymnasium.wrappers.TimeLimit(gymnasium.make("Pendulum-v1").unwrapped, 23),
                                n_envs=2, seed=0)
            model = RecurrentPPO(policy, venv, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu",
                                 policy_kwargs={"lstm_hidden_size": 16, "net_arch": [16]})
            before = {k: v.clone() for k, v in model.policy.state_dict().items()}
            model.learn(128)
            weights.append(model.policy.state_dict())
            venv.close()
    finally:
        torch.set_num_threads(threads)
    assert fallbacks == []
    assert any(not torch.equal(before[k], weights[1][k]) for k in before)  # it did learn something
    for name in weights[1]:
        torch.testing.assert_close(weights[0][name], weights[1][name], atol=1e-5, rtol=1e-4)
