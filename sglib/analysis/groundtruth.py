"""Explanations scored against ground-truth causes (issue "Does the attention explain?";
issue 25, item 5: against the action the causes drive).

A frame's causes are the boxes that drive an ego action; its decoys are boxes made to look
important (e.g. near) that do not. They come as
``{video: {frame_key: {"causes": [box ids], "decoys": [box ids], "action": name}}}`` (the
``causes.json`` sidecar of a generated dataset, read by ``sglib.synth.causes.load_causes``;
``action``, present inside a cue interval, names the ego action those causes drive), with
``frame_key`` the ROAD frame number as a string; or as one ``{"causes", "decoys"}`` set of
box ids per window (``sglib.synth.causes.window_causes`` makes them: the union over the
window's frames, the causes only over frames whose action is the one asked for).
:func:`node_keys` names every agent node of a collated batch (video, frame key, box id)
and :func:`label_nodes` / :func:`label_nodes_by_window` turn either form into per-node
cause and decoy flags.

Metrics, per window, over its agent nodes (all T frames; the ego is never scored), on
windows with at least one cause:

- ``auroc``: area under the ROC curve of the scores with the causes as positives and every
  other agent node as negatives (PyG's ``groundtruth_metrics``; ties count one half).
  Undefined (NaN) when every agent node is a cause: such windows are counted
  (``windows_undefined``), not dropped silently;
- ``precision@k``: share of causes among the window's top ``min(k, agents)`` nodes; ties at
  the cut are shared out, i.e. the expected value under random tie-breaking;
- ``decoy_first``: 1 when some decoy outranks every cause (the top-scored node among causes
  and decoys is a decoy), expected value under random tie-breaking; only on windows with
  at least one decoy.

:func:`groundtruth_summary` gives one model's means over windows and the window counts; the
intervals are over training seeds (:mod:`sglib.analysis.evidence`, docs/statistics.md).
Pure functions on arrays, except :func:`node_keys`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

KS = (1, 3)
METRICS = ("auroc", *(f"precision@{k}" for k in KS), "decoy_first")


# -- node provenance and labels ---------------------------------------------------------------


def node_keys(dataset, indices) -> dict[str, np.ndarray]:
    """Every agent node of ``dataset.collate(indices)``, in collation order (the order of
    :class:`~sglib.analysis.explainers.NodeScores`): ``window`` (position in ``indices``),
    ``frame`` (t), ``video``, ``frame_key`` (frame number as a string), ``box_id`` and
    ``box_row`` (BoxTable row)."""
    from sglib.analysis.explainers import node_box_rows

    indices = np.asarray(indices, dtype=np.int64)
    store, ann = dataset.store, dataset.ann
    graphs = dataset.frames[torch.as_tensor(indices)].reshape(-1)
    sizes = (store.node_ptr[graphs + 1] - store.node_ptr[graphs]).numpy()
    node_graph = np.repeat(np.arange(len(graphs)), sizes)
    box_row = node_box_rows(dataset, indices).numpy()
    agent = box_row >= 0
    node_graph, box_row = node_graph[agent], box_row[agent]
    frame_row = store.frame_row.numpy()[graphs.numpy()][node_graph]
    t = int(dataset.frames.shape[1])
    videos = np.asarray(ann.videos, dtype=object)
    return {
        "window": node_graph // t,
        "frame": node_graph % t,
        "video": videos[ann.frames.video[frame_row]],
        "frame_key": np.asarray([str(int(f)) for f in ann.frames.frame[frame_row]], dtype=object),
        "box_id": np.asarray(ann.boxes.box_id, dtype=object)[box_row],
        "box_row": box_row,
    }


def label_nodes(
    video: np.ndarray, frame_key: np.ndarray, box_id: np.ndarray, causes: Mapping
) -> tuple[np.ndarray, np.ndarray]:
    """``(cause, decoy)`` bool flags of nodes named by ``video``, ``frame_key``, ``box_id``
    (arrays of one length) from a per-frame ``causes`` dict; frames it lacks have neither."""
    cause, decoy = np.zeros(len(box_id), dtype=bool), np.zeros(len(box_id), dtype=bool)
    for i, (v, f, b) in enumerate(zip(video, frame_key, box_id)):
        entry = causes.get(v, {}).get(str(f))
        if entry:
            cause[i] = b in entry.get("causes", ())
            decoy[i] = b in entry.get("decoys", ())
    if bool((cause & decoy).any()):
        raise ValueError("a box is both a cause and a decoy of one frame")
    return cause, decoy


def label_nodes_by_window(
    window: np.ndarray, box_id: np.ndarray, sets: Sequence[Mapping] | Mapping[int, Mapping]
) -> tuple[np.ndarray, np.ndarray]:
    """``(cause, decoy)`` flags from one ``{"causes": ids, "decoys": ids}`` per window
    (``sets[w]`` for the window at position ``w``): a node is a cause when its box is one of
    its window's causes, in whichever frame."""
    cause, decoy = np.zeros(len(box_id), dtype=bool), np.zeros(len(box_id), dtype=bool)
    for i, (w, b) in enumerate(zip(window, box_id)):
        entry = sets[int(w)] if not isinstance(sets, Mapping) else sets.get(int(w))
        if entry:
            cause[i] = b in set(entry.get("causes", ()))
            decoy[i] = b in set(entry.get("decoys", ()))
    if bool((cause & decoy).any()):
        raise ValueError("a box is both a cause and a decoy of one window")
    return cause, decoy


# -- per-window metrics -----------------------------------------------------------------------


def _groups(window: np.ndarray, num_windows: int) -> list[np.ndarray]:
    """Node positions of each window."""
    window = np.asarray(window, dtype=np.int64)
    order = np.argsort(window, kind="stable")
    bounds = np.searchsorted(window[order], np.arange(num_windows + 1))
    return [order[bounds[w] : bounds[w + 1]] for w in range(num_windows)]


