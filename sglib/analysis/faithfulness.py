"""Explanation faithfulness without ground truth (GraphFramEx, Amara et al. 2022; GEF,
Agarwal et al. 2023), on the predictions of :func:`sglib.analysis.explainers.subset_predictions`:
the model on the full windows G, without the explanation S (G minus S) and on S alone (G_S).

Per window i, with y-hat the prediction on G (``model`` explanations, PyG's
``torch_geometric.explain.metric.fidelity``):

- fidelity+ = 1 - 1(y-hat(G minus S) = y-hat): removing S changes the prediction
  (higher = S was necessary);
- fidelity- = 1 - 1(y-hat(G_S) = y-hat): S alone does not reproduce it (lower = S suffices);
- with true labels y (``phenomenon``): |1(y-hat = y) - 1(y-hat(.) = y)| instead;
- characterization = (w+ + w-) / (w+ / fid+ + w- / (1 - fid-)) of the mean fidelities
  (PyG's ``characterization_score``, w+ = w- = 0.5): their harmonic mean, higher is better;
- unfaithfulness = 1 - exp(-KL) with KL the mean over windows of
  KL(p(G_S) || p(G)) of the class probabilities (PyG's ``unfaithfulness`` formula, with S
  kept as a hard subset rather than a soft feature mask; lower is better).

:func:`faithfulness_values` gives one model's figures; the report's intervals are over
training seeds (docs/statistics.md, issue 25).
"""

from __future__ import annotations

import numpy as np
import torch

MEASURES = ("fidelity_plus", "fidelity_minus", "characterization", "unfaithfulness")
_EPS = 1e-12


def fidelity_plus_minus(
    pred: np.ndarray, pred_complement: np.ndarray, pred_explanation: np.ndarray, y: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-window fidelity+ and fidelity- (B,) as 0/1 floats, from the predicted classes on
    G, G minus S and G_S; with labels ``y`` the phenomenon form."""
    pred, comp, expl = (np.asarray(a) for a in (pred, pred_complement, pred_explanation))
    if y is None:
        return (comp != pred).astype(np.float64), (expl != pred).astype(np.float64)
    y = np.asarray(y)
    right = (pred == y).astype(np.float64)
    return np.abs(right - (comp == y)), np.abs(right - (expl == y))


def characterization(fid_plus, fid_minus, pos_weight: float = 0.5, neg_weight: float = 0.5) -> np.ndarray:
    """PyG's characterization score of (arrays of) mean fidelities; 0 where fid+ = 0 or fid- = 1."""
    from torch_geometric.explain.metric import characterization_score

    plus = torch.as_tensor(np.asarray(fid_plus, dtype=np.float64))
    minus = torch.as_tensor(np.asarray(fid_minus, dtype=np.float64))
    return characterization_score(plus, minus, pos_weight, neg_weight).numpy()


def kl_divergence(probs: np.ndarray, probs_explanation: np.ndarray) -> np.ndarray:
    """(B,) KL(p(G_S) || p(G)), the per-window term of PyG's ``unfaithfulness``
    (``F.kl_div(p.log(), p_S)``)."""
    p = np.clip(np.asarray(probs, dtype=np.float64), _EPS, None)
    q = np.asarray(probs_explanation, dtype=np.float64)
    return np.where(q > 0, q * (np.log(np.clip(q, _EPS, None)) - np.log(p)), 0.0).sum(1)


def unfaithfulness(kl: np.ndarray) -> np.ndarray:
    """1 - exp(-mean KL) over the last axis of per-window ``kl``."""
    return 1.0 - np.exp(-np.asarray(kl, dtype=np.float64).mean(-1))


def per_window(
    probs: np.ndarray, probs_complement: np.ndarray, probs_explanation: np.ndarray, y: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Per-window fidelity+, fidelity- and KL (B,), from the class probabilities (B, C) on G,
    G minus S and G_S."""
    probs, comp, expl = (np.asarray(a, dtype=np.float64) for a in (probs, probs_complement, probs_explanation))
    plus, minus = fidelity_plus_minus(probs.argmax(1), comp.argmax(1), expl.argmax(1), y)
    return {"fidelity_plus": plus, "fidelity_minus": minus, "kl": kl_divergence(probs, expl)}


def faithfulness_values(
    probs: np.ndarray, probs_complement: np.ndarray, probs_explanation: np.ndarray, *, y: np.ndarray | None = None
) -> dict[str, float]:
    """Each of :data:`MEASURES` of one model over its B windows, from the class probabilities
    (B, C) on G, G minus S and G_S (``full``, ``complement``, ``explanation`` of
    :func:`~sglib.analysis.explainers.subset_predictions`), and ``windows`` (B). NaN without
    windows. Intervals come from the seeds (:mod:`sglib.analysis.evidence`)."""
    w = per_window(probs, probs_complement, probs_explanation, y)
    if not len(w["kl"]):
        return {**dict.fromkeys(MEASURES, float("nan")), "windows": 0}
    plus, minus = float(w["fidelity_plus"].mean()), float(w["fidelity_minus"].mean())
    return {
        "fidelity_plus": plus,
        "fidelity_minus": minus,
        "characterization": float(characterization(plus, minus)),
        "unfaithfulness": float(unfaithfulness(w["kl"])),
        "windows": int(len(w["kl"])),
    }
