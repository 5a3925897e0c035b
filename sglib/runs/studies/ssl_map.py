"""A map of where self-supervision helps: PF minus Baseline (No Aug.) over difficulty and labels.

For each mini-ROAD difficulty level (DataConfig.synth_level, docs/mini_road.md "Difficulty":
fewer visible cues, more decoys, reaction-time jitter, noisier action boundaries), each share
of training labels (DownstreamConfig.label_fraction) and each seed, the study trains
Baseline (No Aug.) and PF; PF fine-tunes an encoder pretrained without labels on all
training graphs of that level and seed. At label fraction 1.0 the sizes' ``samplings`` may add
plain sampling to the class-weighted default (DownstreamConfig.class_weighted_sampling=False).

Per cell it reports PF minus baseline weighted F1 on all validation windows and on the
*transition* windows (label differs from the ego action of the window's last frame:
:func:`sglib.analysis.transitions.transition_masks`), seed by seed: the per-seed differences,
their t-interval over seeds and the probability of improvement
(:func:`sglib.analysis.evidence.seed_comparison`; docs/statistics.md), read from each run's
predictions.npz.

Sizes (:data:`MAP_SIZES`): the paper profile runs levels 0-2 x fractions 0.05, 0.25, 1.0 on 5 seeds each, with
class-weighted sampling only (the plain-sampling cells were cut to fit the hour: docs/statistics.md, "The grid"; the
smoke profile keeps them); each cell's finding states its seed count. The label subsets of a fraction are nested and,
where the levels' labels agree, the same windows at every level (:func:`sglib.data.dataset.subsample_labels`). Level-0
cells reuse the runs of the other studies where their config is the same: the main runs (fraction 1.0: ``pf``,
``baseline_no_aug``, ``pretrain``) and the label-efficiency runs (``labels-0.05-pf``, ...), so they never retrain. Other
cells are named ``sslmap-level<L>-...`` (seeds add ``-seedN``). The table is paper_results/table_ssl_map.{csv,md}.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sglib.analysis.evidence import SeedComparison, seed_comparison
from sglib.analysis.transitions import transition_masks
from sglib.core.config import Config, for_profile
from sglib.core.errors import InputError
from sglib.learn.metrics import f1_scores
from sglib.runs.store.results import PREDICTIONS, ResultsStore
from sglib.runs.studies.designs import Cell, PlannedRuns, cell_name, label_prefix, seed_configs

#: Levels, label fractions and seeds per level for each profile (see the module docstring).
MAP_SIZES = {
    "paper": {
        "levels": (0, 1, 2),
        "fractions": (0.05, 0.25, 1.0),
        "seeds": {0: 5, 1: 5, 2: 5},
        "samplings": ("weighted",),
    },
    "smoke": {"levels": (0, 1), "fractions": (0.25, 1.0), "seeds": {0: 1, 1: 1}, "samplings": ("weighted", "plain")},
}
#: The compared methods: the supervised baseline, then PF.
SSL_MAP_MODES = ("baseline_no_aug", "pf")
MAP_WINDOWS = ("all", "transition")


def ssl_map_sizes(config: Config) -> dict:
    """The :data:`MAP_SIZES` entry of the config's profile."""
    return for_profile(MAP_SIZES, config.profile, "ssl-map sizes")


def level_config(config: Config, level: int) -> Config:
    """``config`` on difficulty ``level`` (level 0: the config itself when it is at level 0)."""
    return config.override(data={"synth_level": level})


def _prefix(level: int, fraction: float, sampling: str) -> str:
    """Run name prefix of one cell (:func:`cell_name`): the label-efficiency study's at level 0 where it applies."""
    if level == 0 and sampling == "weighted":
        return label_prefix(fraction)
    return f"sslmap-level{level}-{'plain' if sampling == 'plain' else label_prefix(fraction)}"


