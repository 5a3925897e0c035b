"""Models and explainers held to the world's counterfactuals (sglib.analysis.counterfactual_effects)."""

from __future__ import annotations

import numpy as np
import pytest

from sglib.analysis.counterfactual_effects import (
    effect,
    explainer_agreement,
    model_measures,
    outcome,
    percentile_ranks,
    spearman,
)


def one_hot(classes, n=3, sure=0.9):
    p = np.full((len(classes), n), (1 - sure) / (n - 1))
    p[np.arange(len(classes)), classes] = sure
    return p


def test_outcome_tells_changed_unchanged_and_undefined():
    assert outcome("AV-Stop", "AV-Mov") == "changed"
    assert outcome("AV-Stop", "AV-Stop") == "unchanged"
    assert outcome("AV-Stop", "undefined") == "undefined"


def test_sensitivity_and_specificity_count_the_right_removals():
    p = one_hot([0, 0, 0, 1, 1])
    q = one_hot([1, 2, 0, 1, 0])  # moves to the world's action, moves elsewhere, stays; stays, moves
    factual = np.array([0, 0, 0, 1, 1])
    world = np.array([1, 1, 1, 1, 1])
    changed = np.array([True, True, True, False, False])
    m = model_measures(p, q, factual, world, changed)
    assert m["sensitivity"] == pytest.approx(2 / 3)
    assert m["follows"] == pytest.approx(1 / 3), "only a prediction that moves to the world's action follows it"
    assert m["drops"] == pytest.approx(2 / 3)
    assert m["specificity"] == pytest.approx(1 / 2)
    assert (m["n_changed"], m["n_unchanged"]) == (3, 2)


def test_a_model_that_ignores_the_scene_is_insensitive_and_specific():
    p = one_hot([0, 1, 2, 0])
    m = model_measures(
        p, p.copy(), np.array([0, 1, 2, 0]), np.array([1, 0, 0, 0]), np.array([True, True, False, False])
    )
    assert (m["sensitivity"], m["follows"], m["drops"], m["specificity"]) == (0.0, 0.0, 0.0, 1.0)


def test_no_removal_of_a_kind_gives_nan_not_zero():
    p = one_hot([0, 1])
    m = model_measures(p, p, np.array([0, 1]), np.array([0, 1]), np.array([False, False]))
    assert np.isnan(m["sensitivity"]) and m["specificity"] == 1.0


def test_effect_is_the_total_variation_distance():
    assert effect(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]))[0] == pytest.approx(1.0)
    assert effect(np.array([[0.5, 0.5]]), np.array([[0.5, 0.5]]))[0] == 0.0


def test_percentile_ranks_within_each_window_with_ties_averaged():
    ranks = percentile_ranks(np.array([0.1, 0.9, 0.5, 3.0, 3.0, 7.0]), np.array([0, 0, 0, 1, 1, 2]), 3)
    assert ranks.tolist() == [0.0, 1.0, 0.5, 0.5, 0.5, 0.5]


def test_spearman_needs_spread_and_three_pairs():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert np.isnan(spearman([1, 2], [1, 2]))
    assert np.isnan(spearman([1, 1, 1], [1, 2, 3]))


def test_an_explainer_that_ranks_the_removed_agents_first_agrees_with_model_and_world():
    # three interventions, two agents each; the first agent of each is the removed one
    window = np.array([0, 0, 1, 1, 2, 2])
    removed = np.array([True, False, True, False, True, False])
    model_effect = np.array([0.9, 0.5, 0.1])
    world_cause = removed & np.isin(window, [0, 1])
    good = np.array([0.9, 0.1, 0.6, 0.4, 0.2, 0.8])  # removed first where the model reacts most
    a = explainer_agreement(good, window, removed, model_effect, world_cause)
    assert a["effect_rank"] > 0.8 and a["world_auroc"] == 1.0
    assert (a["n_effect_rank"], a["n_world_auroc"]) == (3, 2)
    bad = explainer_agreement(-good, window, removed, model_effect, world_cause)
    assert bad["effect_rank"] < -0.8 and bad["world_auroc"] == 0.0
