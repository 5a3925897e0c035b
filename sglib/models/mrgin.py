"""Multi-relational graph convolutions (paper, Encoder Architecture: MR-GCN).

The paper bases its MR-GCN on graph isomorphism networks (GIN, Xu et al. 2019);
:class:`MultiRelationalGINConv` is that layer. For ablations, :class:`RGCN` wraps PyG's
``RGCNConv`` and :class:`RGAT` is PyG ``RGATConv``'s default layer computed per node, both
behind the same ``forward(x, edge_index, edge_type)``; :func:`make_conv` picks one by name.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
import torch.nn.functional as F
from torch_geometric.nn import RGCNConv
from torch_geometric.nn.inits import glorot, reset, zeros
from torch_geometric.utils import softmax

CONVS = ("mrgin", "rgcn", "rgat")


class MultiRelationalGINConv(nn.Module):
    r"""GIN layer with relation-specific messages.

    .. math::
        \mathbf{h}_i' = \mathrm{MLP}\Big( (1 + \epsilon)\, \mathbf{W}_0 \mathbf{h}_i
            + \sum_{r=1}^{R} \sum_{j \in \mathcal{N}_r(i)} \mathbf{W}_r \mathbf{h}_j \Big),
        \qquad \mathrm{MLP} = \mathrm{Linear} \to \mathrm{BN} \to \mathrm{ReLU} \to \mathrm{Linear}

    where :math:`\mathcal{N}_r(i)` are the sources of edges of relation :math:`r` into
    :math:`i` (sum aggregation, as GIN needs for injectivity) and :math:`\epsilon` is
    learnt when ``train_eps``. With one relation and :math:`\mathbf{W}_0 = \mathbf{W}_1`
    this is GIN applied to :math:`\mathbf{W}\mathbf{h}`.

    Relation-batched: neighbour features are summed per (target, relation) with one
    ``index_add`` over all edges, then transformed by the stacked weights in one matrix
    product, :math:`\sum_r \sum_{j} \mathbf{W}_r \mathbf{h}_j = [\mathbf{A}_1\mathbf{H}
    | \dots | \mathbf{A}_R\mathbf{H}]\,[\mathbf{W}_1; \dots; \mathbf{W}_R]`. No loop over
    relations, no weight matrix gathered per edge, and the backward pass is an
    ``index_select`` (not a scatter of per-edge gradients).

    :meth:`reset_parameters` re-draws the weights in the order construction drew them,
    so after ``torch.manual_seed(s)`` it gives the layer built under the same seed.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        num_relations: int,
        eps: float = 0.0,
        train_eps: bool = True,
        batch_norm: bool = True,
    ):
        super().__init__()
        self.in_channels, self.out_channels, self.num_relations = in_channels, out_channels, num_relations
        self.initial_eps = float(eps)
        self.lin = nn.Linear(in_channels, (num_relations + 1) * out_channels, bias=False)
        self.mlp = nn.Sequential(
            nn.Linear(out_channels, out_channels),
            nn.BatchNorm1d(out_channels) if batch_norm else nn.Identity(),
            nn.ReLU(),
            nn.Linear(out_channels, out_channels),
        )
        if train_eps:
            self.eps = nn.Parameter(torch.tensor(float(eps)))
        else:
            self.register_buffer("eps", torch.tensor(float(eps)))

    def reset_parameters(self) -> None:
        """Re-draw W_0..W_R and the MLP (PyTorch's default inits), reset the BN statistics and eps."""
        self.lin.reset_parameters()
        reset(self.mlp)
        with torch.no_grad():
            self.eps.fill_(self.initial_eps)

    def forward(self, x: Tensor, edge_index: Tensor, edge_type: Tensor) -> Tensor:
        n, r = x.shape[0], self.num_relations
        weight = self.lin.weight.view(r + 1, self.out_channels, self.in_channels)  # W_0 .. W_R
        src, dst = edge_index
        neighbours = x.new_zeros(n * r, self.in_channels).index_add_(0, dst * r + edge_type, x.index_select(0, src))
        stacked = weight[1:].transpose(1, 2).reshape(r * self.in_channels, self.out_channels)
        relational = neighbours.view(n, r * self.in_channels) @ stacked
        return self.mlp((1 + self.eps) * (x @ weight[0].T) + relational)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.in_channels}, {self.out_channels}, num_relations={self.num_relations})"


