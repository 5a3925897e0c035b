"""The augmented views contrastive pretraining compares (paper, Graph Contrastive Learning:
Data Augmentation, Eq. 1), with what each view changed: notebook 04's look inside the loss."""

from __future__ import annotations

import pandas as pd
import torch

from sglib.core.proximity import VISIBLE
from sglib.data.augment import drop_visible_nodes, perturb_proximity


def augmented_views(batch, node_drop: float, proximity_shift: float, seed: int, views: int = 2):
    """``views`` augmented views of ``batch`` drawn as pretraining draws them (one seeded
    generator, :func:`sglib.data.augment.augment` view after view), and a table of what each
    view changed: visible agents dropped, agents moved one proximity class up or down, and
    ego<->agent edges that took a new type. Returns (list of views, table)."""
    generator = torch.Generator().manual_seed(seed)
    agents = ~batch.is_ego
    rows = {
        "original": {
            "nodes": batch.num_nodes,
            "visible agents": int((agents & (batch.proximity == VISIBLE)).sum()),
            "visible agents dropped": 0,
            "proximity moved up": 0,
            "proximity moved down": 0,
            "edges": int(batch.edge_index.shape[1]),
            "edges retyped": 0,
        }
    }
    out = []
    for k in range(views):
        dropped = drop_visible_nodes(batch, node_drop, generator)
        view = perturb_proximity(dropped, proximity_shift, generator)
        shift = view.proximity - dropped.proximity
        rows[f"view {k + 1}"] = {
            "nodes": view.num_nodes,
            "visible agents": int((~view.is_ego & (view.proximity == VISIBLE)).sum()),
            "visible agents dropped": batch.num_nodes - dropped.num_nodes,
            "proximity moved up": int((shift > 0).sum()),
            "proximity moved down": int((shift < 0).sum()),
            "edges": int(view.edge_index.shape[1]),
            "edges retyped": int((view.edge_type != dropped.edge_type).sum()),
        }
        out.append(view)
    return out, pd.DataFrame(rows).T
