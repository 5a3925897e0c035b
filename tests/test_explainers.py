"""The node explainers of sglib.analysis.explainers on models whose true answer is known,
and on a real (untrained) encoder for the batching invariants."""

from __future__ import annotations

import time
from dataclasses import asdict
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from torch import nn

from sglib.analysis import explainers, groundtruth, occlusion
from sglib.core.config import ModelConfig
from sglib.data.batch import SequenceBatch
from sglib.learn.modules import ActionPrediction
from sglib.models.encoder import split_sequences
from star_batches import star_batch

FEATURES = 6
CAUSE = 0  # feature column that marks a cause node
EGO = FEATURES - 1


def scenes(seed: int, windows: int = 30, seq_len: int = 3) -> tuple[SequenceBatch, torch.Tensor]:
    """Windows whose frames hold an ego and 1-4 agents with random features; agents with
    feature CAUSE set are the causes (each window has at least one). Returns the batch and
    the (N,) cause flags."""
    rng = np.random.default_rng(seed)
    xs, graph, ego, prox, edges, types, cause = [], [], [], [], [], [], []
    for s in range(windows):
        must = (int(rng.integers(seq_len)), 1)  # frame and agent slot of a guaranteed cause
        for t in range(seq_len):
            g, base = s * seq_len + t, len(graph)
            xs.append(np.eye(FEATURES)[EGO]), graph.append(g), ego.append(True), prox.append(-1), cause.append(False)
            for i in range(1, int(rng.integers(1, 5)) + 1):
                feature = rng.integers(0, 2, FEATURES - 1).astype(float)
                feature[CAUSE] = 1.0 if (t, i) == must else float(rng.random() < 0.2)
                p = int(rng.integers(3))
                xs.append(np.append(feature, 0.0)), graph.append(g), ego.append(False), prox.append(p)
                cause.append(bool(feature[CAUSE]))
                edges += [(base, base + i), (base + i, base)]
                types += [p, p]
    batch = star_batch(xs, graph, ego, prox, edges, types, windows, seq_len)
    batch.validate()
    return batch, torch.tensor(cause)


