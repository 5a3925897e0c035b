"""Decoders on top of the encoder (paper, Graph Contrastive Learning: Loss; Experiments).

:class:`ProjectionHead` is the pretext decoder p_phi that maps a context vector into the
contrastive space; :class:`ActionDecoder` is the downstream decoder q_psi that predicts
the ego action of the next frame.
"""

from __future__ import annotations

from torch import Tensor, nn
from torch_geometric.nn.inits import reset


class ProjectionHead(nn.Module):
    r"""p_phi: MLP with one hidden layer and normalisation, as in GraphCL / SimCLR.

    .. math::
        \mathbf{z} = \mathbf{W}_2\, \mathrm{ReLU}(\mathrm{BN}(\mathbf{W}_1 \mathbf{g} + \mathbf{b}_1)) + \mathbf{b}_2
    """

    def __init__(self, in_channels: int = 20, hidden_channels: int = 64, out_channels: int = 32):
        super().__init__()
        self.mlp = nn.Sequential(
            nn.Linear(in_channels, hidden_channels),
            nn.BatchNorm1d(hidden_channels),
            nn.ReLU(),
            nn.Linear(hidden_channels, out_channels),
        )

    def reset_parameters(self) -> None:
        """Re-draw both linear layers and reset the BN statistics, in construction order."""
        reset(self.mlp)

    def forward(self, context: Tensor) -> Tensor:
        return self.mlp(context)


class ActionDecoder(nn.Module):
    r"""q_psi: one LSTM step from the encoder's final state, then a linear classifier.

    .. math::
        (\hat{\mathbf{o}}, \cdot) = \mathrm{LSTM}(\mathbf{g};\ \mathbf{h}_T, \mathbf{c}_T),
        \qquad \mathrm{logits} = \mathbf{W}\hat{\mathbf{o}} + \mathbf{b}

    The LSTM takes the context vector g as its single input and starts from the
    LSTM-attn final hidden and cell states; its output is the predicted embedding of
    the next time step.
    """

    def __init__(self, embedding_size: int = 20, num_classes: int = 7):
        super().__init__()
        self.lstm = nn.LSTM(embedding_size, embedding_size, batch_first=True)
        self.classifier = nn.Linear(embedding_size, num_classes)

    def reset_parameters(self) -> None:
        self.lstm.reset_parameters()
        self.classifier.reset_parameters()

    def forward(self, context: Tensor, state: tuple[Tensor, Tensor]) -> Tensor:
        predicted, _ = self.lstm(context.unsqueeze(1), state)
        return self.classifier(predicted.squeeze(1))
