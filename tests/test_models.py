"""Encoder f_theta and its layers (paper, Encoder Architecture), and the decoders."""

from __future__ import annotations

import hashlib
import io
import math

import pytest
import torch
from torch_geometric.utils import scatter

from sglib.data.batch import SequenceBatch
from sglib.learn.losses import info_nce
from sglib.models import (
    CONVS,
    POOLINGS,
    TEMPORALS,
    ActionDecoder,
    LSTMAttention,
    LSTMLast,
    LSTMMean,
    RGAT,
    RGCN,
    MultiRelationalGINConv,
    NoPool,
    ProjectionHead,
    SAGPool,
    SceneGraphEncoder,
    split_sequences,
    topk_per_graph,
)

F_IN = 6


def make_batch(num_sequences=3, seq_len=4, max_agents=4, seed=0, agents=None, extra_relation=False):
    """Random sequences: per graph an ego (first) + k agents, ego<->agent edges both ways with
    type = agent proximity; with ``extra_relation``, agent i -> agent i+1 edges of type 3."""
    gen = torch.Generator().manual_seed(seed)
    xs, edges, types, graph_ids, ego, prox = [], [], [], [], [], []
    offset = 0
    for g in range(num_sequences * seq_len):
        k = agents if agents is not None else int(torch.randint(0, max_agents + 1, (1,), generator=gen))
        p = torch.randint(0, 3, (k,), generator=gen)
        xs.append(torch.randn(k + 1, F_IN, generator=gen))
        graph_ids.append(torch.full((k + 1,), g))
        ego.append(torch.tensor([True] + [False] * k))
        prox.append(torch.cat([torch.tensor([-1]), p]))
        for i in range(k):
            a = offset + 1 + i
            edges += [(offset, a), (a, offset)]
            types += [int(p[i])] * 2
            if extra_relation and i + 1 < k:
                edges.append((a, a + 1))
                types.append(3)
        offset += k + 1
    edge_index = torch.tensor(edges, dtype=torch.long).reshape(-1, 2).T
    edge_type = torch.tensor(types, dtype=torch.long)
    order = torch.randperm(edge_type.numel(), generator=gen)  # edges in no particular order
    batch = SequenceBatch(
        x=torch.cat(xs),
        edge_index=edge_index[:, order].contiguous(),
        edge_type=edge_type[order],
        batch=torch.cat(graph_ids),
        is_ego=torch.cat(ego),
        proximity=torch.cat(prox),
        num_sequences=num_sequences,
        seq_len=seq_len,
        y=torch.arange(num_sequences) % 7,
        index=torch.arange(num_sequences),
    )
    batch.validate()
    return batch


# --- MultiRelationalGINConv -------------------------------------------------------------


def test_gin_equation_by_hand():
    conv = MultiRelationalGINConv(2, 2, num_relations=2, eps=0.5, batch_norm=False)
    eye, swap = torch.eye(2), torch.tensor([[0.0, 1.0], [1.0, 0.0]])
    with torch.no_grad():
        conv.lin.weight.copy_(torch.cat([eye, 2 * eye, swap]))  # W_0 = I, W_1 = 2I, W_2 = swap
        conv.mlp[0].weight.copy_(eye)
        conv.mlp[0].bias.copy_(torch.tensor([-1.0, 0.0]))
        conv.mlp[3].weight.copy_(torch.tensor([[1.0, -1.0], [0.0, 1.0]]))
        conv.mlp[3].bias.copy_(torch.tensor([0.5, 0.0]))
    x = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    edge_index = torch.tensor([[1, 2, 0], [0, 0, 2]])  # 1->0 (rel 0), 2->0 (rel 1), 0->2 (rel 0)
    edge_type = torch.tensor([0, 1, 0])
    # Inner sums (1 + eps) W_0 h_i + sum_j W_r h_j:
    #   node 0: 1.5*(1,0) + 2*(0,1) + swap(1,1) = (2.5, 3)
    #   node 1: 1.5*(0,1)                       = (0, 1.5)
    #   node 2: 1.5*(1,1) + 2*(1,0)             = (3.5, 1.5)
    # Linear(I, bias (-1,0)) + ReLU: (1.5, 3), (0, 1.5), (2.5, 1.5)
    # Linear([[1,-1],[0,1]], bias (0.5, 0)):
    expected = torch.tensor([[-1.0, 3.0], [-1.0, 1.5], [1.5, 1.5]])
    torch.testing.assert_close(conv(x, edge_index, edge_type), expected)


