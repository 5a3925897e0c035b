"""The weighted F1 over many bootstrap rows at once (sglib.learn.metrics.weighted_f1_rows)."""

from __future__ import annotations

import numpy as np

from sglib.learn.metrics import f1_scores, weighted_f1_rows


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
