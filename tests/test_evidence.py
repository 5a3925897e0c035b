"""sglib.analysis.evidence: seeds as the unit of evidence, checked on cases computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from sglib.analysis.evidence import (
    NOISE_FLOOR_MIN,
    VERDICTS,
    AdjustedComparison,
    SeedComparison,
    adjust_family,
    finding,
    findings_markdown,
    holm,
    holm_confidences,
    noise_floor,
    probability_of_improvement,
    probability_of_improvement_interval,
    seed_comparison,
    t_interval,
    t_p_value,
    verdict,
)
from sglib.analysis.families import FAMILIES, METRICS, REFERENCES, decide, declared, describe


def test_the_interval_is_the_textbook_t_interval_over_paired_differences():
    # Differences 0.02, 0.04, 0.06: mean 0.04, s = sqrt((0.02^2 + 0 + 0.02^2) / 2) = 0.02.
    # With 2 degrees of freedom the t quantile has a closed form: (2p - 1) / sqrt(2p(1 - p)).
    c = seed_comparison([0.72, 0.75, 0.70], [0.70, 0.71, 0.64])
    p = 0.975
    t = (2 * p - 1) / math.sqrt(2 * p * (1 - p))
    half = t * 0.02 / math.sqrt(3)
    assert t == pytest.approx(4.3027, abs=5e-5)  # the printed table's t_{0.975, 2}
    assert c.differences == pytest.approx([0.02, 0.04, 0.06], abs=1e-12)
    assert c.difference == pytest.approx(0.04, abs=1e-12)
    assert c.ci == pytest.approx((0.04 - half, 0.04 + half), abs=1e-12)
    assert c.n == 3 and c.dropped == []
    assert (c.mean_a, c.mean_b) == pytest.approx((0.72333333333, 0.68333333333), abs=1e-9)


def test_the_interval_follows_the_confidence():
    c = seed_comparison([0.02, 0.04, 0.06], [0, 0, 0], confidence=0.9)
    t = 0.9 / math.sqrt(2 * 0.95 * 0.05)  # (2p - 1) / sqrt(2p(1 - p)) with p = 0.95
    assert c.ci == pytest.approx((0.04 - t * 0.02 / math.sqrt(3), 0.04 + t * 0.02 / math.sqrt(3)), abs=1e-12)


def test_no_spread_over_seeds_gives_a_point_interval():
    assert seed_comparison([0.5, 0.6], [0.4, 0.5]).ci == pytest.approx((0.1, 0.1), abs=1e-12)


@pytest.mark.parametrize(
    "a, b, expected",
    [
        # (1,2): 0, (1,0): 1, (2,2): 1/2, (2,0): 1 -> 2.5 / 4
        ([1, 2], [2, 0], 0.625),
        ([1, 1], [1, 1], 0.5),  # all ties
        ([3], [1, 2, 3, 4], (1 + 1 + 0.5) / 4),
        ([0, 0], [1, 1], 0.0),
    ],
)
def test_probability_of_improvement_counts_ties_as_half(a, b, expected):
    assert probability_of_improvement(a, b) == expected
    if len(a) == len(b):
        assert seed_comparison(a, b).probability_of_improvement == expected


def test_nan_seeds_are_dropped_and_named():
    c = seed_comparison([0.7, float("nan"), 0.8, 0.9], [0.6, 0.5, float("nan"), 0.7])
    assert c.dropped == [1, 2]
    assert c.a == [0.7, 0.9] and c.b == [0.6, 0.7] and c.n == 2
    assert c.difference == pytest.approx(0.15, abs=1e-12)
    # over the kept seeds: 0.7 > 0.6 (1), 0.7 = 0.7 (1/2), 0.9 > 0.6 (1), 0.9 > 0.7 (1) -> 3.5 / 4
    assert c.probability_of_improvement == 0.875


def test_seeds_are_paired_by_position():
    with pytest.raises(ValueError):
        seed_comparison([0.1, 0.2, 0.3], [0.1, 0.2])


def alone(c: SeedComparison) -> AdjustedComparison:
    """A comparison in a family of one: its adjusted interval is its unadjusted one."""
    return adjust_family([c])[0]


def verdict_cases():
    return {
        "better": seed_comparison([0.05, 0.06, 0.07], [0, 0, 0]),  # ci ~ [+0.035, +0.085]
        "worse": seed_comparison([0, 0, 0], [0.05, 0.06, 0.07]),
        "inconclusive": seed_comparison([0.02, 0.04, 0.06], [0, 0, 0]),  # ci ~ [-0.010, +0.090]
        "equivalent": seed_comparison([0.001, 0.002, 0.003], [0, 0, 0]),
    }  # ci ~ [-0.0005, +0.0045]


@pytest.mark.parametrize("case", ["better", "worse", "inconclusive", "equivalent"])
def test_four_verdicts(case):
    assert verdict(alone(verdict_cases()[case]), 0.01, 0.01) == case
    assert set(VERDICTS) == {"better", "worse", "equivalent", "inconclusive"}


def test_the_floor_is_held_against_the_interval_bound_not_the_mean():
    c = alone(verdict_cases()["better"])  # mean +0.060, lower bound +0.035
    assert c.adjusted_ci[0] == pytest.approx(0.06 - 4.302653 * 0.01 / math.sqrt(3), abs=1e-6)
    assert verdict(c, 0.03, 0.01) == "better"
    assert verdict(c, 0.04, 0.01) == "inconclusive"  # the mean exceeds 0.04, the interval does not
    assert verdict(alone(verdict_cases()["worse"]), 0.04, 0.01) == "inconclusive"
    assert "reaches inside the noise floor" in finding("A", "B", c, 0.04, 0.01)


def test_equivalent_needs_the_whole_interval_inside_the_margin():
    c = alone(verdict_cases()["equivalent"])
    assert verdict(c, 0.01, 0.01) == "equivalent" and verdict(c, 0.01, 0.004) == "inconclusive"
    excludes_zero = alone(seed_comparison([0.004, 0.005, 0.006], [0, 0, 0]))  # ci ~ [+0.0025, +0.0075]
    assert verdict(excludes_zero, 0.01, 0.01) == "equivalent"  # beyond 0, inside the floor and the margin
    assert verdict(excludes_zero, 0.001, 0.01) == "better"


def test_one_seed_is_inconclusive_however_large_the_difference():
    c = alone(seed_comparison([0.9], [0.1]))
    assert c.n == 1 and all(math.isnan(x) for x in c.adjusted_ci) and math.isnan(c.p_adjusted)
    assert verdict(c, 0.01, 0.01) == "inconclusive"
    text = finding("PF", "Baseline", c, 0.01, 0.01)
    assert text.startswith("PF against Baseline is inconclusive in weighted F1: +0.800 [no interval] over 1 seed")
    assert "no interval with fewer than 2 seeds" in text


def test_holm_against_a_hand_computed_example():
    # sorted 0.005, 0.01, 0.03, 0.04 -> 4 x 0.005, 3 x 0.01, 2 x 0.03, 1 x 0.04 = 0.02, 0.03, 0.06, 0.04 -> running max
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    # levels 0.05/4, 0.05/3, 0.05/2, 0.05/1: the third smallest (0.03 >= 0.025) fails; it and the last keep 0.025
    np.testing.assert_allclose(holm_confidences([0.01, 0.04, 0.03, 0.005]), [1 - 0.05 / 3, 0.975, 0.975, 1 - 0.05 / 4])
    adjusted = holm([0.2, float("nan")])  # a declared comparison without a test still counts in m
    assert adjusted[0] == pytest.approx(0.4) and math.isnan(adjusted[1])


def test_an_adjusted_interval_excludes_0_exactly_when_holm_rejects():
    rng = np.random.default_rng(0)
    means = (0.0, 0.01, 0.02, 0.03, 0.05, 0.08)
    family = adjust_family([seed_comparison(rng.normal(mu, 0.02, 5), np.zeros(5)) for mu in means])
    assert all(c.family_size == 6 for c in family)
    for c in family:
        lo, hi = c.adjusted_ci
        assert (lo > 0 or hi < 0) == (c.p_adjusted < 0.05)
        assert c.ci[0] >= lo and c.ci[1] <= hi  # never narrower than the unadjusted interval


def test_the_family_widens_the_interval():
    c = verdict_cases()["better"]
    assert verdict(alone(c), 0.02, 0.01) == "better"
    family = adjust_family([c, verdict_cases()["inconclusive"], seed_comparison([0.01, -0.01, 0.0], [0, 0, 0])])
    assert family[0].adjusted_confidence == pytest.approx(1 - 0.05 / 3)  # the smallest p: Holm's first step
    assert verdict(family[0], 0.02, 0.01) == "inconclusive"  # [+0.016, +0.104]: inside the floor once adjusted


def test_probability_of_improvement_interval_is_the_stratified_bootstrap():
    assert probability_of_improvement_interval([1, 2, 3], [0, 0, 0]) == (1.0, 1.0)
    # a resample of (0, 1) is (0, 0), (0, 1), (1, 0) or (1, 1): P(a > 0.5) is 0, 1/2, 1/2 or 1
    assert probability_of_improvement_interval([0, 1], [0.5, 0.5]) == (0.0, 1.0)
    assert probability_of_improvement_interval([0, 1], [0.5, 0.5], confidence=0.2) == (0.5, 0.5)
    assert all(math.isnan(x) for x in probability_of_improvement_interval([1], [0, 0]))
    c = seed_comparison([0.7, 0.8, 0.9], [0.6, 0.85, 0.5])
    assert c.probability_of_improvement_ci == probability_of_improvement_interval(c.a, c.b)
    lo, hi = c.probability_of_improvement_ci
    assert lo <= c.probability_of_improvement <= hi


def test_the_p_value_is_the_paired_t_test_the_interval_inverts():
    c = seed_comparison([0.72, 0.75, 0.70], [0.70, 0.71, 0.64])
    assert c.p == pytest.approx(scipy.stats.ttest_rel([0.72, 0.75, 0.70], [0.70, 0.71, 0.64]).pvalue)
    at_p = seed_comparison([0.72, 0.75, 0.70], [0.70, 0.71, 0.64], confidence=1 - c.p)
    assert at_p.ci[0] == pytest.approx(0, abs=1e-12)  # the interval at 1 - p touches 0
    assert seed_comparison([0.5, 0.6], [0.4, 0.5]).p == 0.0 and math.isnan(seed_comparison([0.5], [0.4]).p)


def test_interval_and_p_value_are_scipy_stats_to_the_bit():
    # the module computes them from scipy.special; the committed findings keep scipy.stats' bits
    rng = np.random.default_rng(0)
    for n in range(2, 12):
        for confidence in (0.95, 1 - 0.05 / 7):
            d = rng.normal(0.01, 0.03, n)
            mean, sem = float(d.mean()), float(scipy.stats.sem(d))
            expected = tuple(map(float, scipy.stats.t.interval(confidence, n - 1, loc=mean, scale=sem)))
            assert t_interval(d, confidence) == expected
            assert t_p_value(d) == float(scipy.stats.ttest_1samp(d, 0.0).pvalue)


def test_finding_sentences():
    c = alone(verdict_cases()["better"])
    assert finding("PF", "Baseline (No Aug.)", c, 0.01, 0.01, where="on all windows") == (
        "PF is better than Baseline (No Aug.) in weighted F1 on all windows: +0.060 [+0.035, +0.085] over 3 seeds "
        f"(95.0 % interval, Holm over 1; adjusted p {c.p_adjusted:.3f}; P(improvement) 1.00 [1.00, 1.00]; "
        "noise floor 0.010; margin 0.010)."
    )
    assert finding("PF", "B", alone(verdict_cases()["worse"]), 0.01, 0.01, metric="F1 (Stop)").startswith(
        "PF is worse than B in F1 (Stop): -0.060 [-0.085, -0.035] over 3 seeds"
    )
    assert finding("PF", "B", alone(verdict_cases()["inconclusive"]), 0.01, 0.01).endswith(
        "the interval includes 0 and reaches beyond the margin)."
    )
    equivalent = finding("PF", "B", alone(verdict_cases()["equivalent"]), 0.01, 0.01)
    assert equivalent.startswith("PF and B are equivalent in weighted F1") and "two one-sided tests" in equivalent


def test_nan_seeds_are_named_in_the_finding():
    c = alone(seed_comparison([0.7, float("nan"), 0.8, 0.9], [0.6, 0.5, float("nan"), 0.7]))
    assert "2 seed(s) dropped for NaN" in finding("A", "B", c, 0.01, 0.01)


def test_findings_markdown_is_a_bullet_list_of_findings():
    cases = {k: alone(c) for k, c in verdict_cases().items()}
    rows = [
        {
            "name_a": "PF",
            "name_b": "B",
            "comparison": cases["better"],
            "floor": 0.01,
            "margin": 0.01,
            "verdict": "better",
        },  # a key finding does not read
        {
            "name_a": "PF",
            "name_b": "C",
            "comparison": cases["equivalent"],
            "floor": 0.01,
            "margin": 0.02,
            "where": "here",
        },
    ]
    assert findings_markdown(rows).split("\n") == [
        f"- {finding('PF', 'B', cases['better'], 0.01, 0.01)}",
        f"- {finding('PF', 'C', cases['equivalent'], 0.01, 0.02, where='here')}",
    ]


def test_the_word_level_is_gone():
    c = alone(verdict_cases()["inconclusive"])
    assert "level" not in finding("PF", "B", c, 0.01, 0.01) and "level" not in VERDICTS


@pytest.mark.parametrize(
    "deltas, expected", [([], NOISE_FLOOR_MIN), ([0.002, -0.004], 0.01), ([0.003, -0.027, 0.02], 0.027)]
)
def test_noise_floor(deltas, expected):
    assert NOISE_FLOOR_MIN == 0.01
    assert noise_floor(deltas) == expected


def test_a_nan_delta_is_not_a_small_one():
    with pytest.raises(ValueError):
        noise_floor([0.002, float("nan")])


def test_families_are_declared_in_code_and_decide_refuses_an_undeclared_comparison():
    assert declared("headline") == [("pf", "baseline_no_aug", ""), ("pf", "baseline_aug", ""), ("pf", "url", "")]
    assert len(declared("references")) == 4 * 4 and all(b in REFERENCES for _, b, _ in declared("references"))
    assert declared("ssl_map", cells=("c1", "c2")) == [("pf", "baseline_no_aug", "c1"), ("pf", "baseline_no_aug", "c2")]
    chance = declared("explainers_chance")
    assert ("pf/sagpool", "pf/random", "") in chance and ("pf/sagpool", "pf/nearest", "") in chance
    assert ("pf/nearest", "pf/random", "") in chance and all(FAMILIES[f].metric in METRICS for f in FAMILIES)
    good = verdict_cases()["better"]
    with pytest.raises(ValueError):
        decide("headline", {("pf", "majority", ""): good}, 0.01)  # a reference is not in the headline family


def test_decide_adjusts_over_the_declared_comparisons_the_design_ran_in_declaration_order():
    cases = verdict_cases()
    compared = {("pf", "url", ""): cases["better"], ("pf", "baseline_no_aug", ""): cases["inconclusive"]}
    rows = decide("headline", compared, 0.02)
    assert [(r["a"], r["b"]) for r in rows] == [("pf", "baseline_no_aug"), ("pf", "url")]
    assert all(r["comparison"].family_size == 2 for r in rows) and rows[0]["margin"] == 0.02
    assert rows[1]["verdict"] == verdict(rows[1]["comparison"], 0.02, 0.02)
    assert rows[1]["name_a"] == "PF" and rows[1]["name_b"] == "URL" and rows[1]["where"] == "on all windows"
    assert describe("pf/sagpool", "pf/random") == ("SAGPool x attention", "random", "for PF")
    assert describe("pf/gnnexplainer", "url/gnnexplainer") == ("PF", "URL", "with GNNExplainer explanations")