def test_relation_batched_conv_matches_per_relation_loop():
    torch.manual_seed(0)
    b = make_batch(num_sequences=4, extra_relation=True)
    conv = MultiRelationalGINConv(F_IN, 8, num_relations=4).eval()
    with torch.no_grad():
        conv.eps.fill_(0.3)
    w = conv.lin.weight.view(5, 8, F_IN)  # W_0 .. W_4 as (out, in)
    src, dst = b.edge_index
    ref = 1.3 * b.x @ w[0].T
    for r in range(4):
        mask = b.edge_type == r
        ref = ref + scatter(b.x[src[mask]] @ w[r + 1].T, dst[mask], dim=0, dim_size=b.num_nodes, reduce="sum")
    torch.testing.assert_close(conv(b.x, b.edge_index, b.edge_type), conv.mlp(ref))


def test_gin_sums_neighbours():
    """Sum aggregation (GIN) separates one neighbour from two identical ones; mean would not."""
    conv = MultiRelationalGINConv(1, 4, num_relations=1, batch_norm=False)
    x = torch.ones(5, 1)
    edge_index = torch.tensor([[1, 3, 4], [0, 2, 2]])  # node 0 has one neighbour, node 2 has two
    out = conv(x, edge_index, torch.zeros(3, dtype=torch.long))
    assert not torch.allclose(out[0], out[2])


# --- RGAT ---------------------------------------------------------------------------------


def test_rgat_matches_pyg_rgatconv():
    """Same seed, same parameters as PyG's RGATConv (its default layer); same outputs and
    gradients up to float rounding, on edges of every relation in no particular order."""
    from torch_geometric.nn import RGATConv

    torch.manual_seed(3)
    ours = RGAT(F_IN, 8, 4)
    torch.manual_seed(3)
    theirs = RGATConv(F_IN, 8, 4)
    for name in ("weight", "q", "k", "bias"):
        assert torch.equal(getattr(ours, name), getattr(theirs, name)), name
    batch = make_batch(num_sequences=4, extra_relation=True)
    out_ours = ours(batch.x, batch.edge_index, batch.edge_type)
    out_theirs = theirs(batch.x, batch.edge_index, batch.edge_type)
    assert out_ours.abs().max() > 0.1  # not a layer that outputs ~0
    torch.testing.assert_close(out_ours, out_theirs, rtol=1e-5, atol=1e-6)
    weights = torch.randn(out_ours.shape, generator=torch.Generator().manual_seed(4))
    (out_ours * weights).sum().backward()
    (out_theirs * weights).sum().backward()
    for name in ("weight", "q", "k", "bias"):
        torch.testing.assert_close(getattr(ours, name).grad, getattr(theirs, name).grad, rtol=1e-4, atol=1e-5, msg=name)


def test_rgat_attention_spans_relations():
    """Across-relation attention: an edge's message weight depends on the edges of the
    other relations into the same node (a softmax over all of them)."""
    torch.manual_seed(5)
    conv = RGAT(2, 3, 2)
    x = torch.randn(3, 2)
    one = conv(x, torch.tensor([[1], [0]]), torch.tensor([0]))
    both = conv(x, torch.tensor([[1, 2], [0, 0]]), torch.tensor([0, 1]))
    torch.testing.assert_close(one[0], conv.bias + x[1] @ conv.weight[0])  # a single edge gets weight 1
    assert not torch.allclose(both[0], one[0])
    torch.testing.assert_close(one[1:], conv.bias.expand(2, 3))  # nodes without incoming edges: the bias


