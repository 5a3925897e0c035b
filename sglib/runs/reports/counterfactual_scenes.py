"""Counterfactual scenes: every seed's model of each method, and every explainer, held to the world (notebook 17).

The windows are those of the test split's part drawn like training (:func:`sglib.synth.counterfactual.
ensure_counterfactuals`, level :data:`LEVEL`), each intervened window re-rendered without the agents
an intervention removes and loaded through the same pipeline as the factual test split (the profile's
depth backend, proximity, graphs). Per method and seed of the seeds study
(:func:`sglib.runs.reports.explanation_truth.seed_runs`), the model's probabilities on every factual
window and on its twin give the measures of :mod:`sglib.analysis.counterfactual_effects` per
intervention kind, overall, per factual ego class and per episode type; every explainer of
:data:`sglib.analysis.explainers.EXPLAINERS` scores the factual windows of a seeded draw of at most
:data:`EXPLAINED_PER_KIND` interventions per kind (the same windows for every model and explainer,
drawn before any model is read), held to the model's effects and to the world's causes.

Cached as ``explanations/counterfactual.json`` under the identity of every run it reads, its
parameters and the scenes' recipe (:func:`report_key`); the tables are
:func:`sglib.report.counterfactual_tables.write_counterfactual_tables`.
"""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

from sglib.analysis.evidence import seed_comparison
from sglib.analysis.families import FAMILIES
from sglib.analysis.counterfactual_effects import effect, explainer_agreement, model_measures, outcome
from sglib.analysis.explainers import EXPLAINERS, MODEL_FREE, explain_windows
from sglib.analysis.groundtruth import node_keys
from sglib.core.cache import Cache
from sglib.core.config import MODES, Config, stable_hash
from sglib.core.errors import InputError
from sglib.data.dataset import load_sequences
from sglib.runs.reports.explanation_truth import seed_runs
from sglib.runs.reports.held_out import test_config
from sglib.runs.reports.seed_cells import SeedMeasure, over_seeds
from sglib.runs.store.results import ResultsStore, save_arrays
from sglib.synth import vocab as V
from sglib.synth.counterfactual import COUNTERFACTUAL_VERSION, UNDEFINED, ensure_counterfactuals, load_counterfactuals
from sglib.synth.interventions import KINDS
from sglib.synth.test_split import TEST_VERSION

REPORT = "counterfactual"
FRAMES = f"{REPORT}_example.npz"  # the example's last input frame, factual and counterfactual
FORMAT = 1
SHRINK = 4  # the saved example frames are 1/SHRINK of the camera's width and height
LEVEL = 0
EXPLAINED_PER_KIND = 400
MODEL_MEASURES = ("sensitivity", "follows", "drops", "specificity")
MODEL_COUNTS = ("n_changed", "n_unchanged")
AGREEMENT = ("effect_rank", "world_auroc")


def _params() -> dict:
    return {"level": LEVEL, "explainers": list(EXPLAINERS), "explained_per_kind": EXPLAINED_PER_KIND}


def report_key(store: ResultsStore, config: Config, runs: dict[str, tuple[str, ...]]) -> str:
    """Every run's identity, the parameters and the scenes' recipe (nothing is built or loaded)."""
    return stable_hash(
        {
            "runs": {m: [store.run_identity(r) for r in runs[m]] for m in MODES if m in runs},
            "params": _params(),
            "recipe": [TEST_VERSION, COUNTERFACTUAL_VERSION, config.data.synth_profile, config.data.synth_seed],
            "format": FORMAT,
        }
    )


def is_cached(store: ResultsStore, config: Config) -> bool:
    """Whether notebook 17's report is cached under its current key (never on real ROAD: no world to ask)."""
    if config.data.road_root:
        return True
    try:
        return store.cached_report(REPORT, report_key(store, config, seed_runs(config)), FRAMES) is not None
    except InputError:
        return False


def models_read(store: ResultsStore, config: Config) -> set[str]:
    """The runs whose models the report loads when it is computed again (all of them: ``store`` is not read)."""
    return set() if config.data.road_root else {run for runs in seed_runs(config).values() for run in runs}


def window_positions(dataset, entries: list[dict]) -> np.ndarray:
    """The dataset window of each sidecar entry (by video and first input frame)."""
    ann, w = dataset.ann, dataset.windows
    first = ann.frames.frame[w.rows[:, 0]]
    where = {(ann.videos[int(v)], str(int(f))): i for i, (v, f) in enumerate(zip(w.video, first))}
    try:
        return np.array([where[(e["video"], e["frames"][0])] for e in entries], dtype=np.int64)
    except KeyError as missing:
        raise InputError(f"counterfactual window {missing} is not a window of the factual test split") from None


