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
:func:`interval`; tables with intervals: :func:`ci_table`; shared with :mod:`sglib.analysis.fidelity`). :func:`retrieve` lists one query's
nearest training scenes; :func:`register_cli` adds ``sglib retrieve``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import fields
from pathlib import Path
from typing import NamedTuple

import numpy as np

from sglib.core import paths
from sglib.runs import results
from sglib.core.atomic import atomic_path, write_json, write_text
from sglib.core.config import MODE_TITLES, MODES, DataConfig
from sglib.core.errors import InputError
from sglib.core.stats import BOOTSTRAP, CONFIDENCE, ci_table, interval, resample

KS = (1, 5, 10)
METRIC = "cosine"
VARIANTS = ("val->train", "val->val")
# -- scores ------------------------------------------------------------------------------

def cosine_distances(query: np.ndarray, gallery: np.ndarray) -> np.ndarray:
    """(Q, G) cosine distances ``1 - cos`` between the rows of ``query`` and ``gallery``."""
    def unit(a):
        a = np.asarray(a, dtype=np.float64)
        return a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)

    return 1.0 - unit(query) @ unit(gallery).T


def ranking_scores(distance: np.ndarray, query_labels: np.ndarray, gallery_labels: np.ndarray,
                   ks=KS, *, leave_one_out: bool = False) -> dict[str, np.ndarray]:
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


def summarise(scores: dict[str, np.ndarray], query_labels: np.ndarray, ks=KS, *,
              n_boot: int = BOOTSTRAP, seed: int = 0) -> dict:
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


def run_scores(run: str, ks=KS, *, n_boot: int = BOOTSTRAP, seed: int = 0) -> dict[str, dict]:
    """Both variants for one run, from its ``embeddings.npz`` only."""
    e = _embeddings(run)
    out = {}
    for variant in VARIANTS:
        gallery = "train" if variant == "val->train" else "val"
        distance = cosine_distances(e["val_embedding"], e[f"{gallery}_embedding"])
        scores = ranking_scores(distance, e["val_label"], e[f"{gallery}_label"], ks, leave_one_out=gallery == "val")
        out[variant] = summarise(scores, e["val_label"], ks, n_boot=n_boot, seed=seed)
    return out


def retrieval_table(runs: dict[str, str], ks=KS, *, n_boot: int = BOOTSTRAP, seed: int = 0) -> list[dict]:
    """Scores of PF, URL and both baselines (both variants), written to
    ``paper_results/explanations/retrieval.{json,csv}``; returns the rows.

    Recomputed on every call: it reads embeddings only and takes seconds.
    """
    rows = []
    for mode in (m for m in MODES if m in runs):
        for variant, scores in run_scores(runs[mode], ks, n_boot=n_boot, seed=seed).items():
            rows.append({"method": MODE_TITLES[mode], "mode": mode, "run": runs[mode], "variant": variant, "metric": METRIC, **scores})
    folder = explanations_dir()
    write_text(folder / "retrieval.csv", ci_table(rows, ("method", "variant", "metric", "queries"),
                                                  (*(f"p@{k}" for k in ks), "mAP", "macro_mAP", "chance")))
    write_json(folder / "retrieval.json", {"ks": list(ks), "metric": METRIC, "bootstrap": n_boot, "seed": seed,
                                           "confidence": CONFIDENCE, "rows": rows})
    return rows


def explanations_dir() -> Path:
    """paper_results/explanations/: fidelity, contrastivity and retrieval results."""
    return paths.results_dir() / "explanations"


# -- one query -----------------------------------------------------------------------------

class Scene(NamedTuple):
    """One sample window: dataset index, distance to the query, ego-action label of the next
    frame, video name and the frame numbers of its T frames."""

    window: int
    distance: float
    label: str
    video: str
    frames: tuple[int, ...]


def _embeddings(run: str) -> dict[str, np.ndarray]:
    path = results.run_dir(run) / "embeddings.npz"
    if not (results.run_dir(run) / results.MARKER).is_file() or not path.is_file():
        raise InputError(f"{results.run_dir(run)}: no complete run {run!r} with embeddings.npz; run notebooks 04-05 first")
    return results.load_arrays(run, "embeddings.npz")


def _data_config(run: str) -> DataConfig:
    data = results.load_config(run)["data"]
    return DataConfig(**{f.name: data[f.name] for f in fields(DataConfig) if f.name in data})


def image_root(run: str) -> Path:
    """The ROAD folder the run was trained on (its ``rgb-images/`` hold the frames)."""
    from sglib.data.dataset import dataset_root

    return dataset_root(_data_config(run))


def _windows(run: str):
    """The run's annotations and windows, checked against its saved embeddings."""
    from sglib.data.dataset import load_annotations
    from sglib.data.road import make_windows

    e = _embeddings(run)
    d = _data_config(run)
    ann, _ = load_annotations(d)
    windows = make_windows(ann, downsample=d.downsample, seq_len=d.seq_len, stride=d.stride)
    for part in ("train", "val"):
        index = e[f"{part}_index"]
        if len(index) and (index.max() >= len(windows) or not np.array_equal(windows.video[index], e[f"{part}_video"])):
            raise InputError(f"run {run!r}: its dataset changed since training (windows no longer match embeddings.npz)")
    return ann, windows, e


