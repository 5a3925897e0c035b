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


def f1_scores(y_true: np.ndarray, y_pred: np.ndarray, num_classes: int) -> dict:
    """Per-class F1 (0 where undefined), support, and F1 weighted by class support."""
    counts = confusion_matrix(y_true, y_pred, num_classes)
    tp = np.diag(counts).astype(np.float64)
    support = counts.sum(axis=1)
    predicted = counts.sum(axis=0)
    denom = support + predicted
    f1 = np.divide(2 * tp, denom, out=np.zeros(num_classes), where=denom > 0)
    weighted = float((f1 * support).sum() / support.sum()) if support.sum() else 0.0
    return {"f1": f1.tolist(), "support": support.tolist(), "weighted_f1": weighted, "accuracy": float(tp.sum() / max(len(y_true), 1))}


def majority_baseline(y_train: np.ndarray, y_val: np.ndarray, num_classes: int) -> dict:
    """F1 of always predicting the most frequent training class (the floor PF and URL must beat)."""
    majority = int(np.bincount(y_train, minlength=num_classes).argmax())
    return f1_scores(y_val, np.full_like(y_val, majority), num_classes)