# --- SAGPool ------------------------------------------------------------------------------


@pytest.mark.parametrize("ratio", [0.2, 0.5, 0.8, 1.0])
def test_sagpool_keeps_top_ceil_ratio_per_graph(ratio):
    torch.manual_seed(1)
    b = make_batch(num_sequences=5, max_agents=7)
    pool = SAGPool(F_IN, ratio)
    out = pool(b.x, b.edge_index, b.batch, b.num_graphs)
    assert out.scores.shape == (b.num_nodes,)
    sizes = torch.bincount(b.batch, minlength=b.num_graphs)
    kept = torch.bincount(out.batch, minlength=b.num_graphs)
    assert kept.tolist() == [math.ceil(ratio * int(n)) for n in sizes]
    torch.testing.assert_close(out.batch, b.batch[out.perm])
    torch.testing.assert_close(out.x, b.x[out.perm] * out.scores[out.perm].unsqueeze(-1))
    is_kept = torch.zeros(b.num_nodes, dtype=torch.bool)
    is_kept[out.perm] = True
    for g in range(b.num_graphs):
        in_g = b.batch == g
        dropped = out.scores[in_g & ~is_kept]
        if dropped.numel():
            assert out.scores[in_g & is_kept].min() >= dropped.max()


def test_topk_ignores_float_noise_in_ratio():
    score = torch.arange(10.0)
    perm = topk_per_graph(score, torch.zeros(10, dtype=torch.long), 1, 0.3)  # 0.3 * 10 = 3.0000000000000004
    assert perm.tolist() == [9, 8, 7]


def test_sagpool_is_registered_and_trained():
    enc = SceneGraphEncoder(F_IN)
    assert any(k.startswith("pool.score.") for k in enc.state_dict())
    enc(make_batch()).context.sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in enc.pool.parameters())


# --- Temporal attention -------------------------------------------------------------------


@pytest.mark.parametrize("layer", [LSTMAttention, LSTMMean, LSTMLast])
def test_temporal_weights_are_a_distribution(layer):
    torch.manual_seed(2)
    temporal = layer(16, 20)
    x = torch.randn(7, 5, 16)
    out = temporal(x)
    assert out.context.shape == (7, 20) and out.weights.shape == (7, 5)
    assert out.state[0].shape == (1, 7, 20) and out.state[1].shape == (1, 7, 20)
    assert (out.weights >= 0).all()
    torch.testing.assert_close(out.weights.sum(1), torch.ones(7))
    outputs, _ = temporal.lstm(x)
    torch.testing.assert_close(out.context, (out.weights.unsqueeze(-1) * outputs).sum(1))


def test_fixed_temporal_weights():
    x = torch.randn(3, 4, 8)
    assert torch.allclose(LSTMMean(8, 5)(x).weights, torch.full((3, 4), 0.25))
    assert LSTMLast(8, 5)(x).weights.tolist() == [[0.0, 0.0, 0.0, 1.0]] * 3


def test_attention_uses_final_hidden_state():
    """e_t = v^T tanh(W_o o_t + W_h h_T). Two sequences that differ only in their last frame share
    the LSTM outputs o_1..o_{T-1}, so their relative attention over those frames,
    log a_t - log a_1 = e_t - e_1, can differ only through the final hidden state h_T."""
    torch.manual_seed(3)
    temporal = LSTMAttention(8, 20)
    x = torch.randn(4, 5, 8)
    y = x.clone()
    y[:, -1] = torch.randn(4, 8)
    with torch.no_grad():
        a, b = temporal(x), temporal(y)
        outputs_x, outputs_y = temporal.lstm(x)[0], temporal.lstm(y)[0]
    torch.testing.assert_close(outputs_x[:, :-1], outputs_y[:, :-1])  # the shared o_1..o_{T-1}
    assert not torch.allclose(a.state[0], b.state[0])  # different h_T
    relative_a = a.weights[:, 1:-1].log() - a.weights[:, :1].log()
    relative_b = b.weights[:, 1:-1].log() - b.weights[:, :1].log()
    # h_T shifts every e_t alike, so e_t - e_1 moves only through tanh's curvature: by about
    # 3e-4 here, against float rounding (below 1e-6) when h_T is left out
    assert ((relative_a - relative_b).abs().amax(dim=1) > 1e-5).all()  # in every sequence
    # and the weights are the equation's, with h_T the LSTM's final hidden state
    h_t = a.state[0][-1]
    energy = torch.tanh(outputs_x @ temporal.w_o.weight.T + (h_t @ temporal.w_h.weight.T + temporal.w_h.bias)[:, None])
    expected = torch.softmax((energy @ temporal.v.weight.T).squeeze(-1), dim=1)
    torch.testing.assert_close(a.weights, expected)


