"""The scene-graph sequence encoder f_theta (paper, Encoder Architecture).

MR-GCN layers -> SAGPool -> add readout + Linear (one embedding per frame) -> LSTM-attn
(one context vector per sequence). One forward runs over a whole collated
:class:`~sglib.data.batch.SequenceBatch` of B*T graphs; per-graph embeddings are reshaped to
(B, T, .) using graph = seq * T + t.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.utils import scatter

from sglib.data.batch import SequenceBatch
from sglib.models.mrgin import make_conv
from sglib.models.sagpool import make_pool
from sglib.models.temporal import make_temporal
from sglib.core.proximity import NUM_PROXIMITY


class EncoderOutput(NamedTuple):
    context: Tensor  # (B, embedding_size) spatio-temporal embedding g
    state: tuple[Tensor, Tensor]  # final LSTM (h, c), each (1, B, embedding_size)
    temporal_weights: Tensor  # (B, T) temporal attention
    node_scores: Tensor  # (N,) spatial attention (SAGPool score) of every input node
    kept: Tensor  # (K,) indices of the nodes SAGPool kept
    frame_embeddings: Tensor  # (B, T, hidden_channels) per-frame graph embeddings


class SceneGraphEncoder(nn.Module):
    """Spatio-temporal scene-graph encoder.

    Args:
        in_channels: node feature size.
        hidden_channels: conv width and frame-embedding size (paper: 64).
        embedding_size: LSTM hidden size = context size (paper: 20).
        num_relations: relation types in ``edge_type`` (3 proximity relations by default).
        num_layers: conv layers (K hops), each followed by ReLU and dropout.
        pool_ratio: fraction of nodes SAGPool keeps per graph.
        conv: ``'mrgin'`` (paper) | ``'rgcn'`` | ``'rgat'``.
        pooling: ``'sag'`` (paper) | ``'none'``.
        temporal: ``'lstm_attn'`` (paper) | ``'mean'`` | ``'last'``.
        dropout: dropout after each conv layer (the paper's ``drop_ratio``).
    """

    def __init__(
        self,
        in_channels: int,
        hidden_channels: int = 64,
        embedding_size: int = 20,
        num_relations: int = NUM_PROXIMITY,
        num_layers: int = 2,
        pool_ratio: float = 0.5,
        conv: str = "mrgin",
        pooling: str = "sag",
        temporal: str = "lstm_attn",
        dropout: float = 0.0,
    ):
        super().__init__()
        if num_layers < 1:
            raise ValueError(f"num_layers must be >= 1, got {num_layers}")
        self.dropout = dropout
        self.convs = nn.ModuleList(
            make_conv(conv, in_channels if i == 0 else hidden_channels, hidden_channels, num_relations)
            for i in range(num_layers)
        )
        self.pool = make_pool(pooling, hidden_channels, pool_ratio)
        self.readout = nn.Linear(hidden_channels, hidden_channels)
        self.temporal = make_temporal(temporal, hidden_channels, embedding_size)

    def reset_parameters(self) -> None:
        """Reset every layer, in construction order (construction itself does not call this)."""
        for conv in self.convs:
            conv.reset_parameters()
        self.pool.reset_parameters()
        self.readout.reset_parameters()
        self.temporal.reset_parameters()

    def forward(self, batch: SequenceBatch) -> EncoderOutput:
        h = batch.x
        for conv in self.convs:
            h = F.dropout(F.relu(conv(h, batch.edge_index, batch.edge_type)), self.dropout, self.training)
        pooled = self.pool(h, batch.edge_index, batch.batch, batch.num_graphs)
        graphs = scatter(pooled.x, pooled.batch, dim=0, dim_size=batch.num_graphs, reduce="sum")
        frames = self.readout(graphs).view(batch.num_sequences, batch.seq_len, -1)
        out = self.temporal(frames)
        return EncoderOutput(out.context, out.state, out.weights, pooled.scores, pooled.perm, frames)


def split_sequences(batch: SequenceBatch) -> list[SequenceBatch]:
    """Split a collated batch into B one-sequence batches (the unbatched reference path)."""
    t = batch.seq_len
    node_counts = torch.bincount(batch.batch // t, minlength=batch.num_sequences)
    node_starts = (torch.cumsum(node_counts, 0) - node_counts).tolist()
    edge_seq = batch.batch[batch.edge_index[0]] // t
    parts = []
    for s, (start, count) in enumerate(zip(node_starts, node_counts.tolist())):
        nodes = slice(start, start + count)
        edges = edge_seq == s
        parts.append(
            SequenceBatch(
                x=batch.x[nodes],
                edge_index=batch.edge_index[:, edges] - start,
                edge_type=batch.edge_type[edges],
                batch=batch.batch[nodes] - s * t,
                is_ego=batch.is_ego[nodes],
                proximity=batch.proximity[nodes],
                num_sequences=1,
                seq_len=t,
                y=None if batch.y is None else batch.y[s : s + 1],
                index=None if batch.index is None else batch.index[s : s + 1],
            )
        )
    return parts