def plan(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> list[Cell]:
    """The study's cells (one per level, fraction, sampling and mode; runs one per seed);
    their runs are added to ``runner``, nothing is trained."""
    sizes = sizes or ssl_map_sizes(config)
    if config.data.road_root and any(sizes["levels"]):
        raise InputError("difficulty levels exist only for the embedded mini-ROAD (road_root is set)")
    cells = []
    for level in sizes["levels"]:
        base_config = level_config(config, level)
        seeded_configs = seed_configs(base_config, sizes["seeds"][level])
        pre = []
        for seeded in seeded_configs:
            pre.append(
                runner.pretrain(
                    seeded, cell_name("pretrain", f"sslmap-level{level}", seeded, config.override(seed=seeded.seed))
                )
            )
        for fraction in sizes["fractions"]:
            for sampling in sizes["samplings"] if fraction == 1.0 else ("weighted",):
                for mode in SSL_MAP_MODES:
                    runs = []
                    for seeded, pretrained in zip(seeded_configs, pre):
                        downstream = {"label_fraction": fraction}
                        if sampling == "plain":
                            downstream["class_weighted_sampling"] = False
                        cell = seeded.override(downstream=downstream)
                        name = cell_name(
                            mode, _prefix(level, fraction, sampling), cell, config.override(seed=seeded.seed)
                        )
                        runs.append(runner.downstream(cell, mode, name, pretrained if mode == "pf" else None))
                    cells.append(
                        Cell(
                            {
                                "level": level,
                                "fraction": fraction,
                                "sampling": sampling,
                                "mode": mode,
                                "pretrain": tuple(pre),
                            },
                            tuple(runs),
                        )
                    )
    return cells


@dataclass(frozen=True)
class SslMapCell:
    """One cell of the map, a row of its table: the cell's level, label fraction and sampling, the runs of each
    method (one per seed, paired by position) and, per subset of :data:`MAP_WINDOWS`, the windows scored and PF
    against the baseline (:func:`cell_differences`)."""

    level: int
    fraction: float
    sampling: str
    pf_runs: tuple[str, ...]
    baseline_runs: tuple[str, ...]
    windows: dict[str, int]
    comparisons: dict[str, SeedComparison]

    @property
    def seeds(self) -> int:
        """Seeds of the cell: PF's runs."""
        return len(self.pf_runs)


def cell_differences(
    pf_predictions: list[dict], base_predictions: list[dict], last_actions: np.ndarray, num_classes: int
) -> tuple[dict[str, SeedComparison], dict[str, int]]:
    """PF minus baseline weighted F1 on all and on transition windows, seed by seed.

    ``*_predictions``: per seed (paired by position), the arrays of predictions.npz
    (``index``, ``y_true``, ``y_pred``) on the same validation windows; ``last_actions``: the
    ego action of each validation window's last frame. Returns per subset the
    :func:`~sglib.analysis.evidence.seed_comparison` of the per-seed weighted F1 (its ``n``: seeds),
    and per subset its validation windows.
    """
    y_true = np.asarray(pf_predictions[0]["y_true"])
    masks = {"all": np.ones(len(y_true), bool), "transition": transition_masks(y_true, last_actions)[0]}
    for a, b in zip(pf_predictions, base_predictions):
        if not (
            np.array_equal(a["index"], b["index"])
            and np.array_equal(a["y_true"], y_true)
            and np.array_equal(b["y_true"], y_true)
        ):
            raise ValueError("PF and baseline runs were validated on different windows")

    def per_seed(saved: list[dict], mask: np.ndarray) -> list[float]:
        return [
            f1_scores(y_true[mask], np.asarray(p["y_pred"])[mask], num_classes)["weighted_f1"]
            if mask.any()
            else float("nan")
            for p in saved
        ]

    compared = {
        subset: seed_comparison(per_seed(pf_predictions, mask), per_seed(base_predictions, mask))
        for subset, mask in masks.items()
    }
    return compared, {subset: int(mask.sum()) for subset, mask in masks.items()}


def differences(store: ResultsStore, cells: list[Cell], file: str = PREDICTIONS) -> list[SslMapCell]:
    """One :class:`SslMapCell` per (level, fraction, sampling): the differences of :func:`cell_differences`,
    from the runs' predictions ``file`` alone (the validation windows' or ``test_predictions.npz``:
    labels and the ego action of each window's last frame), so no dataset is loaded."""
    rows = []
    keys = list(dict.fromkeys((c.labels["level"], c.labels["fraction"], c.labels["sampling"]) for c in cells))
    for level, fraction, sampling in keys:
        pair = {
            c.labels["mode"]: c
            for c in cells
            if (c.labels["level"], c.labels["fraction"], c.labels["sampling"]) == (level, fraction, sampling)
        }
        saved = {m: [store.load_arrays(run, file) for run in pair[m].runs] for m in SSL_MAP_MODES}
        first = saved["pf"][0]
        num_classes = len(store.load_metrics(pair["pf"].runs[0])["classes"])
        compared, windows = cell_differences(
            saved["pf"], saved["baseline_no_aug"], np.asarray(first["last_action"]), num_classes
        )
        rows.append(
            SslMapCell(
                level=level,
                fraction=fraction,
                sampling=sampling,
                pf_runs=tuple(pair["pf"].runs),
                baseline_runs=tuple(pair["baseline_no_aug"].runs),
                windows=windows,
                comparisons=compared,
            )
        )
    return rows


def ssl_map(store: ResultsStore, config: Config, sizes: dict | None = None) -> dict:
    """The map from the trained runs (:func:`sglib.runs.studies.plan.train_studies` trains all
    levels on one pool; this trains nothing); returns ``cells``, ``rows`` (:func:`differences`: :class:`SslMapCell`)
    and ``sizes``."""
    sizes = sizes or ssl_map_sizes(config)
    cells = plan(config, PlannedRuns(), sizes)
    return {"cells": cells, "rows": differences(store, cells), "sizes": sizes}