# --- Encoder ------------------------------------------------------------------------------


def _encode_one_by_one(enc, b):
    parts = split_sequences(b)
    outs = [enc(part) for part in parts]
    offsets = torch.cumsum(torch.tensor([0] + [p.num_nodes for p in parts[:-1]]), 0)
    return dict(
        context=torch.cat([o.context for o in outs]),
        h=torch.cat([o.state[0] for o in outs], dim=1),
        c=torch.cat([o.state[1] for o in outs], dim=1),
        temporal_weights=torch.cat([o.temporal_weights for o in outs]),
        node_scores=torch.cat([o.node_scores for o in outs]),
        kept=torch.cat([o.kept + off for o, off in zip(outs, offsets)]),
        frame_embeddings=torch.cat([o.frame_embeddings for o in outs]),
    )


@pytest.mark.parametrize("conv", CONVS)
def test_batched_encoder_equals_one_sequence_at_a_time(conv):
    torch.manual_seed(4)
    b = make_batch(num_sequences=6, seq_len=5)
    enc = SceneGraphEncoder(F_IN, conv=conv).eval()
    with torch.no_grad():
        out = enc(b)
        ref = _encode_one_by_one(enc, b)
    assert out.context.shape == (6, 20) and out.frame_embeddings.shape == (6, 5, 64)
    for name, value in dict(
        context=out.context,
        h=out.state[0],
        c=out.state[1],
        temporal_weights=out.temporal_weights,
        node_scores=out.node_scores,
        frame_embeddings=out.frame_embeddings,
    ).items():
        torch.testing.assert_close(value, ref[name], atol=1e-5, rtol=1e-5, msg=name)
    assert torch.equal(out.kept, ref["kept"])


def test_split_sequences_round_trip():
    b = make_batch(num_sequences=4, extra_relation=True)
    parts = split_sequences(b)
    assert len(parts) == 4
    for s, part in enumerate(parts):
        part.validate()
        assert part.num_sequences == 1 and part.y.tolist() == [b.y[s].item()]
    assert sum(p.num_nodes for p in parts) == b.num_nodes
    assert sum(p.edge_type.numel() for p in parts) == b.edge_type.numel()
    torch.testing.assert_close(torch.cat([p.x for p in parts]), b.x)


def test_ego_only_graphs():
    enc = SceneGraphEncoder(F_IN)
    only_ego = make_batch(num_sequences=2, seq_len=3, agents=0)
    assert only_ego.edge_index.shape == (2, 0)
    out = enc(only_ego)
    assert out.context.shape == (2, 20) and out.node_scores.shape == (6,) and out.kept.numel() == 6
    out.context.sum().backward()
    mixed = make_batch(num_sequences=3, max_agents=2, seed=5)
    assert (torch.bincount(mixed.batch) == 1).any()
    assert torch.isfinite(enc.eval()(mixed).context).all()


