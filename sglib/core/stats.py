"""Bootstrap confidence intervals over sequences and CSV tables with intervals, shared by
the explanation metrics (sglib.analysis.occlusion) and the retrieval metrics (sglib.analysis.retrieval),
and the paired bootstrap of a metric's difference between two predictors."""

from __future__ import annotations

import csv
import io

import numpy as np

BOOTSTRAP = 1000
CONFIDENCE = 0.95


def resample(n: int, n_boot: int = BOOTSTRAP, seed: int = 0) -> np.ndarray:
    """(n_boot, n) indices of a seeded bootstrap over ``n`` items (with replacement)."""
    return np.random.default_rng(seed).integers(0, n, size=(n_boot, n))


def interval(samples: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile interval of bootstrap ``samples`` (NaN samples ignored; NaN if none)."""
    samples = np.asarray(samples, dtype=np.float64)
    samples = samples[~np.isnan(samples)]
    if not len(samples):
        return float("nan"), float("nan")
    tail = 50 * (1 - confidence)
    lo, hi = np.percentile(samples, [tail, 100 - tail])
    return float(lo), float(hi)


def paired_difference(metric, y_true, pred_a, pred_b, n_boot: int = BOOTSTRAP, seed: int = 0,
                      confidence: float = CONFIDENCE) -> dict:
    """``metric(y_true, pred_a) - metric(y_true, pred_b)`` with a paired-bootstrap interval.

    Each bootstrap sample resamples the validation windows with replacement and scores both
    predictors on the SAME resample, so what the two share (hard windows) cancels. ``metric``
    maps (y_true, y_pred) to a float, e.g. the weighted F1. Returns ``difference``, ``ci``
    (percentile interval), ``a`` and ``b`` (the metric of each), ``p`` (two-sided bootstrap
    p-value of no difference: twice the smaller share of samples on either side of 0) and
    ``n_boot``. For several training seeds use :func:`pooled_paired_difference`.
    """
    return pooled_paired_difference(metric, [(y_true, pred_a, pred_b)], n_boot, seed, confidence)


def pooled_paired_difference(metric, runs, n_boot: int = BOOTSTRAP, seed: int = 0,
                             confidence: float = CONFIDENCE, metric_rows=None) -> dict:
    """:func:`paired_difference` pooled over runs (e.g. training seeds): ``runs`` is a list of
    ``(y_true, pred_a, pred_b)``; each run is resampled within itself (its own seeded
    generator) and the per-run differences are averaged, per bootstrap sample and for the
    point estimate (``a`` and ``b`` are the runs' mean metrics). ``metric_rows``, if given, is
    ``metric`` over every row of (n_boot, n) arrays at once, with the same numbers (e.g.
    :func:`sglib.learn.metrics.weighted_f1_rows`): one call per run instead of 2 x n_boot."""
    if not runs:
        raise ValueError("pooled_paired_difference needs at least one (y_true, pred_a, pred_b) run")
    a_values, b_values, boots = [], [], []
    for index, run in enumerate(runs):
        y_true, pred_a, pred_b = (np.asarray(v) for v in run)
        if not (y_true.shape == pred_a.shape == pred_b.shape) or y_true.ndim != 1 or not len(y_true):
            raise ValueError(f"run {index}: y_true, pred_a and pred_b must be non-empty and of one length")
        a_values.append(float(metric(y_true, pred_a)))
        b_values.append(float(metric(y_true, pred_b)))
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), index]))
        samples = rng.integers(0, len(y_true), size=(n_boot, len(y_true)))
        if metric_rows is None:
            boots.append([float(metric(y_true[i], pred_a[i])) - float(metric(y_true[i], pred_b[i])) for i in samples])
        else:
            boots.append(metric_rows(y_true[samples], pred_a[samples]) - metric_rows(y_true[samples], pred_b[samples]))
    pooled = np.mean(np.asarray(boots, dtype=np.float64), axis=0)
    p = 2 * min(float(np.mean(pooled <= 0)), float(np.mean(pooled >= 0)))
    return {"difference": float(np.mean(a_values) - np.mean(b_values)), "ci": interval(pooled, confidence),
            "a": float(np.mean(a_values)), "b": float(np.mean(b_values)), "p": min(p, 1.0), "n_boot": int(n_boot)}


def ci_table(rows: list[dict], plain: tuple[str, ...], with_ci: tuple[str, ...]) -> str:
    """CSV of ``rows``: the ``plain`` columns, then each ``with_ci`` value with its interval
    (``name``, ``name_lo``, ``name_hi``); missing values are empty cells."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([*plain, *(c for n in with_ci for c in (n, f"{n}_lo", f"{n}_hi"))])
    for row in rows:
        cells = [_cell(row[n]) for n in plain]
        for n in with_ci:
            cells += [_cell(v) for v in (row[n], *(row.get(f"{n}_ci") or (None, None)))]
        writer.writerow(cells)
    return out.getvalue()


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return ""
    return f"{value:.4f}" if isinstance(value, float) else str(value)
