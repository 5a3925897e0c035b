"""Held-out predictions: every model of the headline and SSL-map studies on mini-ROAD's test split.

The test split (:mod:`sglib.synth.test_split`, docs/mini_road.md "The test split") is videos no
training or validation window comes from, at the difficulty level of the run. Each run's model
predicts every window of it once; ``test_predictions.npz`` in the run folder (beside its
``predictions.npz``) holds what the tables need without the dataset: window ``index``, ``y_true``,
``y_pred``, ``probs``, ``last_action`` (the ego action of the window's last frame: transition
windows), ``part`` (position in ``parts``: ``test_like_training`` or ``test_dense``) and ``key``.

The key is the run's identity (:meth:`ResultsStore.run_identity`) and the test split's recipe
(its version and parts, the generator's code through the run's dataset key), so checking it builds
nothing; only a stale file loads the model (:func:`models_read`). On real ROAD there is no test
split: ROAD's own test annotations are withheld, and nothing here runs.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sglib.analysis.transitions import last_frame_actions
from sglib.core.cache import Cache
from sglib.core.atomic import write_json
from sglib.core.config import Config, stable_hash
from sglib.core.errors import InputError
from sglib.analysis.reference import reference_predictions, reference_scores
from sglib.data.dataset import data_inputs, load_sequences, split_indices
from sglib.runs.execution import progress
from sglib.runs.store.results import TEST_PREDICTIONS, TEST_SPLIT_DIR, ResultsStore, save_arrays, saved_key
from sglib.runs.studies import ssl_map
from sglib.runs.studies.ssl_map import level_config
from sglib.runs.studies.designs import PlannedRuns, plan_seeds
from sglib.synth.test_split import PARTS, TEST_VERSION, ensure_test_split

if TYPE_CHECKING:
    from sglib.runs.studies.headline import Headline

FORMAT = 1
REFUSED = "refused.json"  # in test_split/: the levels whose test split could not be loaded, and why


#: The studies whose models predict the test split: the headline's (this module's report, read by
#: notebooks 05 and 16) and the SSL map's (:mod:`sglib.runs.reports.held_out_ssl_map`, notebook 16).
STUDIES = ("seeds", "ssl_map")


def runs_by_level(config: Config, studies=("seeds",)) -> dict[int, list[str]]:
    """The downstream runs of ``studies`` (of :data:`STUDIES`) by difficulty level (nothing on real
    ROAD); nothing is trained here."""
    if config.data.road_root:
        return {}
    by_level: dict[int, dict[str, None]] = {}
    if "seeds" in studies:
        for cell in plan_seeds(config, PlannedRuns()):
            by_level.setdefault(config.data.synth_level, {}).update(dict.fromkeys(cell.runs))
    if "ssl_map" in studies:
        for cell in ssl_map.plan(config, PlannedRuns()):
            by_level.setdefault(cell.labels["level"], {}).update(dict.fromkeys(cell.runs))
    return {level: list(runs) for level, runs in sorted(by_level.items())}


def test_config(config: Config, level: int, cache: Cache) -> Config:
    """``config`` reading the (profile, seed, ``level``) test split in ``cache`` (built on first use)."""
    d = config.data
    return config.override(
        data={"road_root": str(ensure_test_split(cache, d.synth_profile, d.synth_seed, level)), "synth_level": level}
    )


def _recipe(config: Config) -> list:
    """The test split's recipe as the keys hold it: its version and the profile's parts."""
    return [TEST_VERSION, [repr(part) for part in PARTS[config.data.synth_profile]]]


def prediction_key(store: ResultsStore, config: Config, run: str) -> str:
    """What a run's test predictions depend on (see the module docstring)."""
    return stable_hash({"run": store.run_identity(run), "test": _recipe(config), "format": FORMAT})


def is_current(store: ResultsStore, config: Config, run: str) -> bool:
    """Whether run ``run`` has test predictions under its current key."""
    path = store.run_dir(run) / TEST_PREDICTIONS
    if not (store.has_run(run) and path.is_file()):
        return False
    return str(store.load_arrays(run, TEST_PREDICTIONS)["key"]) == prediction_key(store, config, run)


def models_read(store: ResultsStore, config: Config, studies=("seeds",)) -> set[str]:
    """The runs of ``studies`` whose models the report loads: those without current test predictions
    (none of a level whose test split was refused, :func:`refused_levels`)."""
    refused = refused_levels(store, config)
    runs = {run for level, found in runs_by_level(config, studies).items() if level not in refused for run in found}
    return {run for run in runs if not is_current(store, config, run)}