def _without_relation(b, relation):
    keep = b.edge_type != relation
    return SequenceBatch(
        x=b.x,
        edge_index=b.edge_index[:, keep],
        edge_type=b.edge_type[keep],
        batch=b.batch,
        is_ego=b.is_ego,
        proximity=b.proximity,
        num_sequences=b.num_sequences,
        seq_len=b.seq_len,
        y=b.y,
        index=b.index,
    )


def test_extra_relations():
    """A fourth relation (agent -> next agent, type 3) acts through its own weights W_4 in every
    MR-GIN layer: the encoder sees its edges, and with W_4 zeroed it sees them as absent.
    (No pooling: SAGPool's score GNN sees every edge whatever its type.)"""
    torch.manual_seed(10)
    b = make_batch(extra_relation=True)
    without = _without_relation(b, 3)
    assert without.edge_type.numel() < b.edge_type.numel()
    enc = SceneGraphEncoder(F_IN, num_relations=4, pooling="none").eval()
    with torch.no_grad():
        out = enc(b).context
        assert torch.isfinite(out).all()
        assert not torch.allclose(out, enc(without).context)
        for conv in enc.convs:
            conv.lin.weight.view(5, conv.out_channels, conv.in_channels)[4].zero_()  # W_4
        torch.testing.assert_close(enc(b).context, enc(without).context)


def test_state_dict_round_trip():
    torch.manual_seed(6)
    b = make_batch(num_sequences=4)
    enc = SceneGraphEncoder(F_IN, dropout=0.1)
    enc(b).context.sum().backward()  # one step of training so BN stats and eps move off defaults
    with torch.no_grad():
        for p in enc.parameters():
            p.add_(0.01 * torch.randn_like(p))
    enc.eval()
    buffer = io.BytesIO()
    torch.save(enc.state_dict(), buffer)
    buffer.seek(0)
    torch.manual_seed(7)
    loaded = SceneGraphEncoder(F_IN, dropout=0.1)
    loaded.load_state_dict(torch.load(buffer))
    loaded.eval()
    with torch.no_grad():
        a, c = enc(b), loaded(b)
    assert torch.equal(a.context, c.context)
    assert torch.equal(a.node_scores, c.node_scores)
    assert torch.equal(a.kept, c.kept)
    assert torch.equal(a.temporal_weights, c.temporal_weights)


#: the layer each option of SceneGraphEncoder names
LAYERS = {
    "mrgin": MultiRelationalGINConv,
    "rgcn": RGCN,
    "rgat": RGAT,
    "sag": SAGPool,
    "none": NoPool,
    "lstm_attn": LSTMAttention,
    "mean": LSTMMean,
    "last": LSTMLast,
}


@pytest.mark.parametrize("temporal", TEMPORALS)
@pytest.mark.parametrize("pooling", POOLINGS)
@pytest.mark.parametrize("conv", CONVS)
def test_all_options_forward_backward(conv, pooling, temporal):
    """Each option builds the layer it names, and backward gives the loss's true gradient, in
    every parameter: along a random direction it matches central finite differences (float64,
    the same dropout masks at every evaluation)."""
    torch.manual_seed(8)
    enc = SceneGraphEncoder(F_IN, conv=conv, pooling=pooling, temporal=temporal, dropout=0.2).double()
    head = ProjectionHead().double()
    assert {type(c) for c in enc.convs} == {LAYERS[conv]} and type(enc.pool) is LAYERS[pooling]
    assert type(enc.temporal) is LAYERS[temporal]
    named = list(enc.named_parameters()) + list(head.named_parameters())
    with torch.no_grad():  # off the zero biases, whose ReLU kinks (ego-only graphs) finite differences straddle
        for _, p in named:
            p.add_(0.01 * torch.randn_like(p))
    batches = [make_batch(seed=seed) for seed in (1, 2)]
    batches = [b.replace(x=b.x.double()) for b in batches]

    def loss():
        torch.manual_seed(9)
        return info_nce(*(head(enc(b).context) for b in batches))

    loss().backward()
    for name, p in named:  # every parameter takes part
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name
    direction = [torch.randn_like(p) for _, p in named]
    slope = sum(float((p.grad * d).sum()) for (_, p), d in zip(named, direction))

    def moved(step):
        with torch.no_grad():
            for (_, p), d in zip(named, direction):
                p.add_(step * d)
            return float(loss())

    eps = 1e-8  # small: a step that crosses a ReLU kink would skew the difference
    up, down = moved(eps), moved(-2 * eps)
    assert (up - down) / (2 * eps) == pytest.approx(slope, rel=1e-5, abs=1e-6)


