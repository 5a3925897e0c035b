"""Small look-ups the data and encoder notebooks show (01-03), kept out of the notebooks.

Example frames and windows are chosen by stated criteria, never by hard-coded ids.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from sglib.data.depth import load_rgb
from sglib.core.proximity import PROXIMITY_CLASSES


def frame_label_counts(ann) -> dict[str, int]:
    """Ego action of every annotated frame, keyed by av_action label name."""
    ego = ann.frames.ego_action[ann.frames.annotated & (ann.frames.ego_action >= 0)]
    counts = np.bincount(ego, minlength=len(ann.labels["av_action"]))
    return {name: int(c) for name, c in zip(ann.labels["av_action"], counts)}


def example_frames(ds, k: int = 3) -> list[int]:
    """FrameTable rows of window frames with the most distinct proximity classes, then
    the most boxes (ties: earliest row)."""
    proximity = ds.box_proximity()
    ptr = ds.ann.frames.box_ptr
    rows = np.unique(ds.windows.rows)
    classes = np.array([len(set(proximity[ptr[r] : ptr[r + 1]].tolist()) - {-1}) for r in rows])
    boxes = ptr[rows + 1] - ptr[rows]
    order = np.lexsort((rows, -boxes, -classes))
    return [int(r) for r in rows[order[:k]]]


def frame_images(ann, rows) -> list[np.ndarray]:
    """RGB images of FrameTable rows."""
    return [load_rgb(ann, r) for r in rows]


def rid_maps(backend, ann, rows) -> list[np.ndarray]:
    """The backend's RID map of each frame (files: stored maps; ground: the ground plane)."""
    return [backend.rid_map(ann, r) for r in rows]


def proximity_counts(ds) -> pd.DataFrame:
    """Boxes per proximity class over the frames used by the windows."""
    proximity = ds.box_proximity()
    counts = np.bincount(proximity[proximity >= 0], minlength=len(PROXIMITY_CLASSES))
    return pd.DataFrame({"proximity": PROXIMITY_CLASSES, "boxes": counts, "share": counts / max(counts.sum(), 1)})


def busiest_window(ds) -> int:
    """The window whose last frame shows the most proximity classes, then the most agents
    (ties: the earliest window)."""
    last = ds.frames[:, -1].numpy()
    ptr, proximity = ds.store.node_ptr.numpy(), ds.store.proximity.numpy()
    sizes = ptr[last + 1] - ptr[last]
    classes = np.array([len(set(proximity[ptr[g] : ptr[g + 1]].tolist()) - {-1}) for g in last])
    return int(np.lexsort((np.arange(len(last)), -sizes, -classes))[0])


def graph_statistics(ds, config) -> pd.DataFrame:
    """Samples, graphs, nodes and edges per graph, relations and split sizes."""
    from sglib.data.dataset import split_indices

    store = ds.store
    nodes = (store.node_ptr[1:] - store.node_ptr[:-1]).float()
    edges = (store.edge_ptr[1:] - store.edge_ptr[:-1]).float()
    train, val = split_indices(config, ds)
    rows = {
        "samples (windows)": len(ds),
        "frame graphs": store.num_frames,
        "node features": ds.num_features,
        "relation types": store.num_relations,
        "nodes per graph (mean)": round(float(nodes.mean()), 2),
        "nodes per graph (max)": int(nodes.max()),
        "edges per graph (mean)": round(float(edges.mean()), 2),
        "ego-only graphs": int((nodes == 1).sum()),
        f"train samples ({config.data.split} split)": len(train),
        "validation samples": len(val),
    }
    return pd.DataFrame({"value": rows})


def parameter_counts(*modules) -> pd.DataFrame:
    """Trainable parameters of each module's children."""
    rows = []
    for module in modules:
        for name, child in module.named_children():
            rows.append(
                {"model": type(module).__name__, "part": name, "parameters": sum(p.numel() for p in child.parameters())}
            )
    return pd.DataFrame(rows)


def output_shapes(batch, out) -> pd.DataFrame:
    """Shapes of a batch and of the encoder's outputs."""
    shapes = {
        "batch.x (nodes, features)": tuple(batch.x.shape),
        "batch.edge_index": tuple(batch.edge_index.shape),
        "graphs (B x T)": (batch.num_sequences, batch.seq_len),
        "frame_embeddings (B, T, hidden)": tuple(out.frame_embeddings.shape),
        "context (B, embedding)": tuple(out.context.shape),
        "state h, c": (tuple(out.state[0].shape), tuple(out.state[1].shape)),
        "temporal_weights (B, T)": tuple(out.temporal_weights.shape),
        "node_scores (every node)": tuple(out.node_scores.shape),
        "kept nodes": tuple(out.kept.shape),
    }
    return pd.DataFrame({"shape": {k: str(v) for k, v in shapes.items()}})


def node_scores_table(ds, batch, out, sequence: int = 0) -> pd.DataFrame:
    """SAGPool score and kept flag of every node in one sequence of ``batch``."""
    graph = batch.batch
    mask = (graph // batch.seq_len) == sequence
    kept = np.zeros(batch.num_nodes, dtype=bool)
    kept[out.kept.numpy()] = True
    agent_cols = [i for i, n in enumerate(ds.store.feature_names) if n.startswith("agent:")]
    names = np.array([n.split(":", 1)[1] for n in np.array(ds.store.feature_names)[agent_cols]])
    x = batch.x[mask].numpy()
    labels = np.where(batch.is_ego[mask].numpy(), "ego", names[x[:, agent_cols].argmax(1)])
    return pd.DataFrame(
        {
            "frame": (graph[mask] % batch.seq_len).numpy(),
            "node": labels,
            "proximity": [PROXIMITY_CLASSES[p] if p >= 0 else "-" for p in batch.proximity[mask].tolist()],
            "score": out.node_scores[mask].numpy().round(3),
            "kept": kept[mask.numpy()],
        }
    )
