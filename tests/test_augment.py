"""Scene-graph augmentations (paper, Graph Contrastive Learning: Data Augmentation)."""

from __future__ import annotations

import pytest
import torch

from sglib.data.augment import augment, drop_visible_nodes, perturb_proximity
from sglib.data.batch import SequenceBatch
from sglib.core.proximity import NEAR, NEAR_COLLISION, NUM_PROXIMITY, VISIBLE


def make_batch(num_sequences=3, seq_len=4, max_agents=5, seed=0, repeat_frames=False):
    """Per graph an ego (first) + k agents; ego<->agent edges both ways with type = agent
    proximity, agent i -> agent i+1 edges of type 3. x[:, 0] is a unique node id.
    With ``repeat_frames`` all graphs are copies of the first."""
    gen = torch.Generator().manual_seed(seed)
    first = None
    edges, types, graph_ids, ego, prox = [], [], [], [], []
    offset = 0
    for g in range(num_sequences * seq_len):
        if first is None or not repeat_frames:
            k = int(torch.randint(0, max_agents + 1, (1,), generator=gen))
            p = torch.randint(0, NUM_PROXIMITY, (k,), generator=gen)
            first = (k, p)
        k, p = first
        graph_ids.append(torch.full((k + 1,), g))
        ego.append(torch.tensor([True] + [False] * k))
        prox.append(torch.cat([torch.tensor([-1]), p]))
        for i in range(k):
            a = offset + 1 + i
            edges += [(offset, a), (a, offset)]
            types += [int(p[i])] * 2
            if i + 1 < k:
                edges.append((a, a + 1))
                types.append(3)
        offset += k + 1
    n = offset
    order = torch.randperm(len(types), generator=gen)
    batch = SequenceBatch(
        x=torch.stack([torch.arange(n, dtype=torch.float), torch.randn(n, generator=gen)], dim=1),
        edge_index=torch.tensor(edges, dtype=torch.long).reshape(-1, 2).T[:, order].contiguous(),
        edge_type=torch.tensor(types, dtype=torch.long)[order],
        batch=torch.cat(graph_ids),
        is_ego=torch.cat(ego),
        proximity=torch.cat(prox),
        num_sequences=num_sequences,
        seq_len=seq_len,
    )
    batch.validate()
    return batch


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


def node_ids(b):
    return b.x[:, 0].long()


def edge_set(b):
    ids = node_ids(b)
    return set(zip(ids[b.edge_index[0]].tolist(), ids[b.edge_index[1]].tolist(), b.edge_type.tolist()))