def test_unknown_options_raise():
    for kwargs in (dict(conv="gcn"), dict(pooling="topk"), dict(temporal="gru")):
        with pytest.raises(ValueError):
            SceneGraphEncoder(F_IN, **kwargs)


# --- Heads --------------------------------------------------------------------------------


def test_projection_head_shape():
    assert ProjectionHead(20, 64, 32)(torch.randn(5, 20)).shape == (5, 32)


def test_action_decoder_starts_from_encoder_state():
    torch.manual_seed(9)
    enc, dec = SceneGraphEncoder(F_IN).eval(), ActionDecoder(20, 7)
    out = enc(make_batch(num_sequences=3))
    logits = dec(out.context, out.state)
    assert logits.shape == (3, 7)
    zero_state = (torch.zeros_like(out.state[0]), torch.zeros_like(out.state[1]))
    assert not torch.allclose(logits, dec(out.context, zero_state))


# --- reset_parameters ---------------------------------------------------------------------

#: Every model of sglib.models, built under ``torch.manual_seed(0)`` by each entry.
BUILDS = {
    "encoder": lambda: SceneGraphEncoder(F_IN),
    "encoder-rgcn": lambda: SceneGraphEncoder(F_IN, conv="rgcn"),
    "encoder-rgat": lambda: SceneGraphEncoder(F_IN, conv="rgat"),
    "encoder-nopool-mean": lambda: SceneGraphEncoder(F_IN, pooling="none", temporal="mean"),
    "encoder-last-4rel-3layers": lambda: SceneGraphEncoder(F_IN, num_relations=4, num_layers=3, temporal="last"),
    "projection": lambda: ProjectionHead(),
    "decoder": lambda: ActionDecoder(20, 7),
}

#: sha256 (first 16 hex digits) of each BUILDS state_dict, taken before reset_parameters existed:
#: construction draws the same numbers in the same order, so committed trained results stay
#: reproducible byte for byte. ``encoder-rgat``: taken when RGAT became sglib's own layer (same
#: draws as PyG's RGATConv, new parameter names).
CONSTRUCTION_DIGESTS = {
    "encoder": "2da397dbe7365f2b",
    "encoder-rgcn": "cccf02e6947e8d3b",
    "encoder-rgat": "491a52cf84ec91c5",
    "encoder-nopool-mean": "1876d6462ca4b25f",
    "encoder-last-4rel-3layers": "348b2cc032654c77",
    "projection": "b76b472b1db18f52",
    "decoder": "e022436a370e7d40",
    "pipeline": "e509b1659642d59c",  # encoder, projection and decoder drawn from one seed
}

#: Layers whose construction draws each parameter once, so a seeded reset repeats it exactly
#: (SAGPool's GraphConv draws twice at construction: PyG's Linear init, then GraphConv's reset).
ONE_DRAW_BUILDS = {
    "mrgin": lambda: MultiRelationalGINConv(F_IN, 8, num_relations=3),
    "mrgin-fixed-eps": lambda: MultiRelationalGINConv(F_IN, 8, num_relations=3, eps=0.25, train_eps=False),
    "rgcn": lambda: RGCN(F_IN, 8, 3),
    "rgat": lambda: RGAT(F_IN, 8, 3),
    "lstm_attn": lambda: LSTMAttention(8, 20),
    "mean": lambda: LSTMMean(8, 20),
    "last": lambda: LSTMLast(8, 20),
    "encoder-nopool": lambda: SceneGraphEncoder(F_IN, pooling="none"),
    "encoder-nopool-rgat-last": lambda: SceneGraphEncoder(F_IN, conv="rgat", pooling="none", temporal="last"),
    "projection": lambda: ProjectionHead(),
    "decoder": lambda: ActionDecoder(20, 7),
}


