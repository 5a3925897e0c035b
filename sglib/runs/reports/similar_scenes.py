"""Similar-scene retrieval over saved runs (paper, Similarity Retrieval): the scores of
:mod:`sglib.analysis.retrieval` for each run's embeddings, and one validation query's nearest
training scenes (``sglib retrieve``), read from ``embeddings.npz`` and the run's dataset.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from sglib.analysis.evidence import seed_comparison
from sglib.analysis.families import NEIGHBOURS
from sglib.analysis.retrieval import (
    CUTOFFS,
    METRIC,
    VARIANTS,
    cosine_distances,
    precision_at,
    ranking_scores,
    summarise,
)
from sglib.core.config import MODE_TITLES, MODES
from sglib.core.errors import InputError
from sglib.core.stats import BOOTSTRAP
from sglib.data.dataset import dataset_location, load_annotations
from sglib.data.windows import make_windows
from sglib.runs.store.results import EMBEDDINGS, ResultsStore


def run_scores(store: ResultsStore, run: str, ks=CUTOFFS, *, n_boot: int = BOOTSTRAP, seed: int = 0) -> dict[str, dict]:
    """Both variants for one run, from its ``embeddings.npz`` only."""
    e = _embeddings(store, run)
    out = {}
    for variant in VARIANTS:
        gallery = "train" if variant == "val->train" else "val"
        distance = cosine_distances(e["val_embedding"], e[f"{gallery}_embedding"])
        scores = ranking_scores(distance, e["val_label"], e[f"{gallery}_label"], ks, leave_one_out=gallery == "val")
        out[variant] = summarise(scores, e["val_label"], ks, n_boot=n_boot, seed=seed)
    return out


def retrieval_table(
    store: ResultsStore, runs: dict[str, str], ks=CUTOFFS, *, n_boot: int = BOOTSTRAP, seed: int = 0
) -> list[dict]:
    """Scores of PF, URL and both baselines (both variants), one row each (written by
    :func:`sglib.report.explanation_tables.write_retrieval_table`). Recomputed on every call: it reads
    embeddings only and takes seconds."""
    rows = []
    for mode in (m for m in MODES if m in runs):
        for variant, scores in run_scores(store, runs[mode], ks, n_boot=n_boot, seed=seed).items():
            rows.append(
                {
                    "method": MODE_TITLES[mode],
                    "mode": mode,
                    "run": runs[mode],
                    "variant": variant,
                    "metric": METRIC,
                    **scores,
                }
            )
    return rows


def neighbour_comparisons(store: ResultsStore, runs: dict[str, tuple[str, ...]], k: int = NEIGHBOURS) -> dict:
    """Per method, seed by seed: the share of a validation window's ``k`` nearest training
    windows (cosine, in the 20-d embedding) that share its next action, against chance (the
    share of training windows with that action); (mode, "chance", "") -> the seed comparison
    the family ``embedding_neighbours`` decides (:mod:`sglib.analysis.families`). A method with a
    run of fewer than ``k`` training windows (a small test fixture) is not compared."""
    out = {}
    for mode, names in runs.items():
        shares, chance = [], []
        embeddings = [_embeddings(store, name) for name in names]
        if any(len(e["train_label"]) < k for e in embeddings):
            continue
        for e in embeddings:
            scores = precision_at(
                cosine_distances(e["val_embedding"], e["train_embedding"]), e["val_label"], e["train_label"], k
            )
            valid = scores["relevant"] > 0
            shares.append(float(scores["precision"][valid].mean()))
            chance.append(float(scores["chance"][valid].mean()))
        out[(mode, "chance", "")] = seed_comparison(shares, chance)
    return out


class Scene(NamedTuple):
    """One sample window: dataset index, distance to the query, ego-action label of the next
    frame, video name and the frame numbers of its T frames."""

    window: int
    distance: float
    label: str
    video: str
    frames: tuple[int, ...]


def _embeddings(store: ResultsStore, run: str) -> dict[str, np.ndarray]:
    if not store.has_run(run) or not (store.run_dir(run) / EMBEDDINGS).is_file():
        raise InputError(
            f"{store.run_dir(run)}: no complete run {run!r} with embeddings.npz; train it first (sglib reproduce)"
        )
    return store.load_arrays(run, EMBEDDINGS)


def image_root(store: ResultsStore, run: str) -> Path:
    """The ROAD folder the run was trained on (its ``rgb-images/`` hold the frames); found
    from the run's saved config, never built."""
    return dataset_location(store.load_data_config(run), store.cache)


def _windows(store: ResultsStore, run: str):
    """The run's annotations and windows, checked against its saved embeddings."""
    e = _embeddings(store, run)
    d = store.load_data_config(run)
    ann, _ = load_annotations(d, store.cache)
    windows = make_windows(ann, downsample=d.downsample, seq_len=d.seq_len, stride=d.stride)
    for part in ("train", "val"):
        index = e[f"{part}_index"]
        if len(index) and (index.max() >= len(windows) or not np.array_equal(windows.video[index], e[f"{part}_video"])):
            raise InputError(
                f"run {run!r}: its dataset changed since training (windows no longer match embeddings.npz)"
            )
    return ann, windows, e


def _scene(ann, windows, window: int, distance: float) -> Scene:
    rows = windows.rows[window]
    return Scene(
        int(window),
        float(distance),
        str(ann.labels["av_action"][windows.label[window]]),
        str(ann.videos[int(windows.video[window])]),
        tuple(int(f) for f in ann.frames.frame[rows]),
    )


def _check_query(e: dict, query_index: int) -> None:
    n = len(e["val_index"])
    if not 0 <= query_index < n:
        raise InputError(f"query {query_index} out of range: the run has {n} validation sequences (0..{n - 1})")


def query_scene(store: ResultsStore, run: str, query_index: int) -> Scene:
    """Validation sequence ``query_index`` (its position in the run's validation split)."""
    ann, windows, e = _windows(store, run)
    _check_query(e, query_index)
    return _scene(ann, windows, int(e["val_index"][query_index]), 0.0)


def retrieve(store: ResultsStore, run: str, query_index: int, k: int = 5) -> list[Scene]:
    """The ``k`` training scenes nearest (cosine distance) to validation sequence
    ``query_index`` of ``run``, nearest first."""
    ann, windows, e = _windows(store, run)
    _check_query(e, query_index)
    gallery = len(e["train_index"])
    if not 1 <= k <= gallery:
        raise InputError(f"k must be in 1..{gallery} (the training scenes of run {run!r}), got {k}")
    distance = cosine_distances(e["val_embedding"][query_index : query_index + 1], e["train_embedding"])[0]
    nearest = np.argsort(distance, kind="stable")[:k]
    return [_scene(ann, windows, int(e["train_index"][j]), distance[j]) for j in nearest]


def choose_query(store: ResultsStore, run: str, quantile: float = 0.5) -> int:
    """Validation position whose val->train AP sits at ``quantile`` of all queries' APs
    (0.5: a typical query; 1: the best), so examples are chosen by a criterion, not an id."""
    e = _embeddings(store, run)
    ap = ranking_scores(
        cosine_distances(e["val_embedding"], e["train_embedding"]), e["val_label"], e["train_label"], ks=(1,)
    )["ap"]
    valid = np.flatnonzero(~np.isnan(ap))
    if not len(valid):
        raise LookupError(f"run {run!r}: no validation query has a relevant training scene")
    order = valid[np.argsort(ap[valid], kind="stable")]
    return int(order[int(round(quantile * (len(order) - 1)))])
