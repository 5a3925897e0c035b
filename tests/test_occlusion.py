"""Fidelity and contrastivity (sglib.analysis.occlusion): occlusion on collated batches, salient vs
random with a model whose output depends on one agent class, hand-computed
contrastivity, and the cached report of a real run on the road_mini fixture."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sglib.runs.execution import experiments
from sglib.runs.reports import explanation_report
from sglib.report import explanation_tables
from sglib.runs.store.results import ResultsStore
from sglib.analysis import occlusion
from sglib.data.batch import SequenceBatch
from star_batches import star_batch

NUM_AGENTS = 10  # agent columns of the node features (ROAD's reduced agent classes)
CAR = 1


def make_batch(agent_classes: list[list[list[int]]], proximity_seed: int = 0) -> SequenceBatch:
    """A collated batch: ``agent_classes[s][t]`` lists the agent classes of frame t of
    sequence s; each frame is an ego plus those agents, ego<->agent edges typed by proximity."""
    rng = np.random.default_rng(proximity_seed)
    xs, graph, ego, prox, edges, types = [], [], [], [], [], []
    seq_len = len(agent_classes[0])
    for s, frames in enumerate(agent_classes):
        for t, classes in enumerate(frames):
            g, base = s * seq_len + t, len(graph)
            xs.append(np.eye(1, NUM_AGENTS + 3, NUM_AGENTS + 2)[0])  # ego flag last
            graph.append(g), ego.append(True), prox.append(-1)
            for i, c in enumerate(classes, start=1):
                p = int(rng.integers(3))
                xs.append(np.eye(1, NUM_AGENTS + 3, c)[0])
                graph.append(g), ego.append(False), prox.append(p)
                edges += [(base, base + i), (base + i, base)]
                types += [p, p]
    return star_batch(xs, graph, ego, prox, edges, types, len(agent_classes), seq_len)


def random_scenes(seed: int, sequences: int = 40, seq_len: int = 4) -> SequenceBatch:
    """Every frame has 1-3 cars and 0-3 agents of other classes."""
    rng = np.random.default_rng(seed)
    scenes = []
    for _ in range(sequences):
        frames = []
        for _ in range(seq_len):
            others = rng.choice([0, 2, 5, 8], size=rng.integers(0, 4)).tolist()
            frames.append(rng.permutation([CAR] * int(rng.integers(1, 4)) + others).tolist())
        scenes.append(frames)
    return make_batch(scenes, seed)


class CarModel(torch.nn.Module):
    """Class 1 logit = 0.3 x the sequence's car count; class 0 logit = 0. Its attention marks
    cars (``faithful``) or every other agent (not faithful): scores, kept nodes, and temporal
    weights proportional to the marked agents per frame."""

    def __init__(self, faithful: bool = True):
        super().__init__()
        self.faithful = faithful

    def forward(self, batch: SequenceBatch):
        agent = ~batch.is_ego
        car = agent & (batch.x[:, CAR] > 0)
        marked = car if self.faithful else agent & ~car
        seq = batch.batch // batch.seq_len
        cars = torch.bincount(seq[car], minlength=batch.num_sequences).float()
        logits = torch.stack([torch.zeros_like(cars), 0.3 * cars], 1)
        per_frame = (
            torch.bincount(batch.batch[marked], minlength=batch.num_graphs).float().view(batch.num_sequences, -1)
        )
        weights = (per_frame + 1e-3) / (per_frame + 1e-3).sum(1, keepdim=True)
        out = SimpleNamespace(node_scores=marked.float(), kept=marked.nonzero().view(-1), temporal_weights=weights)
        return logits, out


def _edge_set(batch: SequenceBatch, ids: torch.Tensor) -> set:
    src, dst = ids[batch.edge_index]
    return set(zip(src.tolist(), dst.tolist(), batch.edge_type.tolist()))


@pytest.fixture()
def workspace(fixture_workspace):
    return fixture_workspace(downstream={"epochs": 1, "baseline_epochs": 1})


def test_occlusion_removes_exactly_the_chosen_nodes_and_their_edges(workspace):
    _, ds = workspace
    for batch in (ds.collate(list(range(len(ds)))), random_scenes(3)):
        drop = occlusion.top_agents(batch, torch.rand(batch.num_nodes, generator=torch.Generator().manual_seed(0)), 1)
        assert drop.any() and not (drop & batch.is_ego).any()
        occluded = occlusion.occlude(batch, drop)
        occluded.validate()
        kept = (~drop).nonzero().view(-1)
        assert occluded.num_nodes == batch.num_nodes - int(drop.sum())
        assert torch.equal(occluded.x, batch.x[kept]) and torch.equal(occluded.batch, batch.batch[kept])
        expected = {e for e in _edge_set(batch, torch.arange(batch.num_nodes)) if not (drop[e[0]] or drop[e[1]])}
        assert _edge_set(occluded, kept) == expected and len(expected) == occluded.edge_index.shape[1]
    with pytest.raises(ValueError, match="ego"):
        occlusion.occlude(batch, batch.is_ego.clone())


def test_top_agents_take_the_highest_scores_of_each_frame_and_never_the_ego():
    batch = make_batch([[[0, 1, 2], [3]]])  # nodes: 0 ego, 1-3 agents | 4 ego, 5 agent
    scores = torch.tensor([9.0, 0.1, 0.7, 0.5, 9.0, 0.2])
    assert occlusion.top_agents(batch, scores, 1).nonzero().view(-1).tolist() == [2, 5]
    assert occlusion.top_agents(batch, scores, 2).nonzero().view(-1).tolist() == [2, 3, 5]
    assert occlusion.top_agents(batch, scores, 5).nonzero().view(-1).tolist() == [1, 2, 3, 5]  # all agents, no ego


def test_random_agents_are_k_per_frame_nested_and_uniform():
    batch = random_scenes(1)
    agents = torch.bincount(batch.batch[~batch.is_ego], minlength=batch.num_graphs)
    generator = torch.Generator().manual_seed(0)
    hits = torch.zeros(batch.num_nodes)
    for _ in range(400):
        key = torch.rand(batch.num_nodes, generator=generator)
        one, two = occlusion.top_agents(batch, key, 1), occlusion.top_agents(batch, key, 2)
        assert torch.equal(torch.bincount(batch.batch[two], minlength=batch.num_graphs), agents.clamp(max=2))
        assert not (one & ~two).any()
        hits += one
    share = hits[~batch.is_ego] / 400
    expected = 1.0 / agents[batch.batch[~batch.is_ego]]
    assert torch.allclose(share, expected.float(), atol=0.1)


def test_frame_agents_mask_one_whole_frame_per_sequence():
    batch = make_batch([[[0], [1, 2]], [[3, 4], [5]]])
    mask = occlusion.frame_agents(batch, torch.tensor([1, 0]))
    assert mask.nonzero().view(-1).tolist() == [3, 4, 6, 7]
    occluded = occlusion.occlude(batch, mask)
    occluded.validate()
    assert torch.bincount(occluded.batch, minlength=4).tolist() == [2, 1, 1, 2]  # frames masked to the ego alone


def test_matched_frames_remove_as_many_agents_from_a_frame_that_has_them():
    # sequence 0: attended frame 0 has 2 agents; frame 1 has 1, frame 2 has 3 -> only frame 2 matches
    # sequence 1: attended frame 1 holds the most agents (3) -> no matched frame
    batch = make_batch([[[0, 1], [2], [3, 4, 5]], [[0], [1, 2, 3], [4]]])
    attended = torch.tensor([0, 1])
    for seed in range(5):
        drop, valid = occlusion.matched_frames(batch, attended, torch.Generator().manual_seed(seed))
        assert valid.tolist() == [True, False]
        t, seq = batch.batch % 3, batch.batch // 3
        assert int(drop.sum()) == 2 and set(t[drop].tolist()) == {2} and set(seq[drop].tolist()) == {0}
        assert not bool((drop & batch.is_ego).any())


def test_matched_temporal_gap_is_computed_on_matched_sequences_only():
    batches = [random_scenes(10), random_scenes(11)]
    outcomes = occlusion.run_occlusions(CarModel(True), batches, NUM_AGENTS, ks=(1,), draws=3, seed=0)
    valid = outcomes["temporal_matched_valid"]
    assert 0 < valid.sum() < len(valid)
    removed_salient = outcomes["temporal_salient_removed"][0][valid]
    assert np.array_equal(
        outcomes["temporal_matched_random_removed"][0][:, valid], np.broadcast_to(removed_salient, (3, valid.sum()))
    )
    rows = {(r["kind"], r["measure"]): r for r in occlusion.fidelity_rows(outcomes, 2, ks=(1,), n_boot=100)}
    matched = rows[("temporal_matched", "prob_drop")]
    assert matched["sequences"] == int(valid.sum())
    assert matched["removed_salient"] == pytest.approx(matched["removed_random"])


def test_faithful_attention_beats_random_occlusion_and_unfaithful_does_not():
    batches = [random_scenes(10), random_scenes(11)]
    faithful = occlusion.run_occlusions(CarModel(True), batches, NUM_AGENTS, ks=(1, 2), draws=3, seed=0)
    unfaithful = occlusion.run_occlusions(CarModel(False), batches, NUM_AGENTS, ks=(1, 2), draws=3, seed=0)
    assert faithful["spatial_salient_prob"].shape == (2, 80) and faithful["spatial_random_prob"].shape == (2, 3, 80)
    # equal occlusion budgets in space, by construction
    assert np.array_equal(faithful["spatial_salient_removed"], faithful["spatial_random_removed"][:, 0])
    good = {(r["kind"], r["k"], r["measure"]): r for r in occlusion.fidelity_rows(faithful, 2, ks=(1, 2), n_boot=200)}
    bad = {(r["kind"], r["k"], r["measure"]): r for r in occlusion.fidelity_rows(unfaithful, 2, ks=(1, 2), n_boot=200)}
    for key in (("spatial", 1, "prob_drop"), ("spatial", 2, "prob_drop"), ("temporal", None, "prob_drop")):
        assert good[key]["gap"] > 0 and good[key]["gap_ci"][0] > 0, good[key]
        assert good[key]["salient"] > good[key]["random"] > 0
    for key in (("spatial", 1, "prob_drop"), ("spatial", 2, "prob_drop")):
        assert bad[key]["gap"] < 0 and bad[key]["gap_ci"][1] < 0, bad[key]
    low, high = bad[("temporal", None, "prob_drop")]["gap_ci"]
    assert low < 0 < high  # frames of many non-cars: no evidence either way
    assert good[("spatial", 2, "flip_rate")]["salient"] >= good[("spatial", 2, "flip_rate")]["random"]
    again = occlusion.run_occlusions(CarModel(True), batches, NUM_AGENTS, ks=(1, 2), draws=3, seed=0)
    assert all(np.array_equal(again[k], v) for k, v in faithful.items())


def test_contrastivity_against_hand_computed_jaccard_distances():
    profiles = np.zeros((5, 4), dtype=bool)
    profiles[0, [0, 1]] = profiles[1, [0, 1]] = True  # predicted 0
    profiles[2, [2]] = profiles[3, [1, 2]] = True  # predicted 1
    y_pred = np.array([0, 0, 1, 1, 0])  # sequence 4 has an empty profile: left out
    c = occlusion.contrastivity(profiles, y_pred, 3, n_boot=300, seed=1)
    # d(0,1)=0, d(2,3)=1/2, d(0,2)=d(1,2)=1, d(0,3)=d(1,3)=2/3
    assert c["sequences"] == 4 and c["empty_profiles"] == 1
    assert c["within"] == pytest.approx(0.25) and c["between"] == pytest.approx(5 / 6)
    assert c["excess"] == pytest.approx(5 / 6 - 0.25)
    np.testing.assert_allclose(c["matrix"][:2, :2], [[0, 5 / 6], [5 / 6, 0.5]])
    assert np.isnan(c["matrix"][2]).all() and c["pairs"][0].tolist() == [2, 4, 0]
    assert c["excess_ci"][0] <= c["excess_ci"][1]
    assert occlusion.contrastivity(profiles, y_pred, 3, n_boot=300, seed=1)["excess_ci"] == c["excess_ci"]
    # bootstrap draws of one sequence do not pair with themselves
    sums, pairs = occlusion._pair_means(
        np.array([[0, 0, 2]]),
        np.array([0, 0, 1, 2]),
        occlusion.jaccard_distances(profiles[:4][[0, 2, 3]]),
        y_pred[:4],
        3,
    )
    assert pairs[0, 0, 0] == 0 and pairs[0, 0, 1] == 2


def test_report_on_a_trained_run_is_cached_until_the_run_changes(workspace, cache, monkeypatch):
    config, ds = workspace
    store = ResultsStore.for_config(config, cache)
    run = experiments.downstream(store, config, ds, "baseline_no_aug")
    runs = {"baseline_no_aug": run}
    report = explanation_report.explanation_report(store, config, runs, ks=(1,), draws=2, n_boot=50)
    assert report["checks"]["baseline_no_aug"]["max_prob_difference_to_saved"] < 1e-5
    assert {(r["kind"], r["measure"]) for r in report["fidelity"]} == {
        (k, m) for k in ("spatial", "temporal", "temporal_matched") for m in occlusion.MEASURES
    }
    assert [r["profile"] for r in report["contrastivity"]] == ["kept", "present"]
    explanation_tables.write_explanation_tables(store, report)
    folder = store.explanations_dir
    assert json.loads((folder / "fidelity.json").read_text())["key"] == report["key"]
    assert "gap_lo" in (folder / "fidelity.csv").read_text().splitlines()[0]
    assert explanation_report.contrastivity_matrices(store, report)["baseline_no_aug"].shape == (7, 7)

    def no_recompute(*args, **kwargs):
        raise AssertionError("recomputed")

    monkeypatch.setattr(explanation_report, "run_occlusions", no_recompute)
    assert explanation_report.explanation_report(store, config, runs, ks=(1,), draws=2, n_boot=50) == report
    with pytest.raises(AssertionError, match="recomputed"):
        explanation_report.explanation_report(store, config, runs, ks=(1,), draws=2, n_boot=50, force=True)
    saved = store.load_config(run)
    (store.run_dir(run) / "config.json").write_text(json.dumps({**saved, "key": "retrained"}))
    with pytest.raises(AssertionError, match="recomputed"):
        explanation_report.explanation_report(store, config, runs, ks=(1,), draws=2, n_boot=50)
