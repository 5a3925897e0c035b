"""Quantitative explanation metrics: fidelity and contrastivity (paper, Conclusion:
Explanations, after Pope et al. 2019, "Explainability Methods for Graph Convolutional
Neural Networks"), for the spatial (SAGPool score) and temporal (LSTM-attn) attention of
paper, Explainability Analysis.

Fidelity: occluding what the explanation marks salient should hurt the prediction more
than occluding as much at random. On every validation sequence of a trained run:

- spatial, for k in :data:`KS`: remove the k agent nodes of each frame with the highest
  SAGPool score (all agents of a frame with fewer than k), or as many agents drawn
  uniformly at random, with all their edges. The ego is never removed;
- temporal: replace the most attended frame (argmax of the temporal weights) by an
  ego-only graph (all its agents removed), or a frame drawn uniformly from the T frames;
- measures, each "original minus occluded": ``f1_drop`` (support-weighted F1 against the
  labels), ``prob_drop`` (mean over sequences of the probability of the class predicted
  before occlusion) and ``flip_rate`` (share of sequences whose prediction changes);
- random occlusion is averaged over :data:`DRAWS` seeded draws; ``gap`` = salient -
  random; a faithful explanation has gap > 0.

Contrastivity: explanations of different predictions should differ. Each sequence's
binarised spatial attention (the agent nodes SAGPool kept, over its T frames) becomes a
profile b in {0,1}^(A x P): cell (a, p) is 1 when some kept agent has agent class a and
proximity p. With the Jaccard distance d(b, b') = 1 - |b & b'| / |b | b'|, and sequences
grouped by predicted class (sequences with an empty profile left out):

- D[c1, c2] = mean of d over pairs of sequences predicted c1 and c2 (on the diagonal:
  pairs of distinct sequences of one class);
- between = mean of d over all pairs with different predicted classes; within = over all
  pairs of distinct sequences with the same one; excess = between - within (> 0: the
  attention separates predictions beyond its spread inside a class).

The same is computed on the ``present`` profile (every agent, attended or not) as the
scene-content reference: kept-profile contrastivity no higher than it means the attention
adds no class-specific selection to what the scenes already contain.

Intervals: 95% seeded percentile bootstrap over sequences (paired for gaps). Results go to
``paper_results/explanations/`` (``fidelity.json`` last, as the cache marker; CSV tables;
per-sequence arrays and the D matrices in ``fidelity.npz``), recomputed only when a run's
cache key or a parameter changes, or with ``force``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable

import numpy as np
import torch
from torch import Tensor

from sglib.runs import results
from sglib.core.atomic import write_json, write_text
from sglib.data.batch import SequenceBatch, remove_nodes
from sglib.core.config import MODE_TITLES, MODES, Config, stable_hash
from sglib.core.errors import InputError
from sglib.core.proximity import NUM_PROXIMITY, PROXIMITY_CLASSES
from sglib.analysis.retrieval import explanations_dir
from sglib.core.stats import BOOTSTRAP, CONFIDENCE, ci_table, interval, resample

KS = (1, 2, 3)
DRAWS = 5
CHUNK = 256  # sequences per forward pass
MEASURES = ("f1_drop", "prob_drop", "flip_rate")
PROFILES = ("kept", "present")
FORMAT = 1
MAX_PROB_DIFFERENCE = 1e-4  # the checkpoint must reproduce the run's saved probabilities


# -- occlusion -----------------------------------------------------------------------------

def occlude(batch: SequenceBatch, drop: Tensor) -> SequenceBatch:
    """``batch`` without the nodes where ``drop`` is True and every edge touching them.

    Node ids are compacted in order, so nodes stay sorted by graph. Raises ValueError when
    ``drop`` marks an ego node (every graph keeps its ego).
    """
    if bool((drop & batch.is_ego).any()):
        raise ValueError("occlusion never removes the ego node")
    return remove_nodes(batch, drop)


def top_agents(batch: SequenceBatch, key: Tensor, k: int) -> Tensor:
    """(N,) bool: in each graph, the ``min(k, agents)`` agent nodes with the highest ``key``
    (ties: lower node id first). The ego is never chosen. With a uniform random ``key`` this
    draws k agents per frame uniformly at random."""
    agents = (~batch.is_ego).nonzero().view(-1)
    order = agents[torch.argsort(key[agents], descending=True, stable=True)]
    order = order[torch.argsort(batch.batch[order], stable=True)]
    graph = batch.batch[order]
    sizes = torch.bincount(graph, minlength=batch.num_graphs)
    rank = torch.arange(order.numel()) - (torch.cumsum(sizes, 0) - sizes)[graph]
    chosen = torch.zeros(batch.num_nodes, dtype=torch.bool)
    chosen[order[rank < k]] = True
    return chosen


def frame_agents(batch: SequenceBatch, frames: Tensor) -> Tensor:
    """(N,) bool: every agent node of frame ``frames[s]`` of each sequence ``s``."""
    t = batch.batch % batch.seq_len
    return ~batch.is_ego & (t == frames[batch.batch // batch.seq_len])


def attention_profiles(batch: SequenceBatch, nodes: Tensor, num_agent_classes: int) -> np.ndarray:
    """(B, A*P) bool: cell ``a*P + p`` is set when one of ``nodes`` of the sequence is an agent
    of class ``a`` (first set agent column of x) at proximity ``p``."""
    agent = batch.x[:, :num_agent_classes].argmax(1)
    cell = agent * NUM_PROXIMITY + batch.proximity
    chosen = nodes & ~batch.is_ego
    out = torch.zeros(batch.num_sequences, num_agent_classes * NUM_PROXIMITY, dtype=torch.bool)
    out[(batch.batch // batch.seq_len)[chosen], cell[chosen]] = True
    return out.numpy()


@torch.no_grad()
def run_occlusions(model, batches: Iterable[SequenceBatch], num_agent_classes: int, *, ks=KS,
                   draws: int = DRAWS, seed: int = 0) -> dict[str, np.ndarray]:
    """Predictions of ``model`` on each batch before and after every occlusion.

    ``model(batch)`` returns ``(logits, out)`` with ``out.node_scores``, ``out.kept`` and
    ``out.temporal_weights`` (as :class:`~sglib.learn.train.ActionPrediction`). Returns per
    sequence ``y_true``, ``pred``, ``probs``; for ``spatial`` (one row per k) and
    ``temporal`` (one row), ``<kind>_salient_{pred,prob,removed}`` (rows, S) and
    ``<kind>_random_{...}`` (rows, draws, S), where ``prob`` is the probability of the
    class predicted before occlusion and ``removed`` the agents removed; and the
    ``profile_kept`` / ``profile_present`` contrastivity profiles.
    """
    model.eval()
    generators = [torch.Generator().manual_seed(int(seed) * 1_000_003 + r) for r in range(draws)]
    parts: dict[str, list] = {}

    def add(name, value):
        parts.setdefault(name, []).append(np.asarray(value))

    for batch in batches:
        logits, out = model(batch)
        probs = torch.softmax(logits, 1)
        pred = probs.argmax(1)
        seq = torch.arange(batch.num_sequences)

        def outcome(drop):
            p = torch.softmax(model(occlude(batch, drop))[0], 1)
            removed = torch.bincount(batch.batch[drop] // batch.seq_len, minlength=batch.num_sequences)
            return p.argmax(1).numpy(), p[seq, pred].numpy(), removed.numpy()

        def stack(outcomes):
            return [np.stack(column) for column in zip(*outcomes)]

        keys = [torch.rand(batch.num_nodes, generator=g) for g in generators]
        frames = [torch.randint(batch.seq_len, (batch.num_sequences,), generator=g) for g in generators]
        conditions = {
            "spatial_salient": stack(outcome(top_agents(batch, out.node_scores, k)) for k in ks),
            "spatial_random": stack(stack(outcome(top_agents(batch, key, k)) for key in keys) for k in ks),
            "temporal_salient": stack([outcome(frame_agents(batch, out.temporal_weights.argmax(1)))]),
            "temporal_random": stack([stack(outcome(frame_agents(batch, f)) for f in frames)]),
        }
        for name, (c_pred, c_prob, c_removed) in conditions.items():
            add(f"{name}_pred", c_pred)
            add(f"{name}_prob", c_prob)
            add(f"{name}_removed", c_removed)
        kept = torch.zeros(batch.num_nodes, dtype=torch.bool)
        kept[out.kept] = True
        add("profile_kept", attention_profiles(batch, kept, num_agent_classes))
        add("profile_present", attention_profiles(batch, torch.ones_like(kept), num_agent_classes))
        add("y_true", batch.y)
        add("pred", pred)
        add("probs", probs)
    sequence_axis = {"y_true": 0, "pred": 0, "probs": 0, "profile_kept": 0, "profile_present": 0}
    return {name: np.concatenate(v, axis=sequence_axis.get(name, -1)) for name, v in parts.items()}


# -- fidelity ------------------------------------------------------------------------------

def weighted_f1(y_true: np.ndarray, y_pred: np.ndarray, num_classes: int) -> np.ndarray:
    """Support-weighted F1 (as :func:`sglib.learn.metrics.f1_scores`) of each row of ``(..., S)``
    label and prediction arrays, vectorised over the leading axes."""
    y_true, y_pred = np.broadcast_arrays(np.asarray(y_true), np.asarray(y_pred))
    lead = y_true.shape[:-1]
    rows = int(np.prod(lead))
    flat = (np.arange(rows)[:, None] * num_classes + y_true.reshape(rows, -1)) * num_classes + y_pred.reshape(rows, -1)
    counts = np.bincount(flat.ravel(), minlength=rows * num_classes**2).reshape(rows, num_classes, num_classes)
    tp = np.diagonal(counts, axis1=1, axis2=2).astype(np.float64)
    support = counts.sum(2)
    denom = support + counts.sum(1)
    f1 = np.divide(2 * tp, denom, out=np.zeros_like(tp), where=denom > 0)
    total = support.sum(1)
    return np.divide((f1 * support).sum(1), total, out=np.zeros(rows), where=total > 0).reshape(lead)


def _measures(o: dict, kind: str, row: int, idx: np.ndarray, num_classes: int) -> dict[str, dict[str, np.ndarray]]:
    """Each measure for salient and random occlusion, on the sequence resamples ``idx`` (B, S)."""
    y, pred, before = o["y_true"][idx], o["pred"][idx], o["probs"][np.arange(len(o["pred"])), o["pred"]][idx]
    f1 = weighted_f1(y, pred, num_classes)
    out = {m: {} for m in MEASURES}
    for which in ("salient", "random"):
        p_pred, p_prob = o[f"{kind}_{which}_pred"][row], o[f"{kind}_{which}_prob"][row]
        if which == "salient":
            p_pred, p_prob = p_pred[None], p_prob[None]
        out["f1_drop"][which] = (f1 - weighted_f1(y, p_pred[:, idx], num_classes)).mean(0)
        out["prob_drop"][which] = (before - p_prob[:, idx]).mean(-1).mean(0)
        out["flip_rate"][which] = (pred != p_pred[:, idx]).mean(-1).mean(0)
    for m in MEASURES:
        out[m]["gap"] = out[m]["salient"] - out[m]["random"]
    return out


def fidelity_rows(outcomes: dict[str, np.ndarray], num_classes: int, *, ks=KS, n_boot: int = BOOTSTRAP,
                  seed: int = 0) -> list[dict]:
    """One row per (kind, k, measure): salient, random and gap with bootstrap intervals,
    and the mean agents removed per sequence by either occlusion."""
    n = len(outcomes["y_true"])
    point_idx, boot_idx = np.arange(n)[None], resample(n, n_boot, seed)
    rows = []
    for kind, levels in (("spatial", list(ks)), ("temporal", [None])):
        for row, k in enumerate(levels):
            point = _measures(outcomes, kind, row, point_idx, num_classes)
            boot = _measures(outcomes, kind, row, boot_idx, num_classes)
            removed = {w: float(outcomes[f"{kind}_{w}_removed"][row].mean()) for w in ("salient", "random")}
            for m in MEASURES:
                entry = {"kind": kind, "k": k, "measure": m, "sequences": n,
                         "removed_salient": removed["salient"], "removed_random": removed["random"]}
                for which in ("salient", "random", "gap"):
                    entry[which] = float(point[m][which][0])
                    entry[f"{which}_ci"] = list(interval(boot[m][which]))
                rows.append(entry)
    return rows


# -- contrastivity -------------------------------------------------------------------------

def jaccard_distances(profiles: np.ndarray) -> np.ndarray:
    """(U, U) Jaccard distances between non-empty boolean rows."""
    p = np.asarray(profiles, dtype=np.float64)
    inter = p @ p.T
    size = p.sum(1)
    return 1.0 - inter / (size[:, None] + size[None, :] - inter)


def _pair_means(idx: np.ndarray, inverse: np.ndarray, distance: np.ndarray, y_pred: np.ndarray, num_classes: int):
    """Summed distances and pair counts per class pair on the resamples ``idx`` (B, S):
    ``(B, C, C)`` each, pairs of draws of one sequence left out."""
    b, s, u = idx.shape[0], len(y_pred), distance.shape[0]
    counts = np.bincount(((np.arange(b)[:, None] * num_classes + y_pred[idx]) * u + inverse[idx]).ravel(),
                         minlength=b * num_classes * u).reshape(b, num_classes, u).astype(np.float64)
    sums = counts @ distance @ counts.transpose(0, 2, 1)
    per_class = counts.sum(2)
    multiplicity = np.bincount((np.arange(b)[:, None] * s + idx).ravel(), minlength=b * s).reshape(b, s).astype(np.float64)
    same = (multiplicity**2) @ np.eye(num_classes)[y_pred]
    pairs = per_class[:, :, None] * per_class[:, None, :] - same[:, :, None] * np.eye(num_classes)
    return sums, pairs


def _summaries(sums: np.ndarray, pairs: np.ndarray) -> dict[str, np.ndarray]:
    eye = np.eye(sums.shape[1], dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        between = sums[:, ~eye].sum(1) / pairs[:, ~eye].sum(1)
        within = sums[:, eye].sum(1) / pairs[:, eye].sum(1)
        matrix = sums / pairs
    return {"between": between, "within": within, "excess": between - within, "matrix": matrix}


def contrastivity(profiles: np.ndarray, y_pred: np.ndarray, num_classes: int, *, n_boot: int = BOOTSTRAP,
                  seed: int = 0) -> dict:
    """Between-, within-class and excess Jaccard distance of the binary ``profiles`` (S, M)
    grouped by ``y_pred`` (module docstring), with bootstrap intervals over sequences, and
    the class-pair matrix ``D`` (NaN where a pair has no sequences)."""
    profiles = np.asarray(profiles, dtype=bool)
    used = profiles.any(1)
    unique, inverse = np.unique(profiles[used], axis=0, return_inverse=True)
    y = np.asarray(y_pred)[used]
    out = {"sequences": int(used.sum()), "empty_profiles": int((~used).sum())}
    if not used.any():
        nan = float("nan")
        return {**out, **{n: nan for n in ("between", "within", "excess")},
                **{f"{n}_ci": [nan, nan] for n in ("between", "within", "excess")},
                "matrix": np.full((num_classes, num_classes), nan), "pairs": np.zeros((num_classes, num_classes))}
    distance = jaccard_distances(unique)
    inverse = inverse.reshape(-1)
    sums, pairs = _pair_means(np.arange(len(y))[None], inverse, distance, y, num_classes)
    point = _summaries(sums, pairs)
    boot = _summaries(*_pair_means(resample(len(y), n_boot, seed), inverse, distance, y, num_classes))
    for name in ("between", "within", "excess"):
        out[name] = float(point[name][0])
        out[f"{name}_ci"] = list(interval(boot[name]))
    out["matrix"], out["pairs"] = point["matrix"][0], pairs[0]
    return out


# -- cached report -------------------------------------------------------------------------

def _load_model(run: str):
    from sglib.learn.train import ActionPrediction

    path = results.run_dir(run) / "model.ckpt"
    if not (results.run_dir(run) / results.MARKER).is_file() or not path.is_file():
        raise InputError(f"{results.run_dir(run)}: no complete run {run!r} with model.ckpt; run notebook 05 first")
    return ActionPrediction.load_from_checkpoint(path, map_location="cpu").eval()


def _cells(dataset) -> list[str]:
    return [f"{a}/{p}" for a in dataset.ann.labels["agent"] for p in PROXIMITY_CLASSES]


def _num_agent_classes(dataset) -> int:
    names = dataset.store.feature_names
    count = sum(n.startswith("agent:") for n in names)
    if names[:count] != [f"agent:{a}" for a in dataset.ann.labels["agent"]]:
        raise InputError("node features do not start with the agent classes; rebuild the graph cache")
    return count


def explanation_report(config: Config, dataset, runs: dict[str, str], *, ks=KS, draws: int = DRAWS,
                       n_boot: int = BOOTSTRAP, force: bool = False) -> dict:
    """Fidelity and contrastivity of PF, URL and both baselines (those of :data:`MODES` in
    ``runs``) on their validation sequences; cached in paper_results/explanations/."""
    modes = [m for m in MODES if m in runs]
    params = {"ks": list(ks), "draws": draws, "bootstrap": n_boot, "confidence": CONFIDENCE, "seed": config.seed}
    key = stable_hash({"runs": {m: [runs[m], _run_key(runs[m])] for m in modes}, "params": params, "format": FORMAT})
    folder = explanations_dir()
    marker = folder / "fidelity.json"
    if not force and marker.is_file():
        cached = json.loads(marker.read_text())
        if cached.get("key") == key and (folder / "fidelity.npz").is_file():
            return cached
    num_classes, num_agents = len(dataset.class_names), _num_agent_classes(dataset)
    report = {"key": key, "params": params, "runs": {m: runs[m] for m in modes}, "classes": dataset.class_names,
              "cells": _cells(dataset), "fidelity": [], "contrastivity": [], "checks": {}}
    arrays = {}
    for mode in modes:
        run = runs[mode]
        saved = results.load_arrays(run, "predictions.npz")
        index = saved["index"]
        if not np.array_equal(dataset.labels[index].numpy(), saved["y_true"]):
            raise InputError(f"run {run!r}: the dataset changed since training (labels differ from predictions.npz)")
        model = _load_model(run)
        batches = (dataset.collate(index[i : i + CHUNK]) for i in range(0, len(index), CHUNK))
        outcomes = run_occlusions(model, batches, num_agents, ks=ks, draws=draws, seed=config.seed)
        difference = float(np.abs(outcomes["probs"] - saved["probs"]).max())
        if difference > MAX_PROB_DIFFERENCE:
            raise InputError(f"run {run!r}: model.ckpt does not reproduce predictions.npz (probabilities differ by {difference:.2g})")
        report["checks"][mode] = {"max_prob_difference_to_saved": difference}
        for row in fidelity_rows(outcomes, num_classes, ks=ks, n_boot=n_boot, seed=config.seed):
            report["fidelity"].append({"method": MODE_TITLES[mode], "mode": mode, **row})
        for profile in PROFILES:
            c = contrastivity(outcomes[f"profile_{profile}"], outcomes["pred"], num_classes, n_boot=n_boot, seed=config.seed)
            arrays[f"{mode}_{profile}_matrix"], arrays[f"{mode}_{profile}_pairs"] = c.pop("matrix"), c.pop("pairs")
            report["contrastivity"].append({"method": MODE_TITLES[mode], "mode": mode, "profile": profile, **c})
        arrays.update({f"{mode}_{name}": value for name, value in outcomes.items()})
    results.save_arrays(folder / "fidelity.npz", **arrays)
    write_text(folder / "fidelity.csv", ci_table(report["fidelity"], ("method", "kind", "k", "measure", "sequences",
                                                                    "removed_salient", "removed_random"), ("salient", "random", "gap")))
    write_text(folder / "contrastivity.csv", ci_table(report["contrastivity"], ("method", "profile", "sequences", "empty_profiles"),
                                                    ("between", "within", "excess")))
    report = _json_safe(report)
    write_json(marker, report)
    return report


def contrastivity_matrices(report: dict, profile: str = "kept") -> dict[str, np.ndarray]:
    """The class-pair matrices D of a report, by mode (from ``fidelity.npz``)."""
    with np.load(explanations_dir() / "fidelity.npz") as data:
        return {m: data[f"{m}_{profile}_matrix"] for m in MODES if m in report["runs"]}


def _run_key(run: str) -> str:
    if not (results.run_dir(run) / results.MARKER).is_file():
        raise InputError(f"{results.run_dir(run)}: missing run {run!r}; run notebooks 04-05 first")
    return results.load_config(run)["key"]


def _json_safe(obj):
    """NaN -> None (JSON has no NaN), recursively."""
    if isinstance(obj, float):
        return None if obj != obj else obj
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_json_safe(v) for v in obj]
    return obj
