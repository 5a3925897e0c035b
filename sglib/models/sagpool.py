"""Self-attention graph pooling (paper, Encoder Architecture: SAGPool; Lee et al. 2019).

The pooling scores are the paper's spatial (node) attention: Explainability Analysis
draws them as a heat map over every input node, so :class:`PoolOutput` carries a score
for each input node, kept or not.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn
from torch_geometric.nn import GraphConv

POOLINGS = ("sag", "none")


class PoolOutput(NamedTuple):
    x: Tensor  # (K, F) features of the kept nodes, gated by their score
    batch: Tensor  # (K,) graph id of each kept node, sorted
    perm: Tensor  # (K,) indices of the kept nodes into the input nodes
    scores: Tensor  # (N,) attention score of every input node


def topk_per_graph(score: Tensor, batch: Tensor, num_graphs: int, ratio: float) -> Tensor:
    """Indices of the ``ceil(ratio * n_g)`` highest-scoring nodes of each graph ``g``.

    Vectorised: a stable sort by descending score, then a stable sort by graph, gives
    each node its rank within its graph; ties keep node order. The result is sorted by
    graph, and by descending score within a graph. ``ratio * n`` is rounded up after
    dropping float noise (so 0.3 * 10 keeps 3, not 4).
    """
    by_score = torch.argsort(score, descending=True, stable=True)
    order = by_score[torch.argsort(batch[by_score], stable=True)]
    sizes = torch.bincount(batch, minlength=num_graphs)
    starts = torch.cumsum(sizes, 0) - sizes
    graph = batch[order]
    rank = torch.arange(order.numel(), device=score.device) - starts[graph]
    k = torch.ceil(ratio * sizes.to(torch.float64) - 1e-9).long()
    return order[rank < k[graph]]


class SAGPool(nn.Module):
    r"""SAGPool: keep the top :math:`\lceil \mathrm{ratio} \cdot n \rceil` nodes of each graph.

    .. math::
        \mathbf{s} = \mathrm{GraphConv}(\mathbf{X}, \mathbf{A}) \in \mathbb{R}^{N},
        \qquad \mathrm{idx} = \mathrm{top}_k(\mathbf{s}),
        \qquad \mathbf{X}' = \mathbf{X}_{\mathrm{idx}} \odot \tanh(\mathbf{s}_{\mathrm{idx}})

    The score GNN is ``GraphConv(in_channels, 1)`` (sum aggregation) over all edges,
    ignoring relation types: the relations already shaped the node embeddings it scores.
    ``scores`` in the output is :math:`\tanh(\mathbf{s})` for every input node.
    """

    def __init__(self, in_channels: int, ratio: float = 0.5):
        super().__init__()
        if not 0.0 < ratio <= 1.0:
            raise ValueError(f"ratio must be in (0, 1], got {ratio}")
        self.in_channels, self.ratio = in_channels, ratio
        self.score = GraphConv(in_channels, 1)

    def reset_parameters(self) -> None:
        """Re-draw the score GNN (construction draws it twice: PyG's Linear, then GraphConv's reset)."""
        self.score.reset_parameters()

    def forward(self, x: Tensor, edge_index: Tensor, batch: Tensor, num_graphs: int) -> PoolOutput:
        raw = self.score(x, edge_index).view(-1)
        perm = topk_per_graph(raw, batch, num_graphs, self.ratio)
        scores = torch.tanh(raw)
        gated = x.index_select(0, perm) * scores.index_select(0, perm).unsqueeze(-1)  # index_select: cheap backward
        return PoolOutput(gated, batch[perm], perm, scores)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.in_channels}, ratio={self.ratio})"


class NoPool(nn.Module):
    """Identity pooling for ablations: every node kept, every score 1."""

    def reset_parameters(self) -> None:
        """Nothing to reset: the layer has no parameters."""

    def forward(self, x: Tensor, edge_index: Tensor, batch: Tensor, num_graphs: int) -> PoolOutput:
        perm = torch.arange(x.shape[0], device=x.device)
        return PoolOutput(x, batch, perm, x.new_ones(x.shape[0]))


def make_pool(name: str, in_channels: int, ratio: float) -> nn.Module:
    """Build the pooling layer named ``name`` (one of :data:`POOLINGS`)."""
    if name == "sag":
        return SAGPool(in_channels, ratio)
    if name == "none":
        return NoPool()
    raise ValueError(f"unknown pooling {name!r}; expected one of {POOLINGS}")