def is_cached(store: ResultsStore, config: Config, studies=("seeds",)) -> bool:
    """Whether every run of :func:`runs_by_level` and every level's references have current test predictions."""
    refused = refused_levels(store, config)
    levels = [level for level in runs_by_level(config, studies) if level not in refused]
    fitted = all(saved_key(references_path(store, level)) == _references_key(store, config, level) for level in levels)
    return fitted and not models_read(store, config, studies)


def references_path(store: ResultsStore, level: int) -> Path:
    """Where the reference predictors' test predictions of ``level`` are kept (one file per level)."""
    return store.root / TEST_SPLIT_DIR / f"references-level{level}.npz"


def _references_key(store: ResultsStore, config: Config, level: int) -> str:
    training = data_inputs(level_config(config, level), store.cache)["dataset"]
    return stable_hash({"training": training, "test": _recipe(config), "seed": config.seed, "format": FORMAT})


def save_references(store: ResultsStore, config: Config, level: int, test) -> None:
    """The reference predictors (:mod:`sglib.analysis.reference`) fitted on the training windows of
    ``level``'s split and predicting every window of its test split ``test``."""
    training_config = level_config(config, level)
    training = load_sequences(training_config, store.cache)
    train, _ = split_indices(training_config, training)
    predictions = reference_predictions(training, train, np.arange(len(test.labels)), config.seed, evaluated=test)
    save_arrays(references_path(store, level), **predictions, key=np.array(_references_key(store, config, level)))


def saved_references(store: ResultsStore, level: int) -> dict[str, np.ndarray]:
    """The reference predictors' test predictions of ``level`` (empty when not computed)."""
    path = references_path(store, level)
    if not path.is_file():
        return {}
    with np.load(path, allow_pickle=False) as saved:
        return {name: saved[name] for name in saved.files if name != "key"}


def _refusals(store: ResultsStore, config: Config) -> tuple[dict, dict]:
    """``refused.json`` as recorded, and its entries under the levels' current keys."""
    path = store.root / TEST_SPLIT_DIR / REFUSED
    recorded = json.loads(path.read_text()) if path.is_file() else {}
    current = {level: e for level, e in recorded.items() if e["key"] == _references_key(store, config, int(level))}
    return recorded, current


def refused_levels(store: ResultsStore, config: Config) -> dict[int, str]:
    """The levels whose test split the pipeline refused to load under their current key, with the
    one-line error (e.g. a degenerate frame the depth check rejects): recorded, never skipped silently."""
    return {int(level): entry["error"] for level, entry in _refusals(store, config)[1].items()}


def _forget_stale_refusals(store: ResultsStore, config: Config) -> dict[int, str]:
    """:func:`refused_levels`, after dropping from ``refused.json`` every entry of another key (a
    refusal the data or code since fixed); the file goes when nothing is left."""
    path = store.root / TEST_SPLIT_DIR / REFUSED
    recorded, current = _refusals(store, config)
    if current != recorded:
        if current:
            write_json(path, current)
        else:
            path.unlink()
    return {int(level): entry["error"] for level, entry in current.items()}


def _refuse(store: ResultsStore, config: Config, level: int, error: str) -> None:
    """Record ``error`` for ``level``, the machine's cache folder written ``<cache>`` (no machine path is committed)."""
    error = error.replace(str(store.cache.root), "<cache>")
    path = store.root / TEST_SPLIT_DIR / REFUSED
    recorded = json.loads(path.read_text()) if path.is_file() else {}
    write_json(path, {**recorded, str(level): {"key": _references_key(store, config, level), "error": error}})


def window_parts(dataset) -> tuple[np.ndarray, list[str]]:
    """Each window's test part (its position in the returned part names), from its video's split ids."""
    ann = dataset.ann
    parts = sorted({s for v in ann.videos for s in ann.split_ids[v]} - {"test"})
    of_video = np.array([parts.index(next(s for s in ann.split_ids[v] if s != "test")) for v in ann.videos])
    return of_video[dataset.windows.video], parts


def _record_seconds(path: Path, entry: dict[str, float]) -> None:
    """Add ``entry`` to the test predictions' seconds, keyed ``<studies>/<level>``; an entry of
    another form (an older format's, by level only) is forgotten; written only when it changes."""
    recorded = json.loads(path.read_text()) if path.is_file() else {}
    current = {**{k: v for k, v in recorded.items() if "/" in k}, **entry}
    if current != recorded:
        write_json(path, current)


