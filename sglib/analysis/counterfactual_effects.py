"""Models and explainers held to the world's counterfactuals (docs/statistics.md, "Counterfactual scenes").

An intervention removes agents from a window and re-renders it (:mod:`sglib.synth.counterfactual`);
the world says what the ego would have done (``action``) against what it did (``factual``). With a
model's class probabilities on the factual window (``p``) and on its counterfactual twin (``q``):

- **sensitivity**, on removals that change the world's action: the share where the model's
  prediction changes (``argmax q != argmax p``); with it ``follows`` (it changes to the world's
  counterfactual action) and ``drops`` (the probability of the factual action falls);
- **specificity**, on removals that change nothing (a decoy, a background agent, a cause that only
  announces what the route does anyway): the share where the prediction stays;
- the model's **effect** of each removal: the total-variation distance ``0.5 * |p - q|_1``.

An explainer's agent scores on the factual window are held to both: ``effect_rank`` is the Spearman
correlation, over interventions, between the mean within-window percentile rank of the removed
agents and the model's effect (does the explainer rank first what the model reacts to?);
``world_auroc`` is the mean per-window AUROC of the scores with the removed causes of
action-changing removals as positives (does it rank first what the world reacts to?).
Pure functions on arrays.
"""

from __future__ import annotations

import numpy as np

from sglib.analysis.groundtruth import window_auroc

#: What a removal does to the world's action.
OUTCOMES = ("changed", "unchanged", "undefined")


def outcome(factual: str, action: str, undefined: str = "undefined") -> str:
    """One of :data:`OUTCOMES` for the world's factual and counterfactual action names."""
    return "undefined" if action == undefined else ("unchanged" if action == factual else "changed")


def effect(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N,) total-variation distance between factual and counterfactual class probabilities."""
    return 0.5 * np.abs(np.asarray(p, np.float64) - np.asarray(q, np.float64)).sum(1)


def model_measures(p: np.ndarray, q: np.ndarray, factual: np.ndarray, world: np.ndarray, changed: np.ndarray) -> dict:
    """Per intervention (N,) flags of one model: ``moved`` (the prediction changes), ``follows``
    (to the world's counterfactual class ``world``; -1 where undefined), ``drops`` (the probability
    of the ``factual`` class falls), ``stays``; and the means ``sensitivity``, ``follows``, ``drops``
    over ``changed`` and ``specificity`` over the rest, with their counts."""
    p, q = np.asarray(p), np.asarray(q)
    factual, world, changed = np.asarray(factual), np.asarray(world), np.asarray(changed, bool)
    rows = np.arange(len(p))
    moved = p.argmax(1) != q.argmax(1)
    flags = {
        "moved": moved,
        "follows": moved & (q.argmax(1) == world),
        "drops": q[rows, factual] < p[rows, factual],
        "stays": ~moved,
    }

    def share(flag, mask):
        return float(flag[mask].mean()) if mask.any() else float("nan")

    return {
        "flags": flags,
        "sensitivity": share(moved, changed),
        "follows": share(flags["follows"], changed),
        "drops": share(flags["drops"], changed),
        "specificity": share(flags["stays"], ~changed),
        "n_changed": int(changed.sum()),
        "n_unchanged": int((~changed).sum()),
    }


def percentile_ranks(score: np.ndarray, window: np.ndarray, num_windows: int) -> np.ndarray:
    """Each node's rank within its window scaled to [0, 1] (1: the highest score; ties averaged;
    a window of one agent: 0.5)."""
    score, window = np.asarray(score, np.float64), np.asarray(window, np.int64)
    out = np.full(len(score), 0.5)
    order = np.argsort(window, kind="stable")
    bounds = np.searchsorted(window[order], np.arange(num_windows + 1))
    for w in range(num_windows):
        nodes = order[bounds[w] : bounds[w + 1]]
        if len(nodes) > 1:
            s = score[nodes]
            below = (s[:, None] > s[None, :]).sum(1) + 0.5 * ((s[:, None] == s[None, :]).sum(1) - 1)
            out[nodes] = below / (len(nodes) - 1)
    return out


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation (ties averaged); NaN with fewer than 3 pairs or no spread."""
    from scipy.stats import spearmanr

    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    keep = ~(np.isnan(a) | np.isnan(b))
    if keep.sum() < 3 or np.ptp(a[keep]) == 0 or np.ptp(b[keep]) == 0:
        return float("nan")
    return float(spearmanr(a[keep], b[keep]).statistic)


def explainer_agreement(
    score: np.ndarray, window: np.ndarray, removed: np.ndarray, model_effect: np.ndarray, world_cause: np.ndarray
) -> dict:
    """One explainer on one model: ``effect_rank`` (Spearman, over the interventions with a removed
    agent in view, of the removed agents' mean percentile rank and ``model_effect``) and
    ``world_auroc`` (mean per-window AUROC with ``world_cause`` nodes as positives, over windows
    that have one and a non-cause), with their counts. ``window``: each agent node's intervention
    (position in ``model_effect``); ``removed``: the node is an agent the intervention removes."""
    n = len(model_effect)
    window, removed = np.asarray(window, np.int64), np.asarray(removed, bool)
    ranks = percentile_ranks(score, window, n)
    counts = np.bincount(window[removed], minlength=n)
    mean_rank = np.where(
        counts > 0, np.bincount(window[removed], ranks[removed], minlength=n) / np.maximum(counts, 1), np.nan
    )
    auroc = window_auroc(np.asarray(score), np.asarray(world_cause, bool), window, n)
    return {
        "effect_rank": spearman(mean_rank, model_effect),
        "n_effect_rank": int((counts > 0).sum()),
        "world_auroc": float(np.nanmean(auroc)) if np.isfinite(auroc).any() else float("nan"),
        "n_world_auroc": int(np.isfinite(auroc).sum()),
    }
