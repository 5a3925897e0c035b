"""Similar-scene retrieval in the 20-d spatio-temporal embedding, measured (paper, Similarity
Retrieval; Conclusion).

The paper shows retrieval only qualitatively (UMAP). Here it is scored by the ego-action
label, from a run's ``embeddings.npz`` only:

- distance: cosine distance ``1 - <a, b> / (|a| |b|)`` between context vectors g;
- ranking: gallery items by ascending distance, ties broken by gallery order (stable);
- ``val->train``: queries = validation embeddings, gallery = training embeddings of the
  same run; ``val->val``: leave-one-out within the validation set (the query is removed);
- relevant = same ego-action label as the query. Queries with no relevant item in the
  gallery are left out of every score (their count is reported);
- precision@k = (relevant items among the first k) / k;
- AP = mean over the query's relevant items of the precision at each one's rank; mAP =
  mean AP over queries, macro mAP = mean over labels of their queries' mean AP (its
  bootstrap resamples queries within each label);
- chance = mean over queries of the share of relevant items in the gallery (a random
  ranking's expected precision@k).

Confidence intervals are seeded percentile bootstraps over queries (:func:`resample`,
:func:`interval`; shared with :mod:`sglib.analysis.occlusion`). This module computes on
arrays; :mod:`sglib.runs.reports.similar_scenes` scores saved runs and lists one query's nearest
training scenes (``sglib retrieve``).
"""

from __future__ import annotations


import numpy as np

from sglib.core.errors import InputError
from sglib.core.stats import BOOTSTRAP, interval, resample

CUTOFFS = (1, 5, 10)  # k of precision@k
METRIC = "cosine"
VARIANTS = ("val->train", "val->val")
# -- scores ------------------------------------------------------------------------------


def cosine_distances(query: np.ndarray, gallery: np.ndarray) -> np.ndarray:
    """(Q, G) cosine distances ``1 - cos`` between the rows of ``query`` and ``gallery``."""

    def unit(a):
        a = np.asarray(a, dtype=np.float64)
        return a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)

    return 1.0 - unit(query) @ unit(gallery).T


def ranking_scores(
    distance: np.ndarray,
    query_labels: np.ndarray,
    gallery_labels: np.ndarray,
    ks=CUTOFFS,
    *,
    leave_one_out: bool = False,
) -> dict[str, np.ndarray]:
    """Per-query precision@k ``(Q, len(ks))``, average precision ``(Q,)``, relevant count
    ``(Q,)`` and chance ``(Q,)``. With ``leave_one_out`` the gallery is the query set and
    query ``i`` is not its own neighbour (item ``i`` is removed from row ``i``)."""
    distance = np.array(distance, dtype=np.float64)
    q, g = distance.shape
    relevant = np.asarray(query_labels)[:, None] == np.asarray(gallery_labels)[None, :]
    size = g
    if leave_one_out:
        if q != g:
            raise ValueError("leave-one-out needs the query set as gallery")
        np.fill_diagonal(distance, np.inf)
        np.fill_diagonal(relevant, False)
        size = g - 1
    if max(ks) > size:
        raise InputError(f"k = {max(ks)} exceeds the gallery of {size} scenes")
    order = np.argsort(distance, axis=1, kind="stable")
    hits = np.take_along_axis(relevant, order, axis=1)
    cumulative = np.cumsum(hits, axis=1)
    count = cumulative[:, -1]
    precision = np.stack([cumulative[:, k - 1] / k for k in ks], axis=1)
    at_rank = cumulative / np.arange(1, g + 1)
    ap = np.divide((at_rank * hits).sum(1), count, out=np.full(q, np.nan), where=count > 0)
    return {"precision": precision, "ap": ap, "relevant": count, "chance": count / size}


def precision_at(distance: np.ndarray, query_labels: np.ndarray, gallery_labels: np.ndarray, k: int) -> dict:
    """Per-query precision@k ``(Q,)``, relevant count ``(Q,)`` and chance ``(Q,)``: the values of
    :func:`ranking_scores` for one ``k`` without sorting whole rows. The first ``k`` of the stable
    ranking are the items nearer than the k-th smallest distance, then the items at that distance in
    gallery order, so a partial partition gives exactly the ranking's ties (finite distances)."""
    distance = np.asarray(distance, dtype=np.float64)
    size = distance.shape[1]
    if k > size:
        raise InputError(f"k = {k} exceeds the gallery of {size} scenes")
    relevant = np.asarray(query_labels)[:, None] == np.asarray(gallery_labels)[None, :]
    kth = np.partition(distance, k - 1, axis=1)[:, k - 1 : k]
    nearer, level = distance < kth, distance == kth
    room = k - nearer.sum(1, keepdims=True)
    first = nearer | (level & (np.cumsum(level, axis=1) <= room))
    count = relevant.sum(1)
    return {"precision": (first & relevant).sum(1) / k, "relevant": count, "chance": count / size}


def summarise(
    scores: dict[str, np.ndarray], query_labels: np.ndarray, ks=CUTOFFS, *, n_boot: int = BOOTSTRAP, seed: int = 0
) -> dict:
    """Means over the queries that have a relevant item, with bootstrap intervals."""
    valid = scores["relevant"] > 0
    labels = np.asarray(query_labels)[valid]
    values = {f"p@{k}": scores["precision"][valid, i] for i, k in enumerate(ks)}
    values["mAP"] = scores["ap"][valid]
    values["chance"] = scores["chance"][valid]
    out = {"queries": int(valid.sum()), "queries_without_relevant": int((~valid).sum())}
    if not valid.any():
        return {**out, **{name: None for name in (*values, "macro_mAP")}}
    idx = resample(len(labels), n_boot, seed)
    for name, v in values.items():
        out[name] = float(v.mean())
        out[f"{name}_ci"] = list(interval(v[idx].mean(1)))
    # macro mAP: a bootstrap stratified by label, so every label stays in every resample
    rng = np.random.default_rng(seed)
    per_class = [values["mAP"][labels == c] for c in np.unique(labels)]
    out["macro_mAP"] = float(np.mean([v.mean() for v in per_class]))
    boot = np.mean([v[rng.integers(0, len(v), size=(n_boot, len(v)))].mean(1) for v in per_class], axis=0)
    out["macro_mAP_ci"] = list(interval(boot))
    return out
