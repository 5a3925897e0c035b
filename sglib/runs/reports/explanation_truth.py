"""Do the explanations explain? Every explainer of :mod:`sglib.analysis.explainers` on the
validation windows of saved runs, scored against mini-ROAD's recorded causes
(:mod:`sglib.analysis.groundtruth`; a window's causes are the union over its frames) and
without ground truth (:mod:`sglib.analysis.faithfulness`: fidelity+/-, characterization,
unfaithfulness of each window's top-:data:`EXPLANATION_SIZE` agents), overall and per ego
class, with 95% bootstrap intervals over windows (notebook 15).

On real ROAD there is no ``causes.json``: only the ground-truth-free measures are computed.
The report is cached in the store as ``explanations/groundtruth.json``, keyed by the runs'
cache keys and the parameters; its tables are :func:`sglib.report.tables.write_explanation_tables`.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from sglib.analysis.explainers import CHUNK, EXPLAINERS, MODEL_FREE, explain_windows, subset_predictions
from sglib.analysis.faithfulness import MEASURES, faithfulness_summary
from sglib.analysis.groundtruth import METRICS, groundtruth_summary, label_nodes_by_window, node_keys
from sglib.core.config import MODE_TITLES, MODES, Config, stable_hash
from sglib.core.fingerprint import file_digest
from sglib.core.stats import BOOTSTRAP
from sglib.data.dataset import dataset_location
from sglib.runs.store.results import ResultsStore
from sglib.synth.causes import CAUSES_FILE, load_causes, window_causes

EXPLANATION_SIZE = 3  # agents per window in S for the ground-truth-free measures
EXAMPLE_EXPLAINERS = ("sagpool", "gnnexplainer")  # drawn beside the causes of the example windows
EXAMPLE_CLASSES = ("AV-Stop", "AV-Mov")  # one example window of each
FORMAT = 1
REPORT = "groundtruth"  # explanations/groundtruth.json


def window_cause_sets(causes: dict, dataset, indices: np.ndarray) -> list[dict]:
    """The causes and decoys of each window (the union over its frames' entries)."""
    ann, rows = dataset.ann, dataset.windows.rows[indices]
    return [window_causes(causes, ann.videos[int(ann.frames.video[r[0]])], [str(int(f)) for f in ann.frames.frame[r]])
            for r in rows]


def _full_scores(batch, agent_scores: np.ndarray) -> torch.Tensor:
    score = torch.zeros(batch.num_nodes)
    score[~batch.is_ego] = torch.as_tensor(agent_scores, dtype=torch.float32)
    return score


def _faithfulness(model, dataset, indices: np.ndarray, scores) -> dict[str, np.ndarray]:
    """Class probabilities on G, G minus S and G_S for each window (S: the top agents)."""
    parts: dict[str, list] = {"full": [], "complement": [], "explanation": []}
    offset = 0
    for start in range(0, len(indices), CHUNK):
        batch = dataset.collate(indices[start : start + CHUNK])
        agents = int((~batch.is_ego).sum())
        out = subset_predictions(model, batch, _full_scores(batch, scores.score[offset : offset + agents]), EXPLANATION_SIZE)
        offset += agents
        for name in parts:
            parts[name].append(out[name])
    return {name: np.concatenate(v) for name, v in parts.items()}


def choose_examples(probs: np.ndarray, classes: np.ndarray, names: list[str], cause_windows: np.ndarray,
                    decoy_windows: np.ndarray) -> list[int]:
    """Positions of the example windows: for each of :data:`EXAMPLE_CLASSES`, the correctly
    predicted window of that class with a cause and a decoy, most confident first."""
    chosen = []
    for name in EXAMPLE_CLASSES:
        label = names.index(name)
        pred = probs.argmax(1)
        candidates = np.flatnonzero((classes == label) & (pred == label) & cause_windows & decoy_windows)
        if len(candidates):
            chosen.append(int(candidates[np.argsort(-probs[candidates, label], kind="stable")[0]]))
    return chosen


def _example(position: int, keys: dict, cause: np.ndarray, decoy: np.ndarray, scores: dict, attention: dict) -> dict:
    """What the example figure draws of one window: each agent node's frame, box, agent class,
    cause/decoy flag and each explainer's score, plus the window's frames and temporal weights."""
    nodes = keys["window"] == position
    t = int(attention["temporal_weights"].shape[1])
    ptr = attention["node_ptr"]
    window_nodes = slice(ptr[position * t], ptr[position * t + t])  # the window's T graphs are consecutive
    agent = attention["node_agent"][window_nodes]
    boxes, agents = attention["node_box"][window_nodes][agent >= 0], agent[agent >= 0]
    return {"position": position, "frame": keys["frame"][nodes].tolist(), "box": boxes.tolist(), "agent": agents.tolist(),
            "cause": cause[nodes].tolist(), "decoy": decoy[nodes].tolist(),
            "scores": {m: s[nodes].tolist() for m, s in scores.items()},
            "video": str(attention["video_names"][attention["frame_video"][position][0]]),
            "frames": attention["frame_number"][position].tolist(),
            "temporal_weights": attention["temporal_weights"][position].tolist(),
            "agent_names": [str(a) for a in attention["agent_names"]]}


def _summaries(rows: list, base: dict, values: dict, classes: np.ndarray, names: list[str]) -> None:
    """One row per scope (all windows, then each ego class with windows) of ``values(mask)``."""
    for scope, mask in [("all", np.ones(len(classes), dtype=bool))] + [(n, classes == c) for c, n in enumerate(names)]:
        if mask.any():
            rows.append({**base, "class": scope, **values(mask)})


def explanation_truth(store: ResultsStore, config: Config, dataset, runs: dict[str, str], *, explainers=EXPLAINERS,
                      n_boot: int = BOOTSTRAP, force: bool = False) -> dict:
    """Scores of every explainer for each method in ``runs`` (cached; see the module docstring)."""
    modes = [m for m in MODES if m in runs]
    params = {"explainers": list(explainers), "size": EXPLANATION_SIZE, "bootstrap": n_boot, "seed": config.seed}
    root = dataset_location(config.data)
    sidecar = root / CAUSES_FILE
    key = stable_hash({"runs": {m: store.load_config(runs[m])["key"] for m in modes}, "params": params, "format": FORMAT,
                       "causes": file_digest(sidecar) if sidecar.is_file() else None})
    if not force and (cached := store.cached_report(REPORT, key)):
        return cached
    causes = load_causes(root)
    names = dataset.class_names
    report = {"key": key, "params": params, "ground_truth": causes is not None, "groundtruth": [], "faithfulness": [],
              "examples": [], "seconds": {}}
    for mode in modes:
        model = store.load_model(runs[mode])
        index = store.load_arrays(runs[mode], "predictions.npz")["index"]
        classes = dataset.labels[index].numpy()
        keys = node_keys(dataset, index)
        cause = decoy = None
        if causes is not None:
            cause, decoy = label_nodes_by_window(keys["window"], keys["box_id"], window_cause_sets(causes, dataset, index))
        example_scores = {}
        for method in explainers:
            started = time.perf_counter()
            scores = explain_windows(method, model if method not in MODEL_FREE else None, dataset, index, seed=config.seed, threads=1)
            if not np.array_equal(scores.box_row, keys["box_row"]):
                raise RuntimeError(f"{method}: node order differs from the ground-truth labels")
            base = {"method": MODE_TITLES[mode], "mode": mode, "explainer": method}
            if cause is not None:
                def truth(mask):
                    nodes = mask[keys["window"]]
                    positions = np.flatnonzero(mask)
                    window = np.searchsorted(positions, keys["window"][nodes])
                    s = groundtruth_summary(scores.score[nodes], cause[nodes], decoy[nodes], window, len(positions),
                                            n_boot=n_boot, seed=config.seed)
                    return {"windows": s["windows_with_cause"], "chance_precision": s["chance_precision"],
                            **{f"{m}": s[m]["value"] for m in METRICS}, **{f"{m}_ci": s[m]["ci"] for m in METRICS}}

                _summaries(report["groundtruth"], base, truth, classes, names)
            probs = _faithfulness(model, dataset, index, scores)

            def faithful(mask):
                s = faithfulness_summary(probs["full"][mask], probs["complement"][mask], probs["explanation"][mask],
                                         n_boot=n_boot, seed=config.seed)
                return {"windows": s["windows"], **{m: s[m]["value"] for m in MEASURES}, **{f"{m}_ci": s[m]["ci"] for m in MEASURES}}

            _summaries(report["faithfulness"], base, faithful, classes, names)
            report["seconds"][f"{mode}/{method}"] = time.perf_counter() - started
            if mode == "pf" and method in EXAMPLE_EXPLAINERS:
                example_scores[method] = scores.score
        if example_scores and cause is not None:
            saved = store.load_arrays(runs[mode], "predictions.npz")
            windows = len(index)
            has_cause = np.bincount(keys["window"][cause], minlength=windows) > 0
            has_decoy = np.bincount(keys["window"][decoy], minlength=windows) > 0
            attention = store.load_arrays(runs[mode], "attention.npz")
            report["examples"] = [_example(p, keys, cause, decoy, example_scores, attention)
                                  for p in choose_examples(saved["probs"], classes, names, has_cause, has_decoy)]
    return store.save_report(REPORT, report)
