"""Scene graphs, one per frame (paper, Methodology: Scene Graphs), and their collation.

A frame's graph has an ego node plus one node per annotated box. Node features are
multi-hot over the reduced ROAD vocabularies in a fixed order (agent class, actions,
locations) followed by an ego flag. Edges join the ego and every agent in both
directions; the relation type is the agent's proximity class (visible, near,
near_collision). An optional further relation, ``colocated``, joins two agents that
share a location label (e.g. both in the vehicle lane), in both directions: agents in
one lane or on one crossing interact, which the ego-centric star alone cannot express.

Graphs of many frames live in one flat :class:`SceneGraphStore` (CSR pointers over
nodes and edges, edges in frame-local ids); :func:`collate` gathers any set of frames
into a :class:`~sglib.data.batch.SequenceBatch` with a few vectorised tensor ops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from sglib.data.batch import SequenceBatch
from sglib.core.errors import InputError
from sglib.core.proximity import NUM_PROXIMITY

RELATIONS = ("proximity", "colocated")


@dataclass
class SceneGraphStore:
    x: Tensor  # (N, F) float32 node features
    proximity: Tensor  # (N,) long, -1 for ego nodes
    is_ego: Tensor  # (N,) bool
    box_row: Tensor  # (N,) long BoxTable row of each agent node, -1 for ego nodes
    node_ptr: Tensor  # (G+1,) long
    edge_index: Tensor  # (2, E) long, frame-local node ids
    edge_type: Tensor  # (E,) long
    edge_ptr: Tensor  # (G+1,) long
    frame_row: Tensor  # (G,) long FrameTable row of each graph
    feature_names: list[str]
    num_relations: int

    @property
    def num_frames(self) -> int:
        return int(self.frame_row.shape[0])


def feature_names(labels: dict[str, list[str]]) -> list[str]:
    """Node feature columns: agent, action and location names in list order, then ``ego``."""
    return (
        [f"agent:{n}" for n in labels["agent"]]
        + [f"action:{n}" for n in labels["action"]]
        + [f"loc:{n}" for n in labels["loc"]]
        + ["ego"]
    )


def build_scene_graphs(ann, rows: np.ndarray, proximity: np.ndarray, relations=("proximity",)) -> SceneGraphStore:
    """Scene graphs of the FrameTable ``rows``; ``proximity`` gives the class of every box.

    Vectorised over all frames: no Python loop over frames or boxes.
    """
    unknown = set(relations) - set(RELATIONS)
    if unknown or "proximity" not in relations:
        raise InputError(f"relations must include 'proximity' and come from {RELATIONS}, got {tuple(relations)}")
    rows = np.asarray(rows, dtype=np.int64)
    box_ptr = np.asarray(ann.frames.box_ptr)
    n_boxes = box_ptr[rows + 1] - box_ptr[rows]
    n_nodes = n_boxes + 1
    node_ptr = np.concatenate([[0], np.cumsum(n_nodes)])
    total = int(node_ptr[-1])

    first_box = box_ptr[rows]
    box_rows = gather_ranges(torch.from_numpy(first_box), torch.from_numpy(n_boxes)).numpy()
    graph_of_box = np.repeat(np.arange(len(rows)), n_boxes)
    local_of_box = box_rows - np.repeat(first_box, n_boxes) + 1  # the ego is local node 0
    agent_nodes = node_ptr[graph_of_box] + local_of_box
    ego_nodes = node_ptr[:-1]

    names = feature_names(ann.labels)
    x = np.zeros((total, len(names)), dtype=np.float32)
    x[agent_nodes, :-1] = np.concatenate(
        [ann.boxes.agent[box_rows], ann.boxes.action[box_rows], ann.boxes.loc[box_rows]], axis=1
    )
    x[ego_nodes, -1] = 1.0
    node_proximity = np.full(total, -1, dtype=np.int64)
    box_proximity = np.asarray(proximity)[box_rows].astype(np.int64)
    if len(box_proximity) and (box_proximity.min() < 0 or box_proximity.max() >= NUM_PROXIMITY):
        raise InputError("proximity classes must lie in [0, 3): depth was not computed for every box")
    node_proximity[agent_nodes] = box_proximity
    box_row = np.full(total, -1, dtype=np.int64)
    box_row[agent_nodes] = box_rows

    # ego -> agent and agent -> ego, relation = proximity class
    src = [np.zeros_like(local_of_box), local_of_box]
    dst = [local_of_box, np.zeros_like(local_of_box)]
    etype = [box_proximity, box_proximity]
    egraph = [graph_of_box, graph_of_box]
    num_relations = NUM_PROXIMITY
    if "colocated" in relations:
        pairs = _colocated_pairs(ann.boxes.loc[box_rows], graph_of_box, n_boxes)
        i, j = pairs
        src += [local_of_box[i], local_of_box[j]]
        dst += [local_of_box[j], local_of_box[i]]
        etype += [np.full(len(i), num_relations, dtype=np.int64)] * 2
        egraph += [graph_of_box[i], graph_of_box[i]]
        num_relations += 1
    src, dst, etype, egraph = (np.concatenate(a) for a in (src, dst, etype, egraph))
    order = np.argsort(egraph, kind="stable")
    edge_ptr = np.concatenate([[0], np.cumsum(np.bincount(egraph, minlength=len(rows)))])

    return SceneGraphStore(
        x=torch.from_numpy(x),
        proximity=torch.from_numpy(node_proximity),
        is_ego=torch.from_numpy(node_proximity < 0),
        box_row=torch.from_numpy(box_row),
        node_ptr=torch.from_numpy(node_ptr),
        edge_index=torch.from_numpy(np.stack([src[order], dst[order]]).astype(np.int64)),
        edge_type=torch.from_numpy(etype[order].astype(np.int64)),
        edge_ptr=torch.from_numpy(edge_ptr.astype(np.int64)),
        frame_row=torch.from_numpy(rows),
        feature_names=names,
        num_relations=num_relations,
    )


def _colocated_pairs(loc: np.ndarray, graph_of_box: np.ndarray, n_boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i < j) of boxes in the same frame that share a location label."""
    pair_counts = n_boxes * n_boxes
    first = np.cumsum(n_boxes) - n_boxes
    flat = np.arange(int(pair_counts.sum())) - np.repeat(np.cumsum(pair_counts) - pair_counts, pair_counts)
    k = np.repeat(n_boxes, pair_counts)
    base = np.repeat(first, pair_counts)
    i, j = base + flat // np.maximum(k, 1), base + flat % np.maximum(k, 1)
    keep = (i < j) & ((loc[i] & loc[j]).any(axis=1) if len(i) else np.zeros(0, dtype=bool))
    return i[keep], j[keep]


