"""A collated batch of scene-graph sequences, laid out for batched message passing.

B sequences of T frames become one disjoint union of B*T graphs. Graph ``g = s*T + t``
is frame ``t`` of sequence ``s``; ``batch[i]`` is the graph of node ``i``. Edges are
global node indices. Relation types ``0..NUM_PROXIMITY-1`` are the ego<->agent
proximity relations (visible, near, near_collision); further relations, when enabled
in the graph config, take the ids after them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch
from torch import Tensor


@dataclass
class SequenceBatch:
    x: Tensor  # (N, F) float node features
    edge_index: Tensor  # (2, E) long, global node ids (source, target)
    edge_type: Tensor  # (E,) long relation ids
    batch: Tensor  # (N,) long graph id of each node, graph = seq * T + t
    is_ego: Tensor  # (N,) bool
    proximity: Tensor  # (N,) long proximity class of agent nodes, -1 for the ego
    num_sequences: int
    seq_len: int
    y: Tensor | None = None  # (B,) long next-frame ego action
    index: Tensor | None = None  # (B,) long window ids in the source dataset

    @property
    def num_graphs(self) -> int:
        return self.num_sequences * self.seq_len

    @property
    def num_nodes(self) -> int:
        return int(self.x.shape[0])

    def to(self, device) -> "SequenceBatch":
        moved = {
            f.name: getattr(self, f.name).to(device)
            if isinstance(getattr(self, f.name), Tensor)
            else getattr(self, f.name)
            for f in fields(self)
        }
        return SequenceBatch(**moved)

    def replace(self, **changes) -> "SequenceBatch":
        return replace(self, **changes)

    def validate(self) -> None:
        """Check the layout invariants (used in tests and after augmentation)."""
        n = self.num_nodes
        assert self.batch.shape == (n,) and self.is_ego.shape == (n,) and self.proximity.shape == (n,)
        assert self.edge_index.shape[0] == 2 and self.edge_index.shape[1] == self.edge_type.shape[0]
        if self.edge_index.numel():
            assert int(self.edge_index.min()) >= 0 and int(self.edge_index.max()) < n
        assert int(self.is_ego.sum()) == self.num_graphs, "every graph has exactly one ego node"
        if n:
            assert int(self.batch.max()) < self.num_graphs
            assert bool((self.batch[1:] >= self.batch[:-1]).all()), "nodes sorted by graph"
        assert bool((self.proximity[self.is_ego] == -1).all())


def remove_nodes(batch: SequenceBatch, drop: Tensor) -> SequenceBatch:
    """``batch`` without the nodes where ``drop`` (N,) is True and every edge touching them.

    Node ids are compacted in order, so nodes stay sorted by graph.
    """
    keep = ~drop
    new_id = torch.cumsum(keep, 0) - 1
    edge_keep = keep[batch.edge_index[0]] & keep[batch.edge_index[1]]
    return batch.replace(
        x=batch.x[keep],
        edge_index=new_id[batch.edge_index[:, edge_keep]],
        edge_type=batch.edge_type[edge_keep],
        batch=batch.batch[keep],
        is_ego=batch.is_ego[keep],
        proximity=batch.proximity[keep],
    )


def graph_sizes(batch: SequenceBatch) -> Tensor:
    """Number of nodes in each of the B*T graphs."""
    return torch.bincount(batch.batch, minlength=batch.num_graphs)
