"""Temporal attention over frame embeddings (paper, Encoder Architecture: LSTM-attn).

An LSTM runs over the T frame embeddings of a sequence; the context vector is a
weighted sum of its outputs. :class:`LSTMAttention` learns the weights (the paper's
temporal attention); :class:`LSTMMean` and :class:`LSTMLast` fix them (uniform, or
one-hot on the last frame) for ablations.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

TEMPORALS = ("lstm_attn", "mean", "last")


class TemporalOutput(NamedTuple):
    context: Tensor  # (B, H) spatio-temporal embedding
    state: tuple[Tensor, Tensor]  # final LSTM (h, c), each (1, B, H)
    weights: Tensor  # (B, T) temporal attention, non-negative, sums to 1 over T


class _LSTMReadout(nn.Module):
    r"""LSTM over (B, T, F) then :math:`\mathbf{c} = \sum_t a_t \mathbf{o}_t`; subclasses give :math:`a`."""

    def __init__(self, input_size: int, hidden_size: int = 20):
        super().__init__()
        self.input_size, self.hidden_size = input_size, hidden_size
        self.lstm = nn.LSTM(input_size, hidden_size, batch_first=True)

    def reset_parameters(self) -> None:
        """Re-draw the LSTM (and, in subclasses, the attention) in construction order."""
        self.lstm.reset_parameters()

    def weights(self, outputs: Tensor, last_hidden: Tensor) -> Tensor:
        raise NotImplementedError

    def forward(self, x: Tensor) -> TemporalOutput:
        outputs, (h, c) = self.lstm(x)
        weights = self.weights(outputs, h[-1])
        context = torch.bmm(weights.unsqueeze(1), outputs).squeeze(1)
        return TemporalOutput(context, (h, c), weights)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.input_size}, {self.hidden_size})"


class LSTMAttention(_LSTMReadout):
    r"""LSTM with additive (Bahdanau-style) attention on its outputs and final hidden state.

    .. math::
        e_t = \mathbf{v}^\top \tanh(\mathbf{W}_o \mathbf{o}_t + \mathbf{W}_h \mathbf{h}_T + \mathbf{b}),
        \qquad a_t = \mathrm{softmax}_t(e_t),
        \qquad \mathbf{c} = \sum_{t=1}^{T} a_t \mathbf{o}_t
    """

    def __init__(self, input_size: int, hidden_size: int = 20):
        super().__init__(input_size, hidden_size)
        self.w_o = nn.Linear(hidden_size, hidden_size, bias=False)
        self.w_h = nn.Linear(hidden_size, hidden_size)
        self.v = nn.Linear(hidden_size, 1, bias=False)

    def reset_parameters(self) -> None:
        super().reset_parameters()
        self.w_o.reset_parameters()
        self.w_h.reset_parameters()
        self.v.reset_parameters()

    def weights(self, outputs: Tensor, last_hidden: Tensor) -> Tensor:
        energy = self.v(torch.tanh(self.w_o(outputs) + self.w_h(last_hidden).unsqueeze(1)))
        return torch.softmax(energy.squeeze(-1), dim=1)


class LSTMMean(_LSTMReadout):
    """LSTM whose context is the mean of its outputs (uniform weights)."""

    def weights(self, outputs: Tensor, last_hidden: Tensor) -> Tensor:
        b, t, _ = outputs.shape
        return outputs.new_full((b, t), 1.0 / t)


class LSTMLast(_LSTMReadout):
    """LSTM whose context is its last output (one-hot weights on the last frame)."""

    def weights(self, outputs: Tensor, last_hidden: Tensor) -> Tensor:
        weights = outputs.new_zeros(outputs.shape[:2])
        weights[:, -1] = 1.0
        return weights


def make_temporal(name: str, input_size: int, hidden_size: int) -> _LSTMReadout:
    """Build the temporal layer named ``name`` (one of :data:`TEMPORALS`)."""
    layers = {"lstm_attn": LSTMAttention, "mean": LSTMMean, "last": LSTMLast}
    if name not in layers:
        raise ValueError(f"unknown temporal {name!r}; expected one of {TEMPORALS}")
    return layers[name](input_size, hidden_size)