def _scene(ann, windows, window: int, distance: float) -> Scene:
    rows = windows.rows[window]
    return Scene(int(window), float(distance), str(ann.labels["av_action"][windows.label[window]]),
                 str(ann.videos[int(windows.video[window])]), tuple(int(f) for f in ann.frames.frame[rows]))


def _check_query(e: dict, query_index: int) -> None:
    n = len(e["val_index"])
    if not 0 <= query_index < n:
        raise InputError(f"query {query_index} out of range: the run has {n} validation sequences (0..{n - 1})")


def query_scene(run: str, query_index: int) -> Scene:
    """Validation sequence ``query_index`` (its position in the run's validation split)."""
    ann, windows, e = _windows(run)
    _check_query(e, query_index)
    return _scene(ann, windows, int(e["val_index"][query_index]), 0.0)


def retrieve(run: str, query_index: int, k: int = 5) -> list[Scene]:
    """The ``k`` training scenes nearest (cosine distance) to validation sequence
    ``query_index`` of ``run``, nearest first."""
    ann, windows, e = _windows(run)
    _check_query(e, query_index)
    gallery = len(e["train_index"])
    if not 1 <= k <= gallery:
        raise InputError(f"k must be in 1..{gallery} (the training scenes of run {run!r}), got {k}")
    distance = cosine_distances(e["val_embedding"][query_index : query_index + 1], e["train_embedding"])[0]
    nearest = np.argsort(distance, kind="stable")[:k]
    return [_scene(ann, windows, int(e["train_index"][j]), distance[j]) for j in nearest]


def choose_query(run: str, quantile: float = 0.5) -> int:
    """Validation position whose val->train AP sits at ``quantile`` of all queries' APs
    (0.5: a typical query; 1: the best), so examples are chosen by a criterion, not an id."""
    e = _embeddings(run)
    ap = ranking_scores(cosine_distances(e["val_embedding"], e["train_embedding"]), e["val_label"], e["train_label"], ks=(1,))["ap"]
    valid = np.flatnonzero(~np.isnan(ap))
    if not len(valid):
        raise LookupError(f"run {run!r}: no validation query has a relevant training scene")
    order = valid[np.argsort(ap[valid], kind="stable")]
    return int(order[int(round(quantile * (len(order) - 1)))])


# -- command line --------------------------------------------------------------------------

def _cmd_retrieve(args: argparse.Namespace) -> int:
    """The k training scenes nearest to one validation sequence (sglib.analysis.retrieval.retrieve)."""
    from sglib import session

    config = session.setup(args.profile)
    run = results.run_names(config).get(args.run, args.run)
    scenes = retrieve(run, args.query, args.k)
    query = query_scene(run, args.query)
    if args.figure:
        _save_figure(run, args.query, args.k, Path(args.figure))
    if args.json:
        print(json.dumps({"run": run, "metric": METRIC, "query": query._asdict(), "neighbours": [s._asdict() for s in scenes]}, indent=2))
    else:
        print(f"query  val #{args.query}: window {query.window}  {query.label}  {query.video}  frames {_frames(query)}")
        for rank, s in enumerate(scenes, 1):
            print(f"{rank:>5}  window {s.window}  d={s.distance:.4f}  {s.label}  {s.video}  frames {_frames(s)}")
    return 0


def _frames(scene: Scene) -> str:
    return ",".join(map(str, scene.frames))


def _save_figure(run: str, query: int, k: int, path: Path) -> None:
    suffix = path.suffix.lstrip(".").lower()
    if suffix not in ("png", "pdf", "svg"):
        raise InputError(f"{path}: unsupported figure format {suffix!r} (use .png, .pdf or .svg)")
    import matplotlib

    matplotlib.use("agg")
    import matplotlib.pyplot as plt

    from sglib.report.figures.explanations import retrieval_examples

    fig = retrieval_examples(run, query, k)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=suffix, dpi=150, bbox_inches="tight")
    plt.close(fig)


def register_cli(commands) -> None:
    """Add ``sglib retrieve`` to the CLI's subcommands."""
    parser = commands.add_parser("retrieve", help="training scenes nearest to a validation sequence in the embedding")
    parser.add_argument("--run", default="pf", metavar="RUN",
                        help="pf, url, baseline_aug, baseline_no_aug, pretrain, or a run folder name (default pf)")
    parser.add_argument("--query", type=int, required=True, metavar="N", help="position in the run's validation split")
    parser.add_argument("--k", type=int, default=5, metavar="K", help="neighbours to list (default 5)")
    parser.add_argument("--profile", choices=("paper", "smoke"), default=None,
                        help="results of this profile (default: SGLIB_PROFILE, else paper)")
    parser.add_argument("--figure", metavar="PATH", help="also draw the query's and the neighbours' last frames to PATH")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=_cmd_retrieve)
