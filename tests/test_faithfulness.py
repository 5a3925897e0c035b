"""Fidelity, characterization and unfaithfulness of sglib.analysis.faithfulness: by hand,
on a trivial model, and against PyG's own metrics with hard feature masks."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_explainers import FeatureModel, feature_scenes
from torch_geometric.explain import Explainer, Explanation, GNNExplainer
from torch_geometric.explain import metric as pyg_metric

from sglib.analysis import explainers, faithfulness, occlusion


def test_fidelity_and_characterization_by_hand():
    pred = np.array([1, 1, 0, 2])
    plus, minus = faithfulness.fidelity_plus_minus(pred, np.array([0, 1, 0, 1]), np.array([1, 1, 2, 2]))
    assert plus.tolist() == [1, 0, 0, 1] and minus.tolist() == [0, 0, 1, 0]
    plus, minus = faithfulness.fidelity_plus_minus(
        pred, np.array([0, 1, 0, 1]), np.array([1, 1, 2, 2]), y=np.array([1, 0, 0, 0])
    )
    # right on G: [1, 0, 1, 0]; right on G minus S: [0, 0, 1, 0]; on G_S: [1, 0, 0, 0]
    assert plus.tolist() == [1, 0, 0, 0] and minus.tolist() == [0, 0, 1, 0]
    assert faithfulness.characterization(0.5, 0.5) == pytest.approx(0.5)
    assert faithfulness.characterization(0.8, 0.2) == pytest.approx(0.8)
    assert faithfulness.characterization(np.array([0.0, 0.6]), np.array([0.1, 1.0])).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError):
        faithfulness.characterization(0.5, 0.5, 0.7, 0.7)


def test_kl_and_unfaithfulness_by_hand():
    p = np.array([[0.5, 0.5], [0.9, 0.1]])
    q = np.array([[0.5, 0.5], [0.5, 0.5]])
    kl = faithfulness.kl_divergence(p, q)
    expected = 0.5 * np.log(0.5 / 0.9) + 0.5 * np.log(0.5 / 0.1)
    assert kl == pytest.approx([0.0, expected])
    assert faithfulness.unfaithfulness(kl) == pytest.approx(1 - np.exp(-expected / 2))


def test_explaining_with_the_causes_is_faithful_and_with_distractors_not():
    batch, cause = feature_scenes(0)
    model = FeatureModel()
    causes_first = explainers._agents_only(batch, cause.float())
    causes_last = explainers._agents_only(batch, 1.0 - cause.float())
    window = batch.batch // batch.seq_len
    k = int(torch.bincount(window[cause], minlength=batch.num_sequences).max())
    good = explainers.subset_predictions(model, batch, causes_first, k)
    bad = explainers.subset_predictions(model, batch, causes_last, 1)
    good_summary = faithfulness.faithfulness_values(good["full"], good["complement"], good["explanation"])
    bad_summary = faithfulness.faithfulness_values(bad["full"], bad["complement"], bad["explanation"])
    # without its causes a window's class-1 logit is <= 0: every prediction flips; causes alone keep it
    assert good_summary["fidelity_plus"] == 1.0 and good_summary["fidelity_minus"] == 0.0
    assert good_summary["characterization"] == pytest.approx(1.0)
    assert good_summary["unfaithfulness"] < bad_summary["unfaithfulness"]
    # removing one distractor raises the class-1 logit: no flip
    assert bad_summary["fidelity_plus"] == 0.0 and bad_summary["characterization"] == 0.0
    assert good_summary["windows"] == batch.num_sequences
    assert (
        faithfulness.faithfulness_values(good["full"][:0], good["complement"][:0], good["explanation"][:0])["windows"]
        == 0
    )


def test_array_metrics_equal_pyg_fidelity_and_unfaithfulness_with_hard_masks():
    batch, _ = feature_scenes(7, windows=16)
    model = FeatureModel()
    score = explainers.random_scores(batch, seed=0)
    k = 2
    ours = explainers.subset_predictions(model, batch, score, k, how="mask")
    summary = faithfulness.faithfulness_values(ours["full"], ours["complement"], ours["explanation"])

    explainer = Explainer(
        model=explainers.SequenceModel(model, batch),
        algorithm=GNNExplainer(epochs=1),
        explanation_type="model",
        node_mask_type="object",
        model_config=dict(mode="multiclass_classification", task_level="graph", return_type="raw"),
    )
    chosen = occlusion.top_agents(batch, score, k, per_window=True)
    logits = explainer.get_prediction(batch.x, batch.edge_index)

    def pyg_explanation(mask):
        out = Explanation(
            node_mask=mask.float().view(-1, 1),
            x=batch.x,
            edge_index=batch.edge_index,
            prediction=logits,
            target=explainer.get_target(logits),
        )
        out._model_args = []
        return out

    # PyG masks features by node_mask (G_S) and 1 - node_mask (G minus S); the ego stays in
    # both of ours, so fidelity+ takes S as the mask and fidelity- / GEF take S and the egos
    plus, _ = pyg_metric.fidelity(explainer, pyg_explanation(chosen))
    _, minus = pyg_metric.fidelity(explainer, pyg_explanation(chosen | batch.is_ego))
    gef = pyg_metric.unfaithfulness(explainer, pyg_explanation(chosen | batch.is_ego))
    assert summary["fidelity_plus"] == pytest.approx(plus)
    assert summary["fidelity_minus"] == pytest.approx(minus)
    assert summary["unfaithfulness"] == pytest.approx(gef, abs=1e-5)
    assert 0 < plus < 1 and 0 < minus < 1  # a non-trivial case
