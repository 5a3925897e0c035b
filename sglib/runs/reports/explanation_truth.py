"""Do the explanations explain? Every explainer of :mod:`sglib.analysis.explainers` on the
validation windows of every seed's model of each method (the seeds study,
:func:`sglib.runs.studies.designs.plan_seeds`), scored against mini-ROAD's recorded causes
of the action they drive (:mod:`sglib.analysis.groundtruth`; issue 25, item 5) and without
ground truth (:mod:`sglib.analysis.faithfulness`: fidelity+/-, characterization,
unfaithfulness of each window's top-:data:`EXPLANATION_SIZE` agents), overall and per ego
class (notebook 15).

A window's causes are those of the action of :data:`TARGETS` (``window_causes(...,
action=...)``): its true next-frame action (``y_true``, what the tables lead with) or the
model's predicted one, the action the explainers explain; decoys are the window's decoys
whatever the action. Each cell is the mean over seeds of the per-model mean over windows,
with the t-interval over seeds (:func:`sglib.analysis.evidence.seed_comparison`), every
seed's value, and per seed the window counts of :data:`sglib.analysis.groundtruth.COUNTS`
and ``windows_other_action`` (windows whose recorded causes all drive another action).
:func:`explainer_comparisons` gives the declared comparisons (:mod:`sglib.analysis.families`);
the decision rule adjusts and words them (:func:`sglib.report.findings.explanation_findings`).

On real ROAD there is no ``causes.json``: only the ground-truth-free measures are computed.
The report is cached in the store as ``explanations/groundtruth.json``, keyed by every run's
identity (name, cache key, predictions' digest: :meth:`ResultsStore.run_identity`), the
parameters and, on a ROAD folder, the sidecar (on mini-ROAD the run keys hold the build's recipe,
so a fresh clone finds the report current); its tables are
:func:`sglib.report.explanation_tables.write_explanation_tables`.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np
import torch

from sglib.analysis.evidence import seed_comparison
from sglib.analysis.explainers import CHUNK, EXPLAINERS, MODEL_FREE, explain_windows, subset_predictions
from sglib.analysis.faithfulness import MEASURES, faithfulness_values
from sglib.analysis.families import declared
from sglib.analysis.groundtruth import COUNTS, METRICS, groundtruth_summary, label_nodes_by_window, node_keys
from sglib.core.config import MODE_TITLES, MODES, Config, stable_hash
from sglib.core.errors import InputError
from sglib.data.dataset import dataset_location
from sglib.runs.reports.seed_cells import SeedMeasure, over_seeds
from sglib.runs.store.results import ATTENTION, PREDICTIONS, ResultsStore
from sglib.runs.studies.designs import PlannedRuns, plan_seeds
from sglib.synth.causes import CAUSES_FILE, load_causes, window_causes

EXPLANATION_SIZE = 3  # agents per window in S for the ground-truth-free measures
EXAMPLE_EXPLAINERS = ("sagpool", "gnnexplainer")  # drawn beside the causes of the example windows
EXAMPLE_CLASSES = ("AV-Stop", "AV-Mov")  # one example window of each
#: Whose causes a window is scored against: the action of its true label or of the prediction.
TARGETS = {"true": "the true next action", "predicted": "the predicted action"}
#: The declared families of explainer comparisons (sglib.analysis.families).
EXPLAINER_FAMILIES = ("explainers_chance", "explainers_paper")
FORMAT = 2
REPORT = "groundtruth"  # explanations/groundtruth.json


def seed_runs(config: Config, sizes: dict | None = None) -> dict[str, tuple[str, ...]]:
    """Each method's downstream runs over the seeds study's seeds, seed ``config.seed`` (the
    main run) first; nothing is trained here."""
    return {c.labels["mode"]: c.runs for c in plan_seeds(config, PlannedRuns(), sizes)}


def window_cause_sets(causes: dict, dataset, indices: np.ndarray, actions=None) -> list[dict]:
    """The causes and decoys of each window (the union over its frames' entries); with
    ``actions`` (one class name per window), only the causes of that action."""
    ann, rows = dataset.ann, dataset.windows.rows[indices]
    actions = [None] * len(rows) if actions is None else actions
    return [
        window_causes(
            causes, ann.videos[int(ann.frames.video[r[0]])], [str(int(f)) for f in ann.frames.frame[r]], action=action
        )
        for r, action in zip(rows, actions)
    ]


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
        out = subset_predictions(
            model, batch, _full_scores(batch, scores.score[offset : offset + agents]), EXPLANATION_SIZE
        )
        offset += agents
        for name in parts:
            parts[name].append(out[name])
    return {name: np.concatenate(v) for name, v in parts.items()}


def choose_examples(
    probs: np.ndarray, classes: np.ndarray, names: list[str], cause_windows: np.ndarray, decoy_windows: np.ndarray
) -> list[int]:
    """Positions of the example windows: for each of :data:`EXAMPLE_CLASSES`, the correctly
    predicted window of that class with a cause and a decoy (else with a cause only), most
    confident first."""
    chosen = []
    pred = probs.argmax(1)
    for name in EXAMPLE_CLASSES:
        label = names.index(name)
        right = (classes == label) & (pred == label) & cause_windows
        for candidates in (np.flatnonzero(right & decoy_windows), np.flatnonzero(right)):
            if len(candidates):
                chosen.append(int(candidates[np.argsort(-probs[candidates, label], kind="stable")[0]]))
                break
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
    return {
        "position": position,
        "frame": keys["frame"][nodes].tolist(),
        "box": boxes.tolist(),
        "agent": agents.tolist(),
        "cause": cause[nodes].tolist(),
        "decoy": decoy[nodes].tolist(),
        "scores": {m: s[nodes].tolist() for m, s in scores.items()},
        "video": str(attention["video_names"][attention["frame_video"][position][0]]),
        "frames": attention["frame_number"][position].tolist(),
        "temporal_weights": attention["temporal_weights"][position].tolist(),
        "agent_names": [str(a) for a in attention["agent_names"]],
    }


def _scopes(classes: np.ndarray, names: list[str]):
    """(scope, window mask): all windows, then each ego class that has windows."""
    yield "all", np.ones(len(classes), dtype=bool)
    for c, name in enumerate(names):
        if (classes == c).any():
            yield name, classes == c


def _windows_with(flags: np.ndarray, window: np.ndarray, windows: int) -> np.ndarray:
    """(W,) bool: windows with at least one flagged node."""
    return np.bincount(window[flags], minlength=windows) > 0


def _truth_cells(score: np.ndarray, keys: dict, labels: dict, targets: dict, any_cause: np.ndarray, names: list[str]):
    """((target, scope), one model's ground-truth summary) for each target and scope; a scope
    of a target's classes holds the windows whose causes of that class's action are scored."""
    windows = len(any_cause)
    for target, classes in targets.items():
        cause, decoy = labels[target]
        has_cause = _windows_with(cause, keys["window"], windows)
        for scope, mask in _scopes(classes, names):
            nodes = mask[keys["window"]]
            positions = np.flatnonzero(mask)
            window = np.searchsorted(positions, keys["window"][nodes])
            summary = groundtruth_summary(score[nodes], cause[nodes], decoy[nodes], window, len(positions))
            yield (target, scope), {**summary, "windows_other_action": int((mask & any_cause & ~has_cause).sum())}


def _aggregate(cells: dict, seeds: int, fields: tuple[str, ...], measures, counts) -> list[dict]:
    """Rows of :func:`over_seeds` from {(mode, explainer, scope): {seed position: figures}},
    the scope's parts named by ``fields``."""
    return [
        {
            **dict(zip(fields, scope)),
            "method": MODE_TITLES[mode],
            "mode": mode,
            "explainer": explainer,
            **over_seeds([by_seed.get(k) for k in range(seeds)], measures, counts),
        }
        for (mode, explainer, scope), by_seed in cells.items()
    ]


def _params(explainers) -> dict:
    return {"explainers": list(explainers), "size": EXPLANATION_SIZE, "targets": list(TARGETS)}


def _causes_digest(store: ResultsStore, config: Config) -> str | None:
    """What the ground truth adds to the key: on mini-ROAD nothing, since its causes sidecar is a
    function of the build's recipe, which every run key holds (so a fresh clone keys the report
    without generating the build); on a ROAD folder, the digest of a ``causes.json`` put there."""
    if not config.data.road_root:
        return None
    sidecar = dataset_location(config.data, store.cache) / CAUSES_FILE
    return store.cache.digests.file(sidecar) if sidecar.is_file() else None


def report_key(store: ResultsStore, config: Config, runs: dict[str, tuple[str, ...]], explainers=EXPLAINERS) -> str:
    """The report's cache key: every run's identity, the parameters and the causes sidecar
    (:func:`_causes_digest`); no model is loaded (:func:`is_cached` asks it before anything trains)."""
    return stable_hash(
        {
            "runs": {m: [store.run_identity(r) for r in runs[m]] for m in MODES if m in runs},
            "params": _params(explainers),
            "format": FORMAT,
            "causes": _causes_digest(store, config),
        }
    )


def is_cached(store: ResultsStore, config: Config) -> bool:
    """Whether notebook 15's report (every method over the seeds study) is cached under its current key."""
    try:
        return store.cached_report(REPORT, report_key(store, config, seed_runs(config))) is not None
    except InputError:  # a run is missing: it is trained first, and the report computed again
        return False


def models_read(store: ResultsStore, config: Config) -> set[str]:
    """The runs whose models the report loads when it is computed again (all of them: ``store`` is not read)."""
    return {run for runs in seed_runs(config).values() for run in runs}


def explanation_truth(
    store: ResultsStore, config: Config, dataset, runs: dict, *, explainers=EXPLAINERS, force: bool = False
) -> dict:
    """Scores of every explainer for each method in ``runs`` (mode -> its runs, one per seed,
    paired by position across methods, as :func:`seed_runs`; cached, see the module docstring)."""
    modes = [m for m in MODES if m in runs]
    runs = {m: (runs[m],) if isinstance(runs[m], str) else tuple(runs[m]) for m in modes}
    seeds = {len(r) for r in runs.values()}
    if len(seeds) != 1:
        raise InputError(
            "every method needs the same number of seeds (paired by seed): "
            f"{', '.join(f'{m} {len(r)}' for m, r in runs.items())}"
        )
    seeds = seeds.pop()
    params = _params(explainers)
    key = report_key(store, config, runs, explainers)
    if not force and (cached := store.cached_report(REPORT, key)):
        return cached
    causes = load_causes(dataset_location(config.data, store.cache))
    names = dataset.class_names
    truth, faithful = defaultdict(dict), defaultdict(dict)
    report = {
        "key": key,
        "params": params,
        "runs": {m: list(r) for m, r in runs.items()},
        "seeds": seeds,
        "ground_truth": causes is not None,
        "examples": [],
        "seconds": {},
    }
    for mode in modes:
        for position, run in enumerate(runs[mode]):
            saved = store.load_arrays(run, PREDICTIONS)
            index, y_true = saved["index"], saved["y_true"]
            if not np.array_equal(dataset.labels[index].numpy(), y_true):
                raise InputError(
                    f"run {run!r}: the dataset changed since training (labels differ from predictions.npz)"
                )
            model, seed = store.load_model(run), int(store.load_config(run)["seed"])
            keys = node_keys(dataset, index)
            targets = {"true": y_true, "predicted": saved["y_pred"]}
            labels, any_cause = {}, None
            if causes is not None:
                labels = {
                    t: label_nodes_by_window(
                        keys["window"], keys["box_id"], window_cause_sets(causes, dataset, index, [names[c] for c in y])
                    )
                    for t, y in targets.items()
                }
                recorded = label_nodes_by_window(
                    keys["window"], keys["box_id"], window_cause_sets(causes, dataset, index)
                )
                any_cause = _windows_with(recorded[0], keys["window"], len(index))
            example_scores = {}
            for method in explainers:
                started = time.perf_counter()
                scores = explain_windows(
                    method, model if method not in MODEL_FREE else None, dataset, index, seed=seed, threads=1
                )
                if not np.array_equal(scores.box_row, keys["box_row"]):
                    raise RuntimeError(f"{method}: node order differs from the ground-truth labels")
                if causes is not None:
                    for scope, cell in _truth_cells(scores.score, keys, labels, targets, any_cause, names):
                        truth[(mode, method, scope)][position] = cell
                probs = _faithfulness(model, dataset, index, scores)
                for scope, mask in _scopes(y_true, names):
                    faithful[(mode, method, (scope,))][position] = faithfulness_values(
                        probs["full"][mask], probs["complement"][mask], probs["explanation"][mask]
                    )
                report["seconds"][f"{run}/{method}"] = time.perf_counter() - started
                if mode == "pf" and position == 0 and method in EXAMPLE_EXPLAINERS:
                    example_scores[method] = scores.score
            if example_scores and causes is not None:
                for cause, decoy in (labels["true"], recorded):  # the true action's causes, else every recorded one
                    chosen = choose_examples(
                        saved["probs"],
                        y_true,
                        names,
                        _windows_with(cause, keys["window"], len(index)),
                        _windows_with(decoy, keys["window"], len(index)),
                    )
                    if chosen:
                        attention = store.load_arrays(run, ATTENTION)
                        report["examples"] = [
                            _example(p, keys, cause, decoy, example_scores, attention) for p in chosen
                        ]
                        break
    report["groundtruth"] = _aggregate(
        truth, seeds, ("target", "class"), (*METRICS, "chance_precision"), (*COUNTS, "windows_other_action")
    )
    report["faithfulness"] = _aggregate(faithful, seeds, ("class",), MEASURES, ("windows",))
    return store.save_report(REPORT, report)


def example_classes(store: ResultsStore, report: dict, class_names: list[str]) -> list[str]:
    """The true next action of each example window the report drew (PF's first seed), in order."""
    if not report["examples"]:
        return []
    y_true = store.load_arrays(report["runs"]["pf"][0], PREDICTIONS)["y_true"]
    return [class_names[int(y_true[example["position"]])] for example in report["examples"]]


def explainer_comparisons(report: dict, metric: str = "auroc", target: str = "true") -> dict[str, dict]:
    """The declared explainer families (:data:`sglib.analysis.families.FAMILIES`:
    ``explainers_chance``, ``explainers_paper``) on ``metric`` over all windows (causes of
    ``target``), seed by seed (:func:`sglib.analysis.evidence.seed_comparison`; seed i of two
    methods was trained with the same seed): family -> {(a, b, ""): comparison} for every declared
    comparison whose two sides the report ran (its methods and explainers), whatever their values;
    empty without recorded causes. :func:`sglib.analysis.families.decide` adjusts and words them."""
    cells = {
        f"{r['mode']}/{r['explainer']}": r
        for r in report["groundtruth"]
        if r["target"] == target and r["class"] == "all"
    }
    return {
        family: {
            (a, b, cell): seed_comparison(
                SeedMeasure.from_json(cells[a], metric).per_seed, SeedMeasure.from_json(cells[b], metric).per_seed
            )
            for a, b, cell in declared(family)
            if a in cells and b in cells
        }
        for family in EXPLAINER_FAMILIES
        if cells
    }