def _scenes(config: Config, cache: Cache) -> tuple[object, dict]:
    """The factual test split and, per kind, its entries with outcome, positions and twin dataset (from ``cache``)."""
    factual = load_sequences(test_config(config, LEVEL, cache), cache)
    scenes = {}
    folders = ensure_counterfactuals(cache, config.data.synth_profile, config.data.synth_seed, LEVEL)
    for k, kind in enumerate(KINDS):
        entries = load_counterfactuals(folders[kind])["windows"]
        twin = load_sequences(config.override(data={"road_root": str(folders[kind]), "synth_level": LEVEL}), cache)
        outcomes = np.array([outcome(e["factual"], e["action"], UNDEFINED) for e in entries])
        defined = np.flatnonzero(outcomes != UNDEFINED)
        drawn = np.random.default_rng([config.seed, LEVEL, k]).permutation(defined)[:EXPLAINED_PER_KIND]
        scenes[kind] = {
            "entries": entries,
            "outcome": outcomes,
            "factual_at": window_positions(factual, entries),
            "twin_at": window_positions(twin, entries),
            "twin": twin,
            "explained": np.sort(drawn),
        }
    return factual, scenes


def _scopes(kind: str, entries: list[dict], defined: np.ndarray):
    """(scope type, scope, mask over the defined entries): all, per factual class, per episode type."""
    yield "all", "all", np.ones(len(defined), bool)
    for field, of in (("class", lambda e: e["factual"]), ("episode", lambda e: e["episode"] or "cruising")):
        values = np.array([of(entries[i]) for i in defined])
        for value in sorted(set(values)):
            yield field, str(value), values == value


def _model_cells(kind: str, scene: dict, p: np.ndarray, q: np.ndarray):
    """((kind, scope type, scope), measures) of one model on one kind's defined interventions."""
    defined = np.flatnonzero(scene["outcome"] != UNDEFINED)
    entries = scene["entries"]
    classes = V.AV_ACTION_LABELS
    factual = np.array([classes.index(entries[i]["factual"]) for i in defined])
    world = np.array([classes.index(entries[i]["action"]) for i in defined])
    changed = scene["outcome"][defined] == "changed"
    for scope_type, scope, mask in _scopes(kind, entries, defined):
        m = model_measures(p[defined][mask], q[defined][mask], factual[mask], world[mask], changed[mask])
        yield (kind, scope_type, scope), {k: m[k] for k in (*MODEL_MEASURES, *MODEL_COUNTS)}


def _agreement(model, seed: int, factual, scene: dict, model_effect: np.ndarray, method: str) -> dict:
    """One explainer's agreement on the drawn interventions of one kind."""
    chosen = scene["explained"]
    positions = scene["factual_at"][chosen]
    scores = explain_windows(method, None if method in MODEL_FREE else model, factual, positions, seed=seed, threads=1)
    keys = node_keys(factual, positions)
    if not np.array_equal(scores.box_row, keys["box_row"]):
        raise RuntimeError(f"{method}: node order differs from the intervention's boxes")
    removed_sets = [set(scene["entries"][i]["removed"]) for i in chosen]
    removed = np.array([b in removed_sets[w] for w, b in zip(keys["window"], keys["box_id"])], dtype=bool)
    world_changed = scene["outcome"][chosen] == "changed"
    return explainer_agreement(
        scores.score, keys["window"], removed, model_effect[chosen], removed & world_changed[keys["window"]]
    )


def counterfactual_scenes(store: ResultsStore, config: Config, *, force: bool = False) -> dict:
    """Every method's models and every explainer on the counterfactual scenes (cached: module docstring)."""
    runs = seed_runs(config)
    modes = [m for m in MODES if m in runs]
    key = report_key(store, config, runs)
    if not force and (cached := store.cached_report(REPORT, key, FRAMES)):
        return cached
    factual, scenes = _scenes(config, store.cache)
    seeds = len(runs[modes[0]])
    models, agreement = defaultdict(dict), defaultdict(dict)
    report = {"key": key, "params": _params(), "runs": {m: list(runs[m]) for m in modes}, "seeds": seeds}
    report["interventions"] = {
        kind: dict(zip(*np.unique(s["outcome"], return_counts=True))) for kind, s in scenes.items()
    }
    report["explained"] = {kind: int(len(s["explained"])) for kind, s in scenes.items()}
    report["seconds"], report["example"] = {}, None
    from sglib.learn.modules import predict  # here, not above: a cached report never imports Lightning

    for mode in modes:
        for position, run in enumerate(runs[mode]):
            started = time.perf_counter()
            model, seed = store.load_model(run), int(store.load_config(run)["seed"])
            for kind, scene in scenes.items():
                p = predict(model, factual, scene["factual_at"])["probs"]
                q = predict(model, scene["twin"], scene["twin_at"])["probs"]
                for cell, values in _model_cells(kind, scene, p, q):
                    models[(mode, "model", cell)][position] = values
                if mode == "pf" and position == 0 and kind == "causes" and report["example"] is None:
                    report["example"] = _example(scene, p, q)
                for method in EXPLAINERS:
                    agreement[(mode, method, (kind,))][position] = _agreement(
                        model, seed, factual, scene, effect(p, q), method
                    )
            report["seconds"][run] = time.perf_counter() - started
    report["models"] = [
        {
            "mode": mode,
            "kind": kind,
            "scope_type": st,
            "scope": scope,
            **over_seeds([by_seed.get(k) for k in range(seeds)], MODEL_MEASURES, MODEL_COUNTS),
        }
        for (mode, _, (kind, st, scope)), by_seed in models.items()
    ]
    report["explainers"] = [
        {
            "mode": mode,
            "explainer": method,
            "kind": kind,
            **over_seeds([by_seed.get(k) for k in range(seeds)], AGREEMENT, ("n_effect_rank", "n_world_auroc")),
        }
        for (mode, method, (kind,)), by_seed in agreement.items()
    ]
    _save_frames(store, config, report["example"])
    return store.save_report(REPORT, report)


