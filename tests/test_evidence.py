"""sglib.analysis.evidence: seeds as the unit of evidence, checked on cases computed by hand."""

from __future__ import annotations

import math

import pytest

from sglib.analysis.evidence import (NOISE_FLOOR_MIN, finding, findings_markdown, noise_floor,
                                     probability_of_improvement, seed_comparison, verdict)


def test_the_interval_is_the_textbook_t_interval_over_paired_differences():
    # Differences 0.02, 0.04, 0.06: mean 0.04, s = sqrt((0.02^2 + 0 + 0.02^2) / 2) = 0.02.
    # With 2 degrees of freedom the t quantile has a closed form: (2p - 1) / sqrt(2p(1 - p)).
    c = seed_comparison([0.72, 0.75, 0.70], [0.70, 0.71, 0.64])
    p = 0.975
    t = (2 * p - 1) / math.sqrt(2 * p * (1 - p))
    half = t * 0.02 / math.sqrt(3)
    assert t == pytest.approx(4.3027, abs=5e-5)  # the printed table's t_{0.975, 2}
    assert c["differences"] == pytest.approx([0.02, 0.04, 0.06], abs=1e-12)
    assert c["difference"] == pytest.approx(0.04, abs=1e-12)
    assert c["ci"] == pytest.approx((0.04 - half, 0.04 + half), abs=1e-12)
    assert c["n"] == 3 and c["dropped"] == []
    assert (c["mean_a"], c["mean_b"]) == pytest.approx((0.72333333333, 0.68333333333), abs=1e-9)


def test_the_interval_follows_the_confidence():
    c = seed_comparison([0.02, 0.04, 0.06], [0, 0, 0], confidence=0.9)
    t = 0.9 / math.sqrt(2 * 0.95 * 0.05)  # (2p - 1) / sqrt(2p(1 - p)) with p = 0.95
    assert c["ci"] == pytest.approx((0.04 - t * 0.02 / math.sqrt(3), 0.04 + t * 0.02 / math.sqrt(3)), abs=1e-12)


def test_no_spread_over_seeds_gives_a_point_interval():
    assert seed_comparison([0.5, 0.6], [0.4, 0.5])["ci"] == pytest.approx((0.1, 0.1), abs=1e-12)


@pytest.mark.parametrize("a, b, expected", [
    # (1,2): 0, (1,0): 1, (2,2): 1/2, (2,0): 1 -> 2.5 / 4
    ([1, 2], [2, 0], 0.625),
    ([1, 1], [1, 1], 0.5),                # all ties
    ([3], [1, 2, 3, 4], (1 + 1 + 0.5) / 4),
    ([0, 0], [1, 1], 0.0),
])
def test_probability_of_improvement_counts_ties_as_half(a, b, expected):
    assert probability_of_improvement(a, b) == expected
    if len(a) == len(b):
        assert seed_comparison(a, b)["probability_of_improvement"] == expected


def test_nan_seeds_are_dropped_and_named():
    c = seed_comparison([0.7, float("nan"), 0.8, 0.9], [0.6, 0.5, float("nan"), 0.7])
    assert c["dropped"] == [1, 2]
    assert c["a"] == [0.7, 0.9] and c["b"] == [0.6, 0.7] and c["n"] == 2
    assert c["difference"] == pytest.approx(0.15, abs=1e-12)
    # over the kept seeds: 0.7 > 0.6 (1), 0.7 = 0.7 (1/2), 0.9 > 0.6 (1), 0.9 > 0.7 (1) -> 3.5 / 4
    assert c["probability_of_improvement"] == 0.875
    assert "2 seed(s) dropped for NaN" in finding("A", "B", c, 0.01)


def test_seeds_are_paired_by_position():
    with pytest.raises(ValueError):
        seed_comparison([0.1, 0.2, 0.3], [0.1, 0.2])


def floor_cases():
    return {"better": seed_comparison([0.05, 0.06, 0.07], [0, 0, 0]),       # ci ~ [+0.035, +0.085]
            "worse": seed_comparison([0, 0, 0], [0.05, 0.06, 0.07]),
            "level by interval": seed_comparison([0.02, 0.04, 0.06], [0, 0, 0]),  # ci ~ [-0.010, +0.090]
            "level by floor": seed_comparison([0.004, 0.005, 0.006], [0, 0, 0])}  # ci ~ [+0.0025, +0.0075]


@pytest.mark.parametrize("case, expected", [("better", "better"), ("worse", "worse"),
                                            ("level by interval", "level"), ("level by floor", "level")])
def test_verdict(case, expected):
    assert verdict(floor_cases()[case], 0.01) == expected


def test_the_floor_alone_makes_the_level_by_floor_case_level():
    c = floor_cases()["level by floor"]
    assert c["ci"][0] > 0
    assert verdict(c, 0.001) == "better" and verdict(c, 0.01) == "level"
    assert verdict(floor_cases()["worse"], 0.1) == "level"


def test_one_seed_is_level_however_large_the_difference():
    c = seed_comparison([0.9], [0.1])
    assert c["n"] == 1 and all(math.isnan(x) for x in c["ci"])
    assert verdict(c, 0.01) == "level"
    text = finding("PF", "Baseline", c, 0.01)
    assert text.startswith("PF and Baseline are level in weighted F1: +0.800 [no interval] over 1 seed")
    assert "the interval is undefined with fewer than 2 seeds" in text


def test_finding_sentences():
    cases = floor_cases()
    assert finding("PF", "Baseline (No Aug.)", cases["better"], 0.01, where="on all windows") == (
        "PF is better than Baseline (No Aug.) in weighted F1 on all windows: +0.060 [+0.035, +0.085] "
        "over 3 seeds (P(improvement) 1.00; noise floor 0.010).")
    assert finding("PF", "B", cases["worse"], 0.01, metric="F1 (Stop)") == (
        "PF is worse than B in F1 (Stop): -0.060 [-0.085, -0.035] over 3 seeds (P(improvement) 0.00; noise floor 0.010).")
    assert finding("PF", "B", cases["level by interval"], 0.01) == (
        "PF and B are level in weighted F1: +0.040 [-0.010, +0.090] over 3 seeds "
        "(P(improvement) 1.00; noise floor 0.010; the interval includes 0).")
    assert finding("PF", "B", cases["level by floor"], 0.01).endswith(
        "+0.005 [+0.003, +0.007] over 3 seeds (P(improvement) 1.00; noise floor 0.010; "
        "the difference is within the noise floor).")


def test_findings_markdown_is_a_bullet_list_of_findings():
    cases = floor_cases()
    rows = [{"name_a": "PF", "name_b": "B", "comparison": cases["better"], "floor": 0.01},
            ("PF", "C", cases["level by floor"], 0.01)]
    lines = findings_markdown(rows).split("\n")
    assert lines == [f"- {finding('PF', 'B', cases['better'], 0.01)}", f"- {finding('PF', 'C', cases['level by floor'], 0.01)}"]


@pytest.mark.parametrize("deltas, expected", [([], NOISE_FLOOR_MIN), ([0.002, -0.004], 0.01),
                                              ([0.003, -0.027, 0.02], 0.027)])
def test_noise_floor(deltas, expected):
    assert NOISE_FLOOR_MIN == 0.01
    assert noise_floor(deltas) == expected


def test_a_nan_delta_is_not_a_small_one():
    with pytest.raises(ValueError):
        noise_floor([0.002, float("nan")])