def _unit_ranks(score: np.ndarray) -> np.ndarray:
    """Dense ranks scaled to [0, 1] (ties kept): AUROC is rank-based, and values in [0, 1]
    keep torchmetrics from reading the scores as logits."""
    _, inverse = np.unique(score, return_inverse=True)
    top = inverse.max() if len(inverse) else 0
    return inverse / top if top > 0 else np.zeros(len(score))


def window_auroc(score: np.ndarray, cause: np.ndarray, window: np.ndarray, num_windows: int) -> np.ndarray:
    """(W,) AUROC of each window's agent scores against its causes; NaN without a cause or
    without a non-cause."""
    from torch_geometric.explain.metric import groundtruth_metrics

    score, cause = np.asarray(score, dtype=np.float64), np.asarray(cause, dtype=bool)
    out = np.full(num_windows, np.nan)
    for w, nodes in enumerate(_groups(window, num_windows)):
        positives = int(cause[nodes].sum())
        if 0 < positives < len(nodes):
            out[w] = groundtruth_metrics(
                torch.from_numpy(_unit_ranks(score[nodes])), torch.from_numpy(cause[nodes].astype(np.float64)), "auroc"
            )
    return out


def _expected_top(score: np.ndarray, flag: np.ndarray, k: int) -> float:
    """Expected number of flagged items among the top ``k`` of ``score`` under random tie-breaking."""
    if k <= 0 or not len(score):
        return 0.0
    cut = np.sort(score)[::-1][k - 1]
    above, tied = score > cut, score == cut
    slots = k - int(above.sum())
    return float(flag[above].sum() + slots * flag[tied].sum() / tied.sum())


def precision_at_k(score: np.ndarray, cause: np.ndarray, window: np.ndarray, num_windows: int, k: int) -> np.ndarray:
    """(W,) share of causes among the top ``min(k, agents)`` nodes of each window (tie-aware);
    NaN for windows without a cause."""
    score, cause = np.asarray(score, dtype=np.float64), np.asarray(cause, dtype=bool)
    out = np.full(num_windows, np.nan)
    for w, nodes in enumerate(_groups(window, num_windows)):
        if cause[nodes].any():
            top = min(k, len(nodes))
            out[w] = _expected_top(score[nodes], cause[nodes], top) / top
    return out


def decoy_first(
    score: np.ndarray, cause: np.ndarray, decoy: np.ndarray, window: np.ndarray, num_windows: int
) -> np.ndarray:
    """(W,) probability that a decoy outranks every cause (random tie-breaking); NaN for
    windows without a cause or without a decoy."""
    score = np.asarray(score, dtype=np.float64)
    cause, decoy = np.asarray(cause, dtype=bool), np.asarray(decoy, dtype=bool)
    out = np.full(num_windows, np.nan)
    for w, nodes in enumerate(_groups(window, num_windows)):
        c, d = score[nodes][cause[nodes]], score[nodes][decoy[nodes]]
        if len(c) and len(d):
            top = max(c.max(), d.max())
            out[w] = (d == top).sum() / ((d == top).sum() + (c == top).sum())
    return out


# -- summaries --------------------------------------------------------------------------------

#: The counts of a summary: windows with a cause of the scored action; of those, windows with a
#: defined AUROC (``scored``) and without one (``undefined``: every agent node a cause), and
#: windows with a cause and a decoy (what ``decoy_first`` is the mean over).
COUNTS = ("windows_with_cause", "windows_scored", "windows_undefined", "windows_with_decoy")


def groundtruth_scores(
    score: np.ndarray, cause: np.ndarray, decoy: np.ndarray, window: np.ndarray, num_windows: int, *, ks=KS
) -> dict[str, np.ndarray]:
    """Per-window ``auroc``, ``precision@k`` for each of ``ks`` and ``decoy_first`` (W,)."""
    out = {"auroc": window_auroc(score, cause, window, num_windows)}
    for k in ks:
        out[f"precision@{k}"] = precision_at_k(score, cause, window, num_windows, k)
    out["decoy_first"] = decoy_first(score, cause, decoy, window, num_windows)
    return out


def groundtruth_summary(
    score: np.ndarray, cause: np.ndarray, decoy: np.ndarray, window: np.ndarray, num_windows: int, *, ks=KS
) -> dict:
    """One model's figures: each metric of :func:`groundtruth_scores` as the mean over the
    windows where it is defined (NaN where none is), the :data:`COUNTS`, and
    ``chance_precision``, the expected precision@k of a random ranking (the share of causes
    among a window's agents, averaged over windows with a cause; the same for every k).
    Chance AUROC is 0.5. Intervals come from the seeds (:mod:`sglib.analysis.evidence`), not
    from these windows, which are far from independent (docs/statistics.md)."""
    per_window = groundtruth_scores(score, cause, decoy, window, num_windows, ks=ks)
    out = {name: float(np.nanmean(v)) if (~np.isnan(v)).any() else float("nan") for name, v in per_window.items()}
    cause = np.asarray(cause, dtype=bool)
    share = np.array([cause[n].mean() if cause[n].any() else np.nan for n in _groups(window, num_windows)])
    with_cause = ~np.isnan(share)
    scored = ~np.isnan(per_window["auroc"])
    out.update(
        windows_with_cause=int(with_cause.sum()),
        windows_scored=int(scored.sum()),
        windows_undefined=int((with_cause & ~scored).sum()),
        windows_with_decoy=int((~np.isnan(per_window["decoy_first"])).sum()),
        chance_precision=float(np.nanmean(share)) if with_cause.any() else float("nan"),
    )
    return out
