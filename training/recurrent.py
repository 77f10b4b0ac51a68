"""CPC-TP's LSTM policy: sb3-contrib's `RecurrentActorCriticPolicy` with a faster update, the same numbers.

RecurrentPPO's update feeds the LSTM minibatches of sequences that its rollout buffer has cut at every episode
start, so an episode can start only at the first step of a sequence. sb3-contrib's `_process_sequence` then
steps the LSTM one time step at a time in Python whenever any sequence of the minibatch starts an episode (on
this game's episodes of about a hundred steps, almost every minibatch), which makes its update several times
slower than the rollout. Here the state of each sequence that starts an episode is zeroed before the sequence,
which is what the step-by-step loop does at that step, and the whole minibatch goes through the LSTM in one call;
a minibatch with an episode start anywhere else (not made by the buffer) keeps sb3-contrib's loop.
"""
from __future__ import annotations

import torch
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy


class SegmentedLstmPolicy(RecurrentActorCriticPolicy):
    """`RecurrentActorCriticPolicy` (sb3-contrib's "MlpLstmPolicy") whose sequences run in one LSTM call when
    episodes start only at their first step (module docstring)."""

    @staticmethod
    def _process_sequence(features: torch.Tensor, lstm_states: tuple[torch.Tensor, torch.Tensor],
                          episode_starts: torch.Tensor, lstm: torch.nn.LSTM) -> tuple[torch.Tensor, tuple]:
        n_sequences = lstm_states[0].shape[1]
        sequences = features.reshape((n_sequences, -1, lstm.input_size)).swapaxes(0, 1)
        starts = episode_starts.reshape((n_sequences, -1)).swapaxes(0, 1)
        if torch.any(starts[1:]):
            return RecurrentActorCriticPolicy._process_sequence(features, lstm_states, episode_starts, lstm)
        keep = (1.0 - starts[0]).view(1, n_sequences, 1)
        output, states = lstm(sequences, (keep * lstm_states[0], keep * lstm_states[1]))
        return torch.flatten(output.transpose(0, 1), start_dim=0, end_dim=1), states