def collate(
    store: SceneGraphStore, frames: Tensor, y: Tensor | None = None, index: Tensor | None = None
) -> SequenceBatch:
    """Gather the graphs ``frames`` (B, T) of ``store`` into one batch; graph ``s*T + t``."""
    num_sequences, seq_len = frames.shape
    flat = frames.reshape(-1)
    sizes = store.node_ptr[flat + 1] - store.node_ptr[flat]
    new_ptr = torch.cat([sizes.new_zeros(1), torch.cumsum(sizes, 0)])
    nodes = gather_ranges(store.node_ptr[flat], sizes)
    edge_sizes = store.edge_ptr[flat + 1] - store.edge_ptr[flat]
    edges = gather_ranges(store.edge_ptr[flat], edge_sizes)
    offsets = torch.repeat_interleave(new_ptr[:-1], edge_sizes)
    return SequenceBatch(
        x=store.x[nodes],
        edge_index=store.edge_index[:, edges] + offsets,
        edge_type=store.edge_type[edges],
        batch=torch.repeat_interleave(torch.arange(len(flat)), sizes),
        is_ego=store.is_ego[nodes],
        proximity=store.proximity[nodes],
        num_sequences=int(num_sequences),
        seq_len=int(seq_len),
        y=y,
        index=index,
    )


def gather_ranges(starts: Tensor, lengths: Tensor) -> Tensor:
    """Concatenation of ``arange(s, s + l)`` for every (s, l) of two 1-D tensors."""
    offsets = torch.repeat_interleave(torch.cumsum(lengths, 0) - lengths, lengths)
    return torch.repeat_interleave(starts, lengths) + (torch.arange(int(lengths.sum())) - offsets)