class FeatureModel(nn.Module):
    """Class 1 logit = sum over the window of the CAUSE feature - 0.2 x every other agent
    feature, class 0 logit = 0; its attention marks the cause nodes (``node_scores``) with
    uniform temporal weights. The prediction is class 1 for every window of :func:`scenes`
    only when its causes outweigh the rest, so the test keeps windows with margin."""

    def __init__(self):
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, batch: SequenceBatch):
        agent = (~batch.is_ego).float()
        node = self.scale * (batch.x[:, CAUSE] - 0.2 * batch.x[:, 1:EGO].sum(1)) * agent
        logit = torch.zeros(batch.num_sequences, dtype=node.dtype).index_add(0, batch.batch // batch.seq_len, node)
        weights = torch.full((batch.num_sequences, batch.seq_len), 1.0 / batch.seq_len)
        out = SimpleNamespace(node_scores=batch.x[:, CAUSE].clone(), temporal_weights=weights)
        return torch.stack([torch.zeros_like(logit), logit], 1), out


def feature_scenes(seed: int, windows: int = 30):
    """:func:`scenes` restricted to the windows FeatureModel predicts as class 1."""
    batch, cause = scenes(seed, windows * 8)
    logits, _ = FeatureModel()(batch)
    keep = (logits[:, 1] > 0.5).nonzero().view(-1)[:windows]
    assert len(keep) == windows
    parts = split_sequences(batch)
    nodes = batch.batch // batch.seq_len
    chosen = [parts[int(s)] for s in keep]
    flags = torch.cat([cause[nodes == s] for s in keep])
    return concat(chosen), flags


def concat(parts: list[SequenceBatch]) -> SequenceBatch:
    """One batch of several one-window batches."""
    offsets = np.cumsum([0] + [p.num_nodes for p in parts])
    t = parts[0].seq_len
    return SequenceBatch(
        x=torch.cat([p.x for p in parts]),
        edge_index=torch.cat([p.edge_index + o for p, o in zip(parts, offsets)], 1),
        edge_type=torch.cat([p.edge_type for p in parts]),
        batch=torch.cat([p.batch + s * t for s, p in enumerate(parts)]),
        is_ego=torch.cat([p.is_ego for p in parts]),
        proximity=torch.cat([p.proximity for p in parts]),
        num_sequences=len(parts),
        seq_len=t,
        y=torch.cat([p.y for p in parts]),
    )


def mean_auroc(batch: SequenceBatch, score: torch.Tensor, cause: torch.Tensor) -> float:
    agents = ~batch.is_ego
    window = (batch.batch // batch.seq_len)[agents].numpy()
    per_window = groundtruth.window_auroc(score[agents].numpy(), cause[agents].numpy(), window, batch.num_sequences)
    return float(np.nanmean(per_window))


def real_model(in_channels: int, seed: int = 0) -> ActionPrediction:
    torch.manual_seed(seed)
    return ActionPrediction(
        in_channels=in_channels,
        num_relations=3,
        num_classes=7,
        model=asdict(ModelConfig()),
        mode="baseline_no_aug",
        lr=1e-3,
        weight_decay=0.0,
    ).eval()


# -- correct explainers find the cause ---------------------------------------------------------

#: GNNExplainer with its loss reduced to the prediction term: the size and entropy penalties
#: pull every mask down alike, and Adam's per-entry step makes a weak prediction gradient
#: (confident windows) no match for them, so with defaults causes lead only on average
PURE = {"node_feat_size": 0.0, "node_feat_ent": 0.0}


@pytest.mark.parametrize(
    "method, options",
    [
        ("sagpool", {}),
        ("sagpool_frame", {}),
        ("integrated_gradients", {"n_steps": 8}),
        ("integrated_gradients", {"n_steps": 8, "absolute": True}),
        ("gnnexplainer", {"epochs": 30, **PURE}),
        ("gnnexplainer", {"epochs": 30, "mask_type": "attributes", **PURE}),
    ],
)
def test_a_correct_explainer_ranks_the_causes_first(method, options):
    batch, cause = feature_scenes(0)
    assert bool((FeatureModel()(batch)[0].argmax(1) == 1).all())
    score = explainers.explain(method, FeatureModel(), batch, **options)
    assert bool(score[batch.is_ego].isnan().all()) and bool(score[~batch.is_ego].isfinite().all())
    assert mean_auroc(batch, score, cause) == pytest.approx(1.0)


def test_gnnexplainer_with_its_default_penalties_still_favours_the_causes():
    batch, cause = feature_scenes(0)
    for mask_type in ("object", "attributes"):
        score = explainers.gnnexplainer_scores(FeatureModel(), batch, epochs=50, mask_type=mask_type)
        assert mean_auroc(batch, score, cause) > 0.75, mask_type


def test_random_scores_are_seeded_and_at_chance():
    batch, cause = scenes(1, windows=600)
    score = explainers.explain("random", None, batch, seed=3)
    assert torch.equal(score.nan_to_num(-1), explainers.random_scores(batch, 3).nan_to_num(-1))
    assert not torch.equal(score.nan_to_num(-1), explainers.random_scores(batch, 4).nan_to_num(-1))
    assert mean_auroc(batch, score, cause) == pytest.approx(0.5, abs=0.04)


def test_nearest_uses_rid_when_given_else_the_proximity_class():
    batch, _ = scenes(2)
    agents = ~batch.is_ego
    assert torch.equal(explainers.nearest_scores(batch)[agents], batch.proximity[agents].float())
    rid = torch.rand(batch.num_nodes)
    assert torch.equal(explainers.explain("nearest", None, batch, rid=rid)[agents], rid[agents])


def test_sagpool_weighs_each_frame_by_its_temporal_attention():
    batch, _ = scenes(3, windows=4)

    class Weighted(FeatureModel):
        def forward(self, b):
            logits, out = super().forward(b)
            out.node_scores = torch.linspace(-1, 1, b.num_nodes)
            out.temporal_weights = torch.softmax(
                torch.arange(b.num_graphs, dtype=torch.float).view(b.num_sequences, -1), 1
            )
            return logits, out

    _, out = Weighted()(batch)
    pooled = explainers.sagpool_scores(Weighted(), batch)
    frame = explainers.sagpool_scores(Weighted(), batch, per_frame=True)
    agents = ~batch.is_ego
    weight = out.temporal_weights.reshape(-1)[batch.batch]
    assert torch.allclose(pooled[agents], (out.node_scores * weight)[agents])
    assert torch.allclose(frame[agents], out.node_scores[agents])


# -- batching on the real encoder ------------------------------------------------------------


def test_sequence_model_reproduces_the_encoder_and_batched_ig_equals_one_window_at_a_time():
    batch, _ = scenes(4, windows=5)
    model = real_model(FEATURES)
    wrapper = explainers.SequenceModel(model, batch)
    assert torch.equal(wrapper(batch.x, batch.edge_index), model(batch)[0])
    batched = explainers.integrated_gradients_scores(model, batch, n_steps=16)
    alone = torch.cat(
        [explainers.integrated_gradients_scores(model, part, n_steps=16) for part in split_sequences(batch)]
    )
    agents = ~batch.is_ego
    assert torch.allclose(batched[agents], alone[agents], rtol=1e-3, atol=1e-6 * float(batched[agents].abs().max()))
    assert all(p.requires_grad for p in model.parameters())  # parameters unfrozen afterwards


def test_gnnexplainer_is_seeded_and_covers_every_agent():
    batch, _ = scenes(5, windows=6)
    model = real_model(FEATURES)
    a = explainers.gnnexplainer_scores(model, batch, epochs=5, seed=1)
    b = explainers.gnnexplainer_scores(model, batch, epochs=5, seed=1)
    assert torch.equal(a.nan_to_num(-1), b.nan_to_num(-1))
    agents = ~batch.is_ego
    assert bool(a[agents].isfinite().all()) and bool(((a[agents] >= 0) & (a[agents] <= 1)).all())
    with pytest.raises(ValueError):
        explainers.gnnexplainer_scores(model, batch, mask_type="common_attributes")


# -- over a dataset ------------------------------------------------------------------------------


@pytest.fixture()
def dataset(fixture_workspace):
    return fixture_workspace(data={"stride": 1})[1]  # 10 windows: every other one makes 2 chunks of 3


def by_chunk(method, model, dataset, indices, chunk, **options) -> np.ndarray:
    """The agent-node scores of ``explain`` on each chunk's batch alone (seeded by chunk number)."""
    parts = []
    for number, start in enumerate(range(0, len(indices), chunk)):
        batch = dataset.collate(indices[start : start + chunk])
        parts.append(explainers.explain(method, model, batch, seed=number, **options)[~batch.is_ego].numpy())
    return np.concatenate(parts)


def test_explain_windows_lines_up_with_the_node_keys(dataset):
    indices = np.arange(len(dataset))[::2]
    model = real_model(dataset.num_features)
    keys = groundtruth.node_keys(dataset, indices)
    batch = dataset.collate(indices)
    _, probs = explainers.pred_and_probs(model, batch)
    for method in ("sagpool", "nearest", "random", "integrated_gradients"):
        options = {"n_steps": 4} if method == "integrated_gradients" else {}
        began = time.perf_counter()
        result = explainers.explain_windows(method, model, dataset, indices, chunk=3, **options)
        elapsed = time.perf_counter() - began
        assert len(result.score) == int((~batch.is_ego).sum()) == len(keys["box_id"])
        assert np.array_equal(result.window, keys["window"]) and np.array_equal(result.frame, keys["frame"])
        assert np.array_equal(result.box_row, keys["box_row"]) and np.array_equal(result.index, indices)
        # each node's score is its own: the score explain() gives it on its chunk alone, in key order
        alone = by_chunk(method, None if method in explainers.MODEL_FREE else model, dataset, indices, 3, **options)
        np.testing.assert_allclose(result.score, alone, rtol=1e-5, atol=1e-7, err_msg=method)
        if method in explainers.MODEL_FREE:
            assert (result.pred == -1).all() and result.probs.shape == (len(indices), 0)
        else:  # the predictions of every window, in window order
            np.testing.assert_allclose(result.probs, probs.numpy(), rtol=1e-5, atol=1e-7)
            assert np.array_equal(result.pred, probs.argmax(1).numpy())
        assert 0 < result.seconds <= elapsed  # the explainer calls were timed, within the call's wall time
    whole = explainers.explain_windows("sagpool", model, dataset, indices, threads=2)
    assert torch.get_num_threads() == 1  # restored
    chunked = explainers.explain_windows("sagpool", model, dataset, indices, chunk=3)
    assert np.allclose(whole.score, chunked.score, atol=1e-6) and np.array_equal(whole.pred, chunked.pred)
    rid = np.linspace(0, 1, len(dataset.ann.boxes))
    nearest = explainers.explain_windows("nearest", None, dataset, indices, box_rid=rid)
    assert np.allclose(nearest.score, rid[keys["box_row"]]) and (nearest.pred == -1).all()
    with pytest.raises(ValueError):
        explainers.explain_windows("gradcam", model, dataset, indices)


def test_top_agents_per_window_and_subset_predictions():
    batch, cause = feature_scenes(6, windows=10)
    score = cause.float() + 0.01 * torch.arange(batch.num_nodes)
    chosen = occlusion.top_agents(batch, explainers._agents_only(batch, score), 2, per_window=True)
    window, agent = batch.batch // batch.seq_len, ~batch.is_ego
    top = torch.zeros_like(chosen)  # each window's two highest-scored agents, one window at a time
    for s in range(10):
        nodes = (agent & (window == s)).nonzero().view(-1)
        top[nodes[score[nodes].argsort(descending=True)[:2]]] = True
    assert torch.equal(chosen, top)
    # FeatureModel by hand: P(class 1) = sigmoid(sum over the window's kept agents of x_cause - 0.2 x other features)
    node = batch.x[:, CAUSE].double() - 0.2 * batch.x[:, 1:EGO].double().sum(1)

    def probs(kept):
        p1 = torch.sigmoid(torch.zeros(10, dtype=torch.float64).index_add(0, window, node * kept))
        return torch.stack([1 - p1, p1], 1).numpy()

    expected = {"full": probs(agent), "complement": probs(agent & ~chosen), "explanation": probs(chosen)}
    for how in ("remove", "mask"):
        out = explainers.subset_predictions(FeatureModel(), batch, score, 2, how=how)
        assert set(out) == {*expected, "size"}
        for name, value in expected.items():
            np.testing.assert_allclose(out[name], value, rtol=0, atol=1e-6, err_msg=f"{how}: {name}")
        assert np.array_equal(out["size"], torch.bincount(window[agent], minlength=10).clamp(max=2).numpy())
    assert (
        expected["complement"][:, 1] < expected["full"][:, 1]
    ).all()  # the top agents are causes: removing them counts
