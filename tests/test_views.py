"""The augmented views notebook 04 shows (sglib.analysis.views)."""

from __future__ import annotations

import torch

from sglib.core.proximity import VISIBLE
from sglib.data.augment import augment
from sglib.analysis.views import augmented_views
from tests.test_augment import make_batch


def test_augmented_views_are_pretrainings_views_and_count_their_changes():
    batch = make_batch(num_sequences=4, seq_len=5, max_agents=6, seed=3)
    views, table = augmented_views(batch, node_drop=0.5, proximity_shift=0.5, seed=7)
    generator = torch.Generator().manual_seed(7)
    expected = [augment(batch, node_drop=0.5, proximity_shift=0.5, generator=generator) for _ in range(2)]
    for view, want in zip(views, expected):
        for field in ("x", "edge_index", "edge_type", "proximity", "is_ego", "batch"):
            assert torch.equal(getattr(view, field), getattr(want, field))
    assert list(table.index) == ["original", "view 1", "view 2"]
    visible = int((~batch.is_ego & (batch.proximity == VISIBLE)).sum())
    assert table.loc["original", "visible agents"] == visible
    for k, view in enumerate(views, start=1):
        row = table.loc[f"view {k}"]
        assert row["nodes"] == view.num_nodes == batch.num_nodes - row["visible agents dropped"]
        assert 0 <= row["visible agents dropped"] <= visible
        # both augmentations changed something at p = 0.5 on this batch
        assert row["visible agents dropped"] > 0 and row["proximity moved up"] + row["proximity moved down"] > 0
        # each moved agent retypes its two ego<->agent edges (the batch has no other proximity-typed edges)
        assert row["edges retyped"] == 2 * (row["proximity moved up"] + row["proximity moved down"])


def test_augmented_views_without_augmentation_change_nothing():
    batch = make_batch(seed=1)
    views, table = augmented_views(batch, node_drop=0.0, proximity_shift=0.0, seed=0)
    assert all(torch.equal(v.edge_type, batch.edge_type) and v.num_nodes == batch.num_nodes for v in views)
    assert (
        (table[["visible agents dropped", "proximity moved up", "proximity moved down", "edges retyped"]] == 0)
        .all()
        .all()
    )
