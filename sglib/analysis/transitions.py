"""Transition and steady windows: does the model foresee a change of the ego action?

A window is labelled with the ego action of the next kept frame (paper, Data
Preprocessing). It is a *transition* window when that label differs from the ego action
of the window's own last frame (e.g. the ego was moving and stops next), and a *steady*
window when the two agree. Most windows are steady, so a model that carries the current
action forward scores well overall and poorly on transitions; this module splits the
scores to show it.
"""

from __future__ import annotations

import numpy as np

from sglib.learn.metrics import f1_scores


def last_frame_actions(dataset, indices=None) -> np.ndarray:
    """Ego action id of each window's last frame (-1 where its av_action maps to no class).

    ``dataset`` is a :class:`~sglib.data.dataset.SequenceDataset` (it needs ``ann`` and
    ``windows``); ``indices`` picks windows (default: all). Models never see this label:
    their inputs are the scene graphs alone.
    """
    last_rows = np.asarray(dataset.windows.rows)[:, -1]
    if indices is not None:
        last_rows = last_rows[np.asarray(indices, dtype=np.int64)]
    return np.asarray(dataset.ann.frames.ego_action)[last_rows].astype(np.int64)


def transition_masks(labels: np.ndarray, last_actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(transition, steady)`` boolean masks over windows: label != / == the last frame's action.

    A window whose last frame has no mapped action (-1) is in neither.
    """
    labels, last_actions = np.asarray(labels), np.asarray(last_actions)
    if labels.shape != last_actions.shape:
        raise ValueError(f"labels {labels.shape} and last-frame actions {last_actions.shape} differ in shape")
    known = last_actions >= 0
    return known & (labels != last_actions), known & (labels == last_actions)


def subset_scores(y_true: np.ndarray, y_pred: np.ndarray, mask: np.ndarray, num_classes: int) -> dict:
    """:func:`~sglib.learn.metrics.f1_scores` (per-class F1, support, weighted F1) on the masked
    windows, plus their number ``n`` (an empty subset scores 0)."""
    mask = np.asarray(mask, dtype=bool)
    scores = f1_scores(np.asarray(y_true)[mask], np.asarray(y_pred)[mask], num_classes)
    return {**scores, "n": int(mask.sum())}


def transition_scores(y_true: np.ndarray, y_pred: np.ndarray, last_actions: np.ndarray, num_classes: int) -> dict:
    """Scores on all windows and on the transition and steady subsets (:func:`subset_scores`)."""
    y_true = np.asarray(y_true)
    transition, steady = transition_masks(y_true, last_actions)
    return {
        "all": subset_scores(y_true, y_pred, np.ones(len(y_true), dtype=bool), num_classes),
        "transition": subset_scores(y_true, y_pred, transition, num_classes),
        "steady": subset_scores(y_true, y_pred, steady, num_classes),
    }