class RGCN(nn.Module):
    """PyG ``RGCNConv`` (Schlichtkrull et al. 2018, mean aggregation) for ablations."""

    def __init__(self, in_channels: int, out_channels: int, num_relations: int):
        super().__init__()
        self.conv = RGCNConv(in_channels, out_channels, num_relations)

    def reset_parameters(self) -> None:
        self.conv.reset_parameters()

    def forward(self, x: Tensor, edge_index: Tensor, edge_type: Tensor) -> Tensor:
        return self.conv(x, edge_index, edge_type)


class RGAT(nn.Module):
    r"""Relational graph attention (Busbridge et al. 2019), the paper's suggested future work:
    PyG ``RGATConv``'s default (one head, across-relation additive self-attention, no
    cardinality ``mod``), computed per node instead of per edge.

    .. math::
        \mathbf{h}_i' = \mathbf{b} + \sum_{r} \sum_{j \in \mathcal{N}_r(i)} \alpha_{ij}^{r}\,
            \mathbf{W}_r \mathbf{h}_j, \qquad
        \alpha_{ij}^{r} = \operatorname{softmax}_{(j, r) \to i}\big(\mathrm{LeakyReLU}_{0.2}(
            \mathbf{q}^\top \mathbf{W}_r \mathbf{h}_i + \mathbf{k}^\top \mathbf{W}_r \mathbf{h}_j)\big)

    the softmax running over every edge into i, whatever its relation. RGATConv gathers an
    in x out weight matrix per edge and multiplies each edge's endpoints by it; here every node
    is transformed once per relation (:math:`\mathbf{W}_r \mathbf{h}` for all r in one
    product) and the query and key scores are per node, so an edge only gathers rows. The
    parameters and their draws (glorot W, q, k; zero bias) are RGATConv's: under one seed both
    give the same outputs up to float rounding (tests/test_models.py).
    """

    def __init__(self, in_channels: int, out_channels: int, num_relations: int, negative_slope: float = 0.2):
        super().__init__()
        self.in_channels, self.out_channels, self.num_relations = in_channels, out_channels, num_relations
        self.negative_slope = negative_slope
        self.weight = nn.Parameter(torch.empty(num_relations, in_channels, out_channels))
        self.q = nn.Parameter(torch.empty(out_channels, 1))
        self.k = nn.Parameter(torch.empty(out_channels, 1))
        self.bias = nn.Parameter(torch.empty(out_channels))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """RGATConv's initialisation, in its order: glorot W, q, k; zero bias."""
        glorot(self.weight)
        glorot(self.q)
        glorot(self.k)
        zeros(self.bias)

    def forward(self, x: Tensor, edge_index: Tensor, edge_type: Tensor) -> Tensor:
        n, r = x.shape[0], self.num_relations
        transformed = (x @ self.weight.transpose(0, 1).reshape(self.in_channels, r * self.out_channels)).view(
            n * r, self.out_channels
        )
        query, key = (transformed @ self.q).view(-1), (transformed @ self.k).view(-1)
        src, dst = edge_index
        src_rows, dst_rows = src * r + edge_type, dst * r + edge_type  # row of W_r h_j and W_r h_i
        scores = F.leaky_relu(query[dst_rows] + key[src_rows], self.negative_slope)
        alpha = softmax(scores, dst, num_nodes=n)
        messages = alpha.unsqueeze(1) * transformed.index_select(0, src_rows)
        return x.new_zeros(n, self.out_channels).index_add_(0, dst, messages) + self.bias

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.in_channels}, {self.out_channels}, num_relations={self.num_relations})"


def make_conv(name: str, in_channels: int, out_channels: int, num_relations: int) -> nn.Module:
    """Build the conv layer named ``name`` (one of :data:`CONVS`)."""
    if name == "mrgin":
        return MultiRelationalGINConv(in_channels, out_channels, num_relations)
    if name == "rgcn":
        return RGCN(in_channels, out_channels, num_relations)
    if name == "rgat":
        return RGAT(in_channels, out_channels, num_relations)
    raise ValueError(f"unknown conv {name!r}; expected one of {CONVS}")
