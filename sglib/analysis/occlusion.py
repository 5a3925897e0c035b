"""Occlusion fidelity and contrastivity (paper, Conclusion:
Explanations, after Pope et al. 2019, "Explainability Methods for Graph Convolutional
Neural Networks"), for the spatial (SAGPool score) and temporal (LSTM-attn) attention of
paper, Explainability Analysis.

Fidelity: occluding what the explanation marks salient should hurt the prediction more
than occluding as much at random. On every validation sequence of a trained run:

- spatial, for k in :data:`OCCLUDED_AGENTS`: remove the k agent nodes of each frame with the highest
  SAGPool score (all agents of a frame with fewer than k), or as many agents drawn
  uniformly at random, with all their edges. The ego is never removed;
- temporal: replace the most attended frame (argmax of the temporal weights) by an
  ego-only graph (all its agents removed), or a frame drawn uniformly from the T frames;
- temporal, matched (``temporal_matched``): the most attended frame's agents against as
  many agents removed from another frame that holds at least that many (drawn uniformly),
  so the gap does not come from removing more agents; sequences without such a frame are
  left out (their count is the row's ``sequences``);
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

Intervals: 95% seeded percentile bootstrap over sequences (paired for gaps). This module
computes on a model and batches; :mod:`sglib.runs.explanation_report` runs it over saved runs.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch
from torch import Tensor

from sglib.data.batch import SequenceBatch, remove_nodes
from sglib.core.proximity import NUM_PROXIMITY
from sglib.core.stats import BOOTSTRAP, interval, resample
from sglib.learn.metrics import weighted_f1_rows

OCCLUDED_AGENTS = (1, 2, 3)  # k: agents occluded per frame
DRAWS = 5
CHUNK = 256  # sequences per forward pass
MEASURES = ("f1_drop", "prob_drop", "flip_rate")
ATTENTION_PROFILES = ("kept", "present")  # contrastivity profiles: attended agents, all agents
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


def top_agents(
    batch: SequenceBatch, key: Tensor, k: int | Tensor, among: Tensor | None = None, *, per_window: bool = False
) -> Tensor:
    """(N,) bool, on the CPU: in each graph (each window of T graphs with ``per_window``), the
    ``min(k, agents)`` agent nodes with the highest ``key`` (NaN lowest; ties: lower node id
    first); ``k`` is one number or one per graph or window, ``among`` restricts the
    candidates. The ego is never chosen. With a uniform random ``key`` this draws k agents
    per frame uniformly at random."""
    group = (batch.batch // batch.seq_len if per_window else batch.batch).cpu()
    agents = (~batch.is_ego.cpu() & (True if among is None else among.cpu())).nonzero().view(-1)
    score = torch.nan_to_num(key.cpu()[agents].float(), nan=-float("inf"))
    order = agents[torch.argsort(score, descending=True, stable=True)]
    order = order[torch.argsort(group[order], stable=True)]
    group = group[order]
    sizes = torch.bincount(group, minlength=batch.num_sequences if per_window else batch.num_graphs)
    rank = torch.arange(order.numel()) - (torch.cumsum(sizes, 0) - sizes)[group]
    limit = k.cpu()[group] if isinstance(k, Tensor) else k
    chosen = torch.zeros(batch.num_nodes, dtype=torch.bool)
    chosen[order[rank < limit]] = True
    return chosen


def frame_agents(batch: SequenceBatch, frames: Tensor) -> Tensor:
    """(N,) bool: every agent node of frame ``frames[s]`` of each sequence ``s``."""
    t = batch.batch % batch.seq_len
    return ~batch.is_ego & (t == frames[batch.batch // batch.seq_len])


def matched_frames(batch: SequenceBatch, attended: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
    """Random occlusion matched to the most attended frame's agent count: for each sequence,
    a frame other than ``attended`` drawn uniformly among those with at least as many
    agents, from which as many agents are removed (drawn uniformly). Returns the (N,) drop
    mask and a (S,) bool of the sequences that have such a frame (others drop nothing)."""
    t = batch.batch % batch.seq_len
    seq = batch.batch // batch.seq_len
    counts = torch.bincount(batch.batch[~batch.is_ego], minlength=batch.num_graphs).view(-1, batch.seq_len)
    wanted = counts.gather(1, attended.view(-1, 1))
    candidates = counts >= wanted
    candidates[torch.arange(batch.num_sequences), attended] = False
    valid = candidates.any(1)
    noise = torch.rand(candidates.shape, generator=generator).masked_fill(~candidates, -1.0)
    frame = noise.argmax(1)
    key = torch.rand(batch.num_nodes, generator=generator)
    k = torch.where(valid, wanted.view(-1), 0).repeat_interleave(batch.seq_len)
    return top_agents(batch, key, k, among=t == frame[seq]), valid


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
def run_occlusions(
    model,
    batches: Iterable[SequenceBatch],
    num_agent_classes: int,
    *,
    ks=OCCLUDED_AGENTS,
    draws: int = DRAWS,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Predictions of ``model`` on each batch before and after every occlusion.

    ``model(batch)`` returns ``(logits, out)`` with ``out.node_scores``, ``out.kept`` and
    ``out.temporal_weights`` (as :class:`~sglib.learn.modules.ActionPrediction`). Returns per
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
        attended = out.temporal_weights.argmax(1)
        matched = [matched_frames(batch, attended, g) for g in generators]
        conditions = {
            "spatial_salient": stack(outcome(top_agents(batch, out.node_scores, k)) for k in ks),
            "spatial_random": stack(stack(outcome(top_agents(batch, key, k)) for key in keys) for k in ks),
            "temporal_salient": stack([outcome(frame_agents(batch, attended))]),
            "temporal_random": stack([stack(outcome(frame_agents(batch, f)) for f in frames)]),
            "temporal_matched_random": stack([stack(outcome(drop) for drop, _ in matched)]),
        }
        add("temporal_matched_valid", torch.stack([valid for _, valid in matched]).all(0))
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
    sequence_axis = {
        "y_true": 0,
        "pred": 0,
        "probs": 0,
        "profile_kept": 0,
        "profile_present": 0,
        "temporal_matched_valid": 0,
    }
    result = {name: np.concatenate(v, axis=sequence_axis.get(name, -1)) for name, v in parts.items()}
    for name in ("pred", "prob", "removed"):
        result[f"temporal_matched_salient_{name}"] = result[f"temporal_salient_{name}"]
    return result


# -- fidelity ------------------------------------------------------------------------------


def _measures(o: dict, kind: str, row: int, idx: np.ndarray, num_classes: int) -> dict[str, dict[str, np.ndarray]]:
    """Each measure for salient and random occlusion, on the sequence resamples ``idx`` (B, S)."""
    y, pred, before = o["y_true"][idx], o["pred"][idx], o["probs"][np.arange(len(o["pred"])), o["pred"]][idx]
    f1 = weighted_f1_rows(y, pred, num_classes)
    out = {m: {} for m in MEASURES}
    for which in ("salient", "random"):
        p_pred, p_prob = o[f"{kind}_{which}_pred"][row], o[f"{kind}_{which}_prob"][row]
        if which == "salient":
            p_pred, p_prob = p_pred[None], p_prob[None]
        out["f1_drop"][which] = (f1 - weighted_f1_rows(y, p_pred[:, idx], num_classes)).mean(0)
        out["prob_drop"][which] = (before - p_prob[:, idx]).mean(-1).mean(0)
        out["flip_rate"][which] = (pred != p_pred[:, idx]).mean(-1).mean(0)
    for m in MEASURES:
        out[m]["gap"] = out[m]["salient"] - out[m]["random"]
    return out


def fidelity_rows(
    outcomes: dict[str, np.ndarray], num_classes: int, *, ks=OCCLUDED_AGENTS, n_boot: int = BOOTSTRAP, seed: int = 0
) -> list[dict]:
    """One row per (kind, k, measure): salient, random and gap with bootstrap intervals,
    and the mean agents removed per sequence by either occlusion."""
    rows = []
    kinds = [("spatial", list(ks)), ("temporal", [None])]
    if "temporal_matched_valid" in outcomes:
        kinds.append(("temporal_matched", [None]))
    for kind, levels in kinds:
        o = _matched_subset(outcomes) if kind == "temporal_matched" else outcomes
        n = len(o["y_true"])
        point_idx, boot_idx = np.arange(n)[None], resample(n, n_boot, seed)
        for row, k in enumerate(levels):
            point = _measures(o, kind, row, point_idx, num_classes)
            boot = _measures(o, kind, row, boot_idx, num_classes)
            removed = {w: float(o[f"{kind}_{w}_removed"][row].mean()) for w in ("salient", "random")}
            for m in MEASURES:
                entry = {
                    "kind": kind,
                    "k": k,
                    "measure": m,
                    "sequences": n,
                    "removed_salient": removed["salient"],
                    "removed_random": removed["random"],
                }
                for which in ("salient", "random", "gap"):
                    entry[which] = float(point[m][which][0])
                    entry[f"{which}_ci"] = list(interval(boot[m][which]))
                rows.append(entry)
    return rows


def _matched_subset(outcomes: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The outcomes of the sequences whose most attended frame has a matched random frame
    (Explanations, temporal fidelity with equal numbers of removed agents)."""
    valid = outcomes["temporal_matched_valid"]
    return {
        name: (value[valid] if name in ("y_true", "pred", "probs") else value[..., valid])
        for name, value in outcomes.items()
        if name in ("y_true", "pred", "probs") or name.startswith("temporal_matched_")
    }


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
    counts = (
        np.bincount(
            ((np.arange(b)[:, None] * num_classes + y_pred[idx]) * u + inverse[idx]).ravel(),
            minlength=b * num_classes * u,
        )
        .reshape(b, num_classes, u)
        .astype(np.float64)
    )
    sums = counts @ distance @ counts.transpose(0, 2, 1)
    per_class = counts.sum(2)
    multiplicity = (
        np.bincount((np.arange(b)[:, None] * s + idx).ravel(), minlength=b * s).reshape(b, s).astype(np.float64)
    )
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


def contrastivity(
    profiles: np.ndarray, y_pred: np.ndarray, num_classes: int, *, n_boot: int = BOOTSTRAP, seed: int = 0
) -> dict:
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
        return {
            **out,
            **{n: nan for n in ("between", "within", "excess")},
            **{f"{n}_ci": [nan, nan] for n in ("between", "within", "excess")},
            "matrix": np.full((num_classes, num_classes), nan),
            "pairs": np.zeros((num_classes, num_classes)),
        }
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
