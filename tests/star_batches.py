"""Hand-built scene graphs for explainer tests: every frame an ego joined to its agents."""

from __future__ import annotations

import numpy as np
import torch

from sglib.data.batch import SequenceBatch


def star_batch(xs, graph, ego, proximity, edges, types, num_sequences: int, seq_len: int) -> SequenceBatch:
    """A :class:`SequenceBatch` of node rows ``xs`` in graphs ``graph`` (frame ``s * seq_len + t``),
    their ego flags and proximities, and the typed ``edges`` (pairs of node rows); label 1."""
    return SequenceBatch(
        x=torch.tensor(np.array(xs), dtype=torch.float32),
        edge_index=torch.tensor(edges, dtype=torch.long).T.reshape(2, -1),
        edge_type=torch.tensor(types, dtype=torch.long),
        batch=torch.tensor(graph),
        is_ego=torch.tensor(ego),
        proximity=torch.tensor(proximity),
        num_sequences=num_sequences,
        seq_len=seq_len,
        y=torch.ones(num_sequences, dtype=torch.long),
    )