def _state(module, skip=()):
    return {k: v.detach().clone() for k, v in module.state_dict().items() if not k.endswith(skip)}


def _digest(module) -> str:
    h = hashlib.sha256()
    for name, t in _state(module).items():
        h.update(f"{name}:{t.dtype}:{tuple(t.shape)};".encode())
        h.update(t.contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def _move_off(module, seed=11):
    """What training does to the state: every parameter and every buffer (BN statistics) moves."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for t in list(module.parameters()) + list(module.buffers()):
            if t.is_floating_point():
                t.add_(0.5 + torch.rand(t.shape, generator=gen))
            else:
                t.add_(3)  # num_batches_tracked


@pytest.mark.parametrize("name", list(CONSTRUCTION_DIGESTS))
def test_construction_draws_are_unchanged(name):
    torch.manual_seed(0)
    if name == "pipeline":
        model = torch.nn.ModuleList([SceneGraphEncoder(F_IN), ProjectionHead(), ActionDecoder(20, 7)])
    else:
        model = BUILDS[name]()
    assert _digest(model) == CONSTRUCTION_DIGESTS[name]


@pytest.mark.parametrize("name", list(ONE_DRAW_BUILDS))
def test_seeded_reset_repeats_construction(name):
    torch.manual_seed(0)
    layer = ONE_DRAW_BUILDS[name]()
    built = _state(layer)
    _move_off(layer)
    torch.manual_seed(0)
    layer.reset_parameters()
    after = _state(layer)
    assert after.keys() == built.keys()
    for key in built:
        assert torch.equal(after[key], built[key]), key


@pytest.mark.parametrize("name", list(BUILDS))
def test_reset_parameters_redraws_reproducibly(name):
    torch.manual_seed(0)
    model = BUILDS[name]()
    built = _state(model, skip=())
    _move_off(model)
    moved = _state(model, skip=())
    torch.manual_seed(1)
    model.reset_parameters()
    first = _state(model, skip=())
    for key in first:  # every entry leaves its trained value
        assert not torch.equal(first[key], moved[key]), key
    drawn = [k for k, v in first.items() if v.numel() > 1 and v.unique().numel() > 1]  # not a constant fill
    assert any(k.endswith("weight") for k in drawn)
    assert all(not torch.equal(first[k], built[k]) for k in drawn)  # seed 1 draws other values than seed 0
    _move_off(model, seed=12)
    torch.manual_seed(1)
    model.reset_parameters()
    second = _state(model, skip=())
    for key in first:  # the same seed, the same values
        assert torch.equal(second[key], first[key]), key


def test_reset_parameters_restores_batch_norm_statistics():
    torch.manual_seed(13)
    enc, head = SceneGraphEncoder(F_IN).train(), ProjectionHead().train()
    head(enc(make_batch()).context)  # a training-mode forward moves every BN's running statistics
    norms = [m for m in list(enc.modules()) + list(head.modules()) if isinstance(m, torch.nn.BatchNorm1d)]
    assert len(norms) == 3 and all(int(m.num_batches_tracked) == 1 for m in norms)
    assert all(not torch.equal(m.running_mean, torch.zeros_like(m.running_mean)) for m in norms)
    enc.reset_parameters()
    head.reset_parameters()
    for m in norms:
        assert int(m.num_batches_tracked) == 0
        assert torch.equal(m.running_mean, torch.zeros_like(m.running_mean))
        assert torch.equal(m.running_var, torch.ones_like(m.running_var))
        assert torch.equal(m.weight, torch.ones_like(m.weight)) and torch.equal(m.bias, torch.zeros_like(m.bias))
    assert all(conv.eps.item() == 0.0 for conv in enc.convs)