def assert_same(a, b):
    for name in ("x", "edge_index", "edge_type", "batch", "is_ego", "proximity"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name


def assert_consistent_edge_types(b):
    """Every ego<->agent edge has type = the agent's proximity; other edges have type >= 3."""
    src, dst = b.edge_index
    ego_edge = b.is_ego[src] ^ b.is_ego[dst]
    agent = torch.where(b.is_ego[src], dst, src)
    assert torch.equal(b.edge_type[ego_edge], b.proximity[agent[ego_edge]])
    assert (b.edge_type[~ego_edge] >= NUM_PROXIMITY).all()


# --- drop_visible_nodes -------------------------------------------------------------------


def test_drop_all_visible_keeps_ego_and_closer_agents():
    b = make_batch(seed=1)
    out = drop_visible_nodes(b, 1.0, gen())
    out.validate()
    kept = set(node_ids(out).tolist())
    expected = set(node_ids(b)[b.is_ego | (b.proximity != VISIBLE)].tolist())
    assert kept == expected
    assert out.is_ego.sum() == b.num_graphs


def test_drop_only_visible_and_edges_follow():
    b = make_batch(num_sequences=8, seed=2)
    out = drop_visible_nodes(b, 0.5, gen(3))
    out.validate()
    original = dict(zip(node_ids(b).tolist(), zip(b.proximity.tolist(), b.batch.tolist(), b.is_ego.tolist())))
    kept = set(node_ids(out).tolist())
    dropped = set(original) - kept
    assert dropped and all(original[i][0] == VISIBLE and not original[i][2] for i in dropped)
    for i, p, g, e in zip(node_ids(out).tolist(), out.proximity.tolist(), out.batch.tolist(), out.is_ego.tolist()):
        assert original[i] == (p, g, e)
    assert edge_set(out) == {(s, d, t) for s, d, t in edge_set(b) if s in kept and d in kept}


def test_drop_rate_is_p():
    b = make_batch(num_sequences=200, seq_len=5, max_agents=8, seed=4)
    visible = int((~b.is_ego & (b.proximity == VISIBLE)).sum())
    p = 0.3
    dropped = b.num_nodes - drop_visible_nodes(b, p, gen(5)).num_nodes
    sd = (visible * p * (1 - p)) ** 0.5
    assert abs(dropped - p * visible) < 4 * sd


def test_drop_draws_independently_per_graph():
    b = make_batch(num_sequences=4, seq_len=5, max_agents=6, seed=6, repeat_frames=True)
    out = drop_visible_nodes(b, 0.5, gen(7))
    sizes = torch.bincount(out.batch, minlength=out.num_graphs)
    assert len(set(sizes.tolist())) > 1


# --- perturb_proximity --------------------------------------------------------------------


def test_perturb_moves_by_one_within_range_and_updates_edges():
    b = make_batch(num_sequences=10, seed=8)
    out = perturb_proximity(b, 0.5, gen(9))
    out.validate()
    assert torch.equal(out.edge_index, b.edge_index) and torch.equal(out.x, b.x)
    agents = ~b.is_ego
    new, old = out.proximity[agents], b.proximity[agents]
    assert ((new >= 0) & (new < NUM_PROXIMITY)).all()
    changed = new != old
    assert changed.any() and ((new - old).abs()[changed] == 1).all()
    assert_consistent_edge_types(out)
    other = b.edge_type >= NUM_PROXIMITY
    assert torch.equal(out.edge_type[other], b.edge_type[other])


def test_perturb_change_rates():
    """Middle class moves with probability p; the end classes with p/2 (the move outward clamps)."""
    b = make_batch(num_sequences=300, seq_len=5, max_agents=8, seed=10)
    p = 0.4
    out = perturb_proximity(b, p, gen(11))
    changed = out.proximity != b.proximity
    for cls, rate in ((VISIBLE, p / 2), (NEAR, p), (NEAR_COLLISION, p / 2)):
        mask = ~b.is_ego & (b.proximity == cls)
        n = int(mask.sum())
        sd = (n * rate * (1 - rate)) ** 0.5
        assert abs(int(changed[mask].sum()) - rate * n) < 4 * sd, cls
    near = ~b.is_ego & (b.proximity == NEAR) & changed
    up = int((out.proximity[near] == NEAR_COLLISION).sum())
    assert abs(up - near.sum().item() / 2) < 4 * (near.sum().item() / 4) ** 0.5


# --- both ---------------------------------------------------------------------------------


@pytest.mark.parametrize("fn", [drop_visible_nodes, perturb_proximity])
def test_p_zero_is_identity(fn):
    b = make_batch(seed=12)
    assert_same(fn(b, 0.0, gen()), b)


def test_augment_zero_is_identity():
    b = make_batch(seed=12)
    assert_same(augment(b, node_drop=0.0, proximity_shift=0.0, generator=gen()), b)


def test_same_seed_same_view_other_seed_other_view():
    b = make_batch(num_sequences=6, seed=13)
    a1 = augment(b, generator=gen(42))
    a2 = augment(b, generator=gen(42))
    assert_same(a1, a2)
    a3 = augment(b, generator=gen(43))
    assert not (a3.num_nodes == a1.num_nodes and torch.equal(a3.proximity, a1.proximity))


def test_augment_chain_is_valid():
    b = make_batch(num_sequences=20, seed=14)
    out = augment(b, node_drop=0.5, proximity_shift=0.5, generator=gen(15))
    out.validate()
    assert out.num_sequences == b.num_sequences and out.seq_len == b.seq_len
    assert out.num_nodes < b.num_nodes
    assert_consistent_edge_types(out)


def test_augment_without_generator_and_bad_probability():
    augment(make_batch(seed=16)).validate()
    with pytest.raises(ValueError):
        drop_visible_nodes(make_batch(), 1.5)
