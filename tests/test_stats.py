"""sglib.core.stats: the paired bootstrap of a metric's difference, single split and pooled over seeds."""

from __future__ import annotations

import numpy as np
import pytest

from sglib.core.stats import paired_difference, pooled_paired_difference
from sglib.learn.metrics import f1_scores, weighted_f1_rows


def accuracy(y_true, y_pred) -> float:
    return float(np.mean(np.asarray(y_true) == np.asarray(y_pred)))


def weighted_f1(y_true, y_pred) -> float:
    return f1_scores(y_true, y_pred, 4)["weighted_f1"]


def predictions(n: int, wrong_a: float, wrong_b: float, seed: int = 0):
    """Labels and two predictors wrong on exactly the given shares of windows (b's errors
    include a's, so the difference is the same on every window it is measured on)."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 4, n)
    order = rng.permutation(n)
    a, b = y.copy(), y.copy()
    a[order[: int(wrong_a * n)]] = (y[order[: int(wrong_a * n)]] + 1) % 4
    b[order[: int(wrong_b * n)]] = (y[order[: int(wrong_b * n)]] + 1) % 4
    return y, a, b


def test_known_accuracy_difference_and_its_interval():
    y, a, b = predictions(1000, 0.1, 0.3)
    out = paired_difference(accuracy, y, a, b, n_boot=500, seed=0)
    assert out["difference"] == pytest.approx(0.2) and out["a"] == pytest.approx(0.9) and out["b"] == pytest.approx(0.7)
    lo, hi = out["ci"]
    assert lo < 0.2 < hi and hi - lo < 0.08  # paired: only the 200 windows where they differ vary
    assert out["p"] == 0.0 and out["n_boot"] == 500
    again = paired_difference(accuracy, y, a, b, n_boot=500, seed=0)
    assert again == out  # seeded
    assert paired_difference(accuracy, y, a, b, n_boot=500, seed=1)["ci"] != out["ci"]


def test_a_minus_b_is_antisymmetric_and_identical_predictors_differ_by_nothing():
    y, a, b = predictions(400, 0.2, 0.5, seed=3)
    ab, ba = (paired_difference(weighted_f1, y, p, q, n_boot=200, seed=0) for p, q in ((a, b), (b, a)))
    assert ab["difference"] == pytest.approx(-ba["difference"])
    assert ab["ci"][0] == pytest.approx(-ba["ci"][1]) and ab["ci"][1] == pytest.approx(-ba["ci"][0])
    assert ab["difference"] == pytest.approx(weighted_f1(y, a) - weighted_f1(y, b))
    same = paired_difference(weighted_f1, y, a, a, n_boot=100, seed=0)
    assert same["difference"] == 0.0 and same["ci"] == (0.0, 0.0) and same["p"] == 1.0


def test_pairing_narrows_the_interval_against_unpaired_resampling():
    """Sharing the resample removes the windows' common difficulty from the interval."""
    y, a, b = predictions(600, 0.25, 0.3, seed=5)
    paired = paired_difference(accuracy, y, a, b, n_boot=400, seed=0)["ci"]
    rng = np.random.default_rng(0)
    unpaired = [accuracy(y[i], a[i]) - accuracy(y[j], b[j])
                for i, j in (rng.integers(0, 600, (2, 600)) for _ in range(400))]
    assert paired[1] - paired[0] < 0.5 * (np.percentile(unpaired, 97.5) - np.percentile(unpaired, 2.5))


def test_coverage_of_a_population_difference():
    """a right w.p. 0.8, b w.p. 0.7, independently: the 95 % interval covers 0.1 in most draws."""
    covered = 0
    for draw in range(40):
        rng = np.random.default_rng(100 + draw)
        y = rng.integers(0, 4, 500)
        a = np.where(rng.random(500) < 0.8, y, (y + 1) % 4)
        b = np.where(rng.random(500) < 0.7, y, (y + 2) % 4)
        lo, hi = paired_difference(accuracy, y, a, b, n_boot=300, seed=draw)["ci"]
        covered += lo <= 0.1 <= hi
    assert covered >= 34  # 95 % nominal; 34/40 leaves room for the bootstrap's small-sample bias


def test_pooling_over_seeds_averages_the_per_seed_differences():
    runs = [predictions(800, 0.1, 0.3, seed=1), predictions(500, 0.2, 0.6, seed=2)]  # 0.2 and 0.4
    out = pooled_paired_difference(accuracy, runs, n_boot=300, seed=0)
    assert out["difference"] == pytest.approx(0.3)
    assert out["a"] == pytest.approx(0.85) and out["b"] == pytest.approx(0.55)
    lo, hi = out["ci"]
    assert lo < 0.3 < hi and hi - lo < 0.08
    single = paired_difference(accuracy, *runs[0], n_boot=300, seed=0)
    assert pooled_paired_difference(accuracy, runs[:1], n_boot=300, seed=0) == single


def test_bad_runs_are_rejected():
    with pytest.raises(ValueError):
        pooled_paired_difference(accuracy, [])
    with pytest.raises(ValueError):
        paired_difference(accuracy, np.zeros(3), np.zeros(3), np.zeros(4))


def test_weighted_f1_rows_is_f1_scores_bit_for_bit():
    """Every row of a bootstrap's (n_boot, n) samples, skewed classes and classes never seen or
    never predicted included, gives exactly f1_scores' weighted F1, also under more leading axes."""
    rng = np.random.default_rng(3)
    for n in (1, 7, 250):
        y = rng.choice(7, size=n, p=[0.6, 0.25, 0.1, 0.03, 0.02, 0.0, 0.0])
        pred = np.where(rng.random(n) < 0.7, y, rng.integers(0, 6, n))
        samples = rng.integers(0, n, size=(300, n))
        expected = [f1_scores(y[i], pred[i], 7)["weighted_f1"] for i in samples]
        assert np.array_equal(weighted_f1_rows(y[samples], pred[samples], 7), expected)
        both = weighted_f1_rows(y[samples], np.stack([pred[samples], y[samples]]), 7)  # leading axes broadcast
        assert both.shape == (2, 300) and np.array_equal(both[0], expected) and (both[1] == 1.0).all()


def test_the_rows_metric_gives_the_same_bootstrap():
    runs = [predictions(300, 0.1, 0.2, seed) for seed in (0, 1)]
    rows = pooled_paired_difference(weighted_f1, runs, n_boot=300, seed=4,
                                    metric_rows=lambda y, p: weighted_f1_rows(y, p, 4))
    assert rows == pooled_paired_difference(weighted_f1, runs, n_boot=300, seed=4)

