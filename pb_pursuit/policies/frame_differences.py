"""A stable-baselines3 features extractor that shows the network how each observation frame changed.

An observation of ``history`` frames holds where the others were a control step apart; how fast they move is the
difference of two frames, centimetres against the metres of either at 48 Hz. A multilayer perceptron given the
frames alone has to find that small difference and scale it up by itself, and cloned from the lead-pursuit
chaser, which aims at where the runner will be, it fitted the teacher's actions about ten times worse than with
the differences given (docs/training.md, "Seeing how the runner moves", has the measurements).
`FrameDifferences` passes the observation on unchanged and appends, for every frame after the first, its
difference from the frame before times ``rate``: a fixed linear map without parameters, so the policy's contract
(what it observes) is unchanged and its ONNX export holds the map.

The observation it sees is VecNormalize's (each entry scaled by its own running statistics, nearly the same for
one entry in consecutive frames), so the differences are the change per second in those scaled units.
"""
from __future__ import annotations

import gymnasium
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class FrameDifferences(BaseFeaturesExtractor):
    """Features [obs, (frame 2 - frame 1) * rate, ..., (frame h - frame h-1) * rate] of an observation of
    ``history`` (>= 2) equal frames, oldest first, as the game stacks them."""

    def __init__(self, observation_space: gymnasium.spaces.Box, history: int, rate: float):
        width, rest = divmod(int(observation_space.shape[0]), history)
        if history < 2 or rest:
            raise ValueError(f"FrameDifferences needs an observation of history >= 2 equal frames, got "
                             f"{observation_space.shape[0]} entries as {history} frame(s)")
        super().__init__(observation_space, features_dim=width * (2 * history - 1))
        self.history, self.width, self.rate = history, width, float(rate)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        frames = observations.reshape(-1, self.history, self.width)
        changes = (frames[:, 1:] - frames[:, :-1]) * self.rate
        return torch.cat([observations, changes.flatten(1)], dim=1)