def _save_frames(store: ResultsStore, config: Config, example: dict | None) -> None:
    """The example's last input frame from the test split and from its cause-removal twin, shrunk, as
    :data:`FRAMES` (RGB uint8; empty without an example), so notebook 17 draws them from results only."""
    import cv2

    from sglib.data.video import frame_images
    from sglib.synth.counterfactual import counterfactual_folder

    frames = {}
    if example is not None:
        roots = {
            "factual": test_config(config, LEVEL, store.cache).data.road_root,
            "counterfactual": counterfactual_folder(
                store.cache, config.data.synth_profile, config.data.synth_seed, LEVEL
            )
            / "causes",
        }
        for name, root in roots.items():
            (image,) = frame_images(root, [(example["video"], example["frames"][-1])])  # missing: names the file
            frames[name] = cv2.resize(
                image, (image.shape[1] // SHRINK, image.shape[0] // SHRINK), interpolation=cv2.INTER_AREA
            )
    save_arrays(store.explanations_dir / FRAMES, **frames)


def _example(scene: dict, p: np.ndarray, q: np.ndarray) -> dict | None:
    """The cause removal that changes the world's action where the model's prediction moves most (else the
    largest effect): what notebook 17 draws side by side."""
    changed = np.flatnonzero(scene["outcome"] == "changed")
    if not len(changed):
        return None
    moved = changed[p[changed].argmax(1) != q[changed].argmax(1)]
    pool = moved if len(moved) else changed
    i = int(pool[np.argmax(effect(p[pool], q[pool]))])
    e = scene["entries"][i]
    return {**e, "p": p[i].tolist(), "q": q[i].tolist(), "classes": list(V.AV_ACTION_LABELS)}


#: The cells of the per-kind counterfactual families (sglib.analysis.families).
KIND_CELLS = {kind: f"({kind} removed)" for kind in KINDS}


def counterfactual_comparisons(report: dict) -> dict[str, tuple[dict, tuple[str, ...]]]:
    """The declared counterfactual families seed by seed: family -> ({(a, b, cell): comparison},
    its cells), for every declared comparison whose sides the report ran, whatever their values."""
    model = {(r["mode"], r["kind"]): r for r in report["models"] if r["scope_type"] == "all"}
    explained = {(f"{r['mode']}/{r['explainer']}", r["kind"]): r for r in report["explainers"]}
    sides = {
        "counterfactual_sensitivity": (model, "sensitivity", ("causes",)),
        "counterfactual_specificity": (model, "specificity", ("decoys", "background")),
        "counterfactual_explainers_world": (explained, "world_auroc", ("causes",)),
        "counterfactual_explainers_model": (explained, "effect_rank", KINDS),
    }
    out = {}
    for family, (rows, measure, kinds) in sides.items():
        per_cell = FAMILIES[family].per_cell
        cells = tuple(KIND_CELLS[k] for k in kinds) if per_cell else ()
        compared = {
            (a, b, KIND_CELLS[kind] if per_cell else ""): seed_comparison(
                SeedMeasure.from_json(rows[(a, kind)], measure).per_seed,
                SeedMeasure.from_json(rows[(b, kind)], measure).per_seed,
            )
            for kind in kinds
            for a, b in FAMILIES[family].pairs
            if (a, kind) in rows and (b, kind) in rows
        }
        out[family] = (compared, cells)
    return out


def example_frames(store: ResultsStore) -> dict[str, np.ndarray]:
    """The saved example frames (:data:`FRAMES`): ``factual`` and ``counterfactual``, empty without an example."""
    with np.load(store.explanations_dir / FRAMES, allow_pickle=False) as saved:
        return {name: saved[name] for name in saved.files}
