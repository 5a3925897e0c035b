"""Classification metrics of the paper's Results: per-class F1, support-weighted F1, and
the confusion matrix normalised over rows (true class on rows, predicted on columns)."""

from __future__ import annotations

import numpy as np


def confusion_matrix(y_true: np.ndarray, y_pred: np.ndarray, num_classes: int) -> np.ndarray:
    """Counts (C, C): row = true class, column = predicted class."""
    flat = np.asarray(y_true, dtype=np.int64) * num_classes + np.asarray(y_pred, dtype=np.int64)
    return np.bincount(flat, minlength=num_classes * num_classes).reshape(num_classes, num_classes)


def normalised_confusion(counts: np.ndarray) -> np.ndarray:
    """Each row divided by its total (a row with no samples stays zero)."""
    totals = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, totals, out=np.zeros(counts.shape, dtype=np.float64), where=totals > 0)


def _class_f1(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-class F1 (0 where undefined), support and true positives of confusion counts (..., C, C)."""
    tp = np.diagonal(counts, axis1=-2, axis2=-1).astype(np.float64)
    support = counts.sum(axis=-1)
    denom = support + counts.sum(axis=-2)
    return np.divide(2 * tp, denom, out=np.zeros(tp.shape), where=denom > 0), support, tp


def f1_scores(y_true: np.ndarray, y_pred: np.ndarray, num_classes: int) -> dict:
    """Per-class F1 (0 where undefined), support, and F1 weighted by class support."""
    f1, support, tp = _class_f1(confusion_matrix(y_true, y_pred, num_classes))
    weighted = float((f1 * support).sum() / support.sum()) if support.sum() else 0.0
    return {
        "f1": f1.tolist(),
        "support": support.tolist(),
        "weighted_f1": weighted,
        "accuracy": float(tp.sum() / max(len(y_true), 1)),
    }


def weighted_f1_rows(y_true: np.ndarray, y_pred: np.ndarray, num_classes: int) -> np.ndarray:
    """The weighted F1 of :func:`f1_scores` for every row of (..., n) label and prediction
    arrays at once, broadcast against each other over the leading axes (the same numbers,
    bit for bit: e.g. the R samples of a bootstrap, in one call)."""
    y_true, y_pred = np.broadcast_arrays(np.asarray(y_true, dtype=np.int64), np.asarray(y_pred, dtype=np.int64))
    lead, n = y_true.shape[:-1], y_true.shape[-1]
    rows = int(np.prod(lead))
    flat = (
        np.arange(rows)[:, None] * num_classes**2 + y_true.reshape(rows, n) * num_classes + y_pred.reshape(rows, n)
    ).ravel()
    counts = np.bincount(flat, minlength=rows * num_classes**2).reshape(rows, num_classes, num_classes)
    f1, support, _ = _class_f1(counts)
    total = support.sum(axis=-1)
    return np.divide((f1 * support).sum(axis=-1), total, out=np.zeros(rows), where=total > 0).reshape(lead)


def majority_baseline(y_train: np.ndarray, y_val: np.ndarray, num_classes: int) -> dict:
    """F1 of always predicting the most frequent training class (the floor PF and URL must beat)."""
    majority = int(np.bincount(y_train, minlength=num_classes).argmax())
    return f1_scores(y_val, np.full_like(y_val, majority), num_classes)
