"""Recurrent policies (sb3-contrib's RecurrentPPO, the CPC-TP baseline's LSTM) as ONNX files that carry their
state in and out, and the policy that runs one.

A recurrent export has three inputs and three outputs, the LSTM state of the actor beside the observations:

| input | shape | output | shape |
| --- | --- | --- | --- |
| ``obs`` | (batch, obs_dim) | ``actions`` | (batch, act_dim), the deterministic mean before clipping |
| ``lstm_h`` | (1, batch, hidden) | ``lstm_h_out`` | (1, batch, hidden) |
| ``lstm_c`` | (1, batch, hidden) | ``lstm_c_out`` | (1, batch, hidden) |

Its metadata holds the contract of `pb_pursuit.policies.files` and ``pb_pursuit.recurrent`` = hidden. A state
of zeros starts an episode (what RecurrentPPO does at an episode start). `RecurrentOnnxPolicy.step` maps
(observations, state) to (actions, next state); whatever flies one (`pb_pursuit.envs.pilots.Pilot`) keeps a
state per drone, zeroed at every reset.
"""
from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np

from pb_pursuit.policies.files import (
    METADATA_PREFIX,
    FilePolicy,
    _normalizer,
    _sb3_widths,
    check_contract,
    export_metadata,
    onnx_session,
    requested_contract,
    save_onnx,
)

RECURRENT_KEY = METADATA_PREFIX + "recurrent"
INPUTS, OUTPUTS = ("obs", "lstm_h", "lstm_c"), ("actions", "lstm_h_out", "lstm_c_out")


def recurrent_size(model) -> int:
    """The LSTM hidden size an ONNX model of this project declares (0: not recurrent)."""
    value = next((p.value for p in model.metadata_props if p.key == RECURRENT_KEY), "0")
    if not value.isdigit():
        raise ValueError(f"ONNX metadata {RECURRENT_KEY} must be a hidden size, got {value!r}")
    return int(value)


def export_recurrent_sb3(model, path, role: str, n_chasers: int, frame: str, velocities: bool = False,
                         history: int = 1, opset: int = 17, normalization: dict | None = None) -> Path:
    """Export a RecurrentPPO model's deterministic actor, its LSTM state in and out (module docstring), with
    the observation normalisation inside the graph as `pb_pursuit.policies.files.export_sb3` does."""
    import onnx
    import torch

    policy = model.policy
    if not hasattr(policy, "lstm_actor"):
        raise ValueError(f"{type(policy).__name__} has no LSTM: export it with pb_pursuit.policies.files.export_sb3")
    obs_dim, act_dim = _sb3_widths(model.observation_space, model.action_space)
    contract = check_contract(role, n_chasers, act_dim, frame, obs_dim, velocities, history)
    lstm = policy.lstm_actor
    if lstm.num_layers != 1:
        raise ValueError(f"only one-layer LSTMs are exported, this one has {lstm.num_layers}")
    hidden = lstm.hidden_size
    normalize = _normalizer(normalization, obs_dim)
    policy.set_training_mode(False)

    class RecurrentActor(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.policy = policy

        def forward(self, obs, h, c):
            features = self.policy.extract_features(normalize(obs), self.policy.pi_features_extractor)
            out, (h_next, c_next) = self.policy.lstm_actor(features.unsqueeze(0), (h, c))
            latent = self.policy.mlp_extractor.forward_actor(out.squeeze(0))
            return self.policy.action_net(latent), h_next, c_next

    buffer = io.BytesIO()
    dummy = (torch.zeros(1, obs_dim), torch.zeros(1, 1, hidden), torch.zeros(1, 1, hidden))
    axes = {"obs": {0: "batch"}, "actions": {0: "batch"}}
    axes.update({name: {1: "batch"} for name in INPUTS[1:] + OUTPUTS[1:]})
    with torch.no_grad(), warnings.catch_warnings():
        warnings.filterwarnings("ignore")  # the legacy exporter's notices; the graph is checked by the tests
        torch.onnx.export(RecurrentActor(), dummy, buffer,  # pyright: ignore[reportArgumentType]
                          dynamo=False, opset_version=opset, input_names=list(INPUTS), output_names=list(OUTPUTS),
                          dynamic_axes=axes)
    proto = export_metadata(onnx.load_from_string(buffer.getvalue()), **contract)
    entry = proto.metadata_props.add()
    entry.key, entry.value = RECURRENT_KEY, str(hidden)
    return save_onnx(proto, path)


class RecurrentOnnxPolicy(FilePolicy):
    """A recurrent ONNX export of this project: `step` carries the LSTM state; `initial_state` starts one."""

    def __init__(self, path, model, role: str, n_chasers: int, act_dim: int, intra_op_threads: int = 1):
        super().__init__(Path(path), requested_contract(path, model, role, n_chasers, act_dim))
        self.state_size = recurrent_size(model)
        self.session = onnx_session(model.SerializeToString(), intra_op_threads, str(path))
        names = tuple(i.name for i in self.session.get_inputs())
        outputs = tuple(o.name for o in self.session.get_outputs())
        if names != INPUTS or outputs != OUTPUTS:
            raise ValueError(f"{path} declares an LSTM but has inputs {names} and outputs {outputs}, not "
                             f"{INPUTS} and {OUTPUTS}")

    def initial_state(self, batch: int) -> np.ndarray:
        """The state that starts an episode for ``batch`` drones: (2, 1, batch, hidden) zeros (h, then c)."""
        return np.zeros((2, 1, batch, self.state_size), np.float32)

    def step(self, obs_batch, state) -> tuple[np.ndarray, np.ndarray]:
        """Actions in [-1, 1] for ``obs_batch`` and the state after them."""
        obs = self._observations(obs_batch)
        state = np.asarray(state, np.float32)
        if state.shape != (2, 1, len(obs), self.state_size):
            raise ValueError(f"state must have shape {(2, 1, len(obs), self.state_size)} for {len(obs)} "
                             f"observation(s), got {state.shape}")
        actions, h, c = (np.asarray(x) for x in self.session.run(list(OUTPUTS), {"obs": obs, "lstm_h": state[0],
                                                                                 "lstm_c": state[1]}))
        return np.clip(actions, -1.0, 1.0).astype(np.float32, copy=False), np.stack([h, c])

    def act(self, obs_batch) -> np.ndarray:
        raise TypeError(f"{self.path.name} is recurrent: call step(obs_batch, state) with a state from "
                        f"initial_state(batch), and carry the state it returns to the next step")