def test_predictions(
    store: ResultsStore, config: Config, studies=("seeds",), *, force: bool = False
) -> dict[int, list[str]]:
    """Write the test predictions of every run of :func:`runs_by_level` that lacks current ones
    (all with ``force``); returns the runs by level. Each level's test split is loaded only when
    one of its runs needs it (and Lightning is imported only then: a cached call stays cheap)."""
    by_level = runs_by_level(config, studies)
    seconds_file = store.root / TEST_SPLIT_DIR / "seconds.json"
    _record_seconds(seconds_file, {})
    refused = _forget_stale_refusals(store, config)
    refused = {} if force else refused
    for level, runs in by_level.items():
        if level in refused:
            continue
        stale = [run for run in runs if force or not is_current(store, config, run)]
        refit = force or saved_key(references_path(store, level)) != _references_key(store, config, level)
        if not (stale or refit):
            continue
        started = time.perf_counter()
        try:
            dataset = load_sequences(test_config(config, level, store.cache), store.cache)
        except InputError as refused:
            _refuse(store, config, level, str(refused))
            progress.report(f"test split of level {level} refused, no test predictions there: {refused}")
            continue
        index = np.arange(len(dataset.labels))
        part, parts = window_parts(dataset)
        shared = {
            "index": index,
            "y_true": dataset.labels.numpy(),
            "last_action": last_frame_actions(dataset, index),
            "part": part,
            "parts": np.array(parts),
        }
        if refit:
            save_references(store, config, level, dataset)
        from sglib.learn.modules import predict

        for run in stale:
            probs = predict(store.load_model(run), dataset, index)["probs"]
            save_arrays(
                store.run_dir(run) / TEST_PREDICTIONS,
                **shared,
                y_pred=probs.argmax(1),
                probs=probs,
                key=np.array(prediction_key(store, config, run)),
            )
        seconds = time.perf_counter() - started
        _record_seconds(seconds_file, {f"{'+'.join(studies)}/{level}": round(seconds, 1)})
        progress.report(
            f"test predictions of {len(stale)} run(s) at level {level} ({len(index)} windows) in {seconds:.1f} s"
        )
    return by_level


def test_headline(store: ResultsStore, config: Config) -> Headline:
    """The headline (:class:`sglib.runs.studies.headline.Headline`) on the test split: every
    method's seeds and the reference predictors on its windows, from the saved test predictions alone,
    with its ``parts``."""
    from sglib.learn.metrics import f1_scores
    from sglib.runs.studies.headline import SUBSETS, Headline, comparisons, method_scores, scores_row

    runs = {c.labels["mode"]: c.runs for c in plan_seeds(config, PlannedRuns())}
    first = store.load_arrays(next(iter(runs.values()))[0], TEST_PREDICTIONS)
    classes = store.load_metrics(next(iter(runs.values()))[0])["classes"]
    methods = method_scores(store, runs, len(classes), file=TEST_PREDICTIONS)
    predicted = saved_references(store, config.data.synth_level)
    scored = reference_scores(predicted, first["y_true"], first["last_action"], len(classes))
    references = {name: {s: np.array([scores_row(sc[s])]) for s in SUBSETS} for name, sc in scored.items()}
    parts = {}
    for i, part in enumerate(first["parts"].tolist()):
        mask = first["part"] == i

        def weighted(y_pred, mask=mask) -> float:
            return f1_scores(first["y_true"][mask], np.asarray(y_pred)[mask], len(classes))["weighted_f1"]

        parts[part] = {
            "windows": int(mask.sum()),
            **{m: [weighted(store.load_arrays(r, TEST_PREDICTIONS)["y_pred"]) for r in runs[m]] for m in methods},
            **{name: [weighted(pred)] for name, pred in predicted.items()},
        }
    return Headline(
        methods=methods,
        references=references,
        comparisons=comparisons(methods, references),
        seeds=len(next(iter(runs.values()))),
        validation_windows=int(len(first["y_true"])),
        classes=classes,
        parts=parts,
    )


def test_ssl_map(store: ResultsStore, config: Config) -> list[ssl_map.SslMapCell]:
    """The SSL map's cells (:func:`sglib.runs.studies.ssl_map.differences`) on each level's test split
    (the levels of :func:`refused_levels` have none)."""
    refused = refused_levels(store, config)
    cells = [c for c in ssl_map.plan(config, PlannedRuns()) if c.labels["level"] not in refused]
    return ssl_map.differences(store, cells, file=TEST_PREDICTIONS)
