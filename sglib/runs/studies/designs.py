"""Studies beyond the paper: label efficiency, several seeds, a split by video, and the cells,
names and planner every study builds on (the ablations: :mod:`sglib.runs.studies.ablations`).

The paper's Results report one seed on one random 80/20 split (Experimental Setup,
Training and Network Specifications). Each study here is a grid of cached runs trained
through :func:`experiments.pretrain` / :func:`experiments.downstream` under names of its
own (``ablation-conv-rgcn-pf``, ``labels-0.05-pf``, ``split-video-pf``; seeds add
``-seedN``), so no study overwrites another. A cell whose config equals the main one uses
the main run names (those of :func:`experiments.paper_runs`) and never retrains.

Tables go to paper_results/table_<study>.{csv,md}. A cell over several seeds shows the mean
± the sample standard deviation (ddof = 1) of the per-seed values; the CSV holds both. A
per-class F1 of a class with no validation sample is undefined: ``n/a`` (empty in the CSV).
How big each study is per profile is :data:`STUDY_SIZES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sglib.runs.store import results
from sglib.runs.store.results import ResultsStore
from sglib.runs.execution.experiments import needs_pretraining
from sglib.runs.execution.runner import Job
from sglib.core.config import F1_COLUMNS as COLUMNS, MODE_TITLES, MODES, Config, for_profile
from sglib.data.dataset import SequenceDataset, split_indices

#: Study sizes per profile (the grid of docs/statistics.md, "The grid"). ``ablations``: the
#: alternatives tried per factor, one factor at a time from the config's own setting;
#: ``seeds``: seeds of the main table (the comparisons the decision rule speaks about);
#: ``ablation_seeds``, ``label_seeds``,
#: ``split_seeds``: seeds of the ablation, label-efficiency and video-split tables (one in
#: the paper profile, so that the whole reproduction stays within a laptop's hour: those
#: tables say "one seed: not evidence" and no finding is drawn from them).
STUDY_SIZES = {
    "paper": {
        "ablations": {
            "conv": ("rgcn", "rgat"),
            "pooling": ("none",),
            "temporal": ("mean", "last"),
            "augment": ("none", "node_drop", "proximity_shift"),
        },
        "ablation_seeds": 1,
        "label_fractions": (0.01, 0.05, 0.10, 0.25, 1.0),
        "label_seeds": 1,
        "seeds": 5,
        "split_seeds": 1,
    },
    "smoke": {
        "ablations": {"conv": ("rgcn",), "pooling": ("none",), "temporal": ("mean",), "augment": ("none",)},
        "ablation_seeds": 1,
        "label_fractions": (0.25, 1.0),
        "label_seeds": 2,
        "seeds": 2,
        "split_seeds": 2,
    },
}

#: The methods of the label-efficiency study: SSL (encoder pretrained on all training
#: graphs) against the supervised baseline trained from scratch on the same labels.
LABEL_MODES = ("baseline_no_aug", "url", "pf")


def study_sizes(config: Config) -> dict:
    """The :data:`STUDY_SIZES` entry of the config's profile."""
    return for_profile(STUDY_SIZES, config.profile, "study sizes")


@dataclass(frozen=True)
class Cell:
    """One result of a study: what it varies (``labels``) and its downstream run per seed."""

    labels: dict
    runs: tuple[str, ...]

    def values(self, store: ResultsStore, key: str = "weighted_f1") -> np.ndarray:
        """The metric ``key`` of each seed's run in ``store``."""
        return np.array([store.load_metrics(run)[key] for run in self.runs], dtype=np.float64)

    def f1_rows(self, store: ResultsStore) -> np.ndarray:
        """(seeds, 8): per-class F1 (NaN for a class without validation samples), weighted F1."""
        rows = []
        for run in self.runs:
            m = store.load_metrics(run)
            f1 = np.where(np.asarray(m["support"]) > 0, m["f1"], np.nan)
            rows.append([*f1, m["weighted_f1"]])
        return np.array(rows, dtype=np.float64)


class SeedTable(NamedTuple):
    """A study's table before it is written (:func:`sglib.report.tables.write_seed_table`):
    ``rows`` are (key values, (seeds, columns) array)."""

    stem: str
    title: str
    keys: tuple[str, ...]
    columns: tuple[str, ...]
    rows: list
    notes: tuple[str, ...] = ()
    split: str = "Validation split"


class PlannedRuns:
    """A study's runs, each name once however many cells share it: what the planners fill and
    :func:`sglib.runs.studies.plan.train_studies` trains (:func:`sglib.runs.execution.runner.run_jobs`)."""

    def __init__(self):
        self.jobs: dict[str, Job] = {}

    def add(self, job: Job) -> str:
        """Plan ``job`` unless a job of its name is planned already; returns its name."""
        self.jobs.setdefault(job.name, job)
        return job.name

    def pretrain(self, config: Config, name: str) -> str:
        return self.add(Job("pretrain", config, name))

    def downstream(self, config: Config, mode: str, name: str, pretrained: str | None = None) -> str:
        return self.add(Job(mode, config, name, pretrained))

    def main(self, cell: Config, main: Config | None = None, prefix: str = "") -> dict[str, str]:
        """Pretraining and the four methods of ``cell``, named by :func:`cell_name` (no ``main``:
        the names of :func:`sglib.runs.execution.experiments.paper_runs`)."""
        names = {b: cell_name(b, prefix, cell, main or cell) for b in ("pretrain", *MODES)}
        self.pretrain(cell, names["pretrain"])
        for mode in MODES:
            self.downstream(cell, mode, names[mode], names["pretrain"] if needs_pretraining(mode) else None)
        return names


def cell_name(base: str, prefix: str, cell: Config, main: Config) -> str:
    """The run name of ``base`` (``pretrain`` or a mode) in a study cell: the main run's own
    name when the cell's config equals the main one (it is that run, never trained twice),
    else ``<prefix>-<base>``; seeds add ``-seedN``."""
    return results.run_name(base if cell == main else f"{prefix}-{base}", main)


def seed_configs(config: Config, seeds: int) -> list[Config]:
    """``config`` on seeds ``config.seed``, ``config.seed + 1``, ... (the split stays fixed)."""
    return [config.override(seed=config.seed + k) for k in range(seeds)]


# ------------------------------------------------------------------------ label efficiency
def label_prefix(fraction: float) -> str:
    """The name prefix of a run trained on a ``fraction`` of the labels (``labels-0.05``): the
    SSL map's level-0 cells share runs with this study through it."""
    return f"labels-{fraction:.2f}"


def plan_label_efficiency(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> list[Cell]:
    """The label-efficiency cells (fraction x method); their runs are added to ``runner``."""
    sizes = sizes or study_sizes(config)
    seeded_configs = seed_configs(config, sizes["label_seeds"])
    pretrained = [runner.pretrain(s, results.run_name("pretrain", s)) for s in seeded_configs]
    cells = []
    for fraction in sizes["label_fractions"]:
        for mode in LABEL_MODES:
            runs = []
            for seeded, pre in zip(seeded_configs, pretrained):
                cell = seeded.override(downstream={"label_fraction": fraction})
                name = cell_name(mode, label_prefix(fraction), cell, seeded)
                runs.append(runner.downstream(cell, mode, name, pre if needs_pretraining(mode) else None))
            cells.append(Cell({"fraction": fraction, "mode": mode}, tuple(runs)))
    return cells


def label_efficiency(store: ResultsStore, config: Config, sizes: dict | None = None) -> dict:
    """Weighted F1 of PF, URL and Baseline (No Aug.) trained on a class-stratified share of
    the training labels (DownstreamConfig.label_fraction; :func:`dataset.subsample_labels`).
    The encoder of PF and URL is pretrained once, without labels, on all training graphs
    (the main pretraining run: Experimental Setup), so the study asks how far SSL carries
    when labels are scarce. Fraction 1.0 is the main runs. Read from the trained runs
    (:func:`sglib.runs.studies.plan.train_studies` trains them; this trains nothing).

    Its table (:class:`SeedTable`) is paper_results/table_label_efficiency.{csv,md}; returns ``cells`` and ``table``.
    """
    sizes = sizes or study_sizes(config)
    cells = plan_label_efficiency(config, PlannedRuns(), sizes)
    rows = []
    for fraction in sizes["label_fractions"]:
        row = [c for c in cells if c.labels["fraction"] == fraction]
        train = int(store.load_metrics(row[0].runs[0])["train_sequences"])
        rows.append(((f"{fraction:g}", train), np.stack([c.values(store) for c in row], axis=1)))
    table = SeedTable(
        "table_label_efficiency",
        "Weighted F1 against the share of training labels",
        ("label fraction", "labelled sequences"),
        tuple(MODE_TITLES[m] for m in LABEL_MODES),
        rows,
    )
    return {"cells": cells, "table": table}


# -------------------------------------------------------------------------- seeds, splits
def plan_seeds(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> list[Cell]:
    """One cell per method over the profile's seeds; the runs are added to ``runner``."""
    sizes = sizes or study_sizes(config)
    per_seed = [runner.main(s) for s in seed_configs(config, sizes["seeds"])]
    return [Cell({"mode": m, "split": config.data.split}, tuple(names[m] for names in per_seed)) for m in MODES]


def seeds_table(store: ResultsStore, config: Config, sizes: dict | None = None) -> dict:
    """The paper's F1 table (Results, Downstream Task) over several training seeds: each seed
    pretrains and trains all four methods again on the same split (DataConfig.split_seed is
    fixed), so the spread is that of the training, not of the split. Seed ``config.seed`` is
    the main runs. Read from the trained runs (this trains nothing).

    Its table (:class:`SeedTable`) is paper_results/table_f1_seeds.{csv,md}; returns ``cells`` and ``table``.
    """
    cells = plan_seeds(config, PlannedRuns(), sizes)
    rows = [((MODE_TITLES[c.labels["mode"]],), c.f1_rows(store)) for c in cells]
    table = SeedTable("table_f1_seeds", "Per-class and weighted F1 over seeds", ("method",), COLUMNS, rows)
    return {"cells": cells, "table": table}


def split_report(config: Config, dataset: SequenceDataset) -> dict:
    """Which videos and how many windows of each class fall on each side of the split by
    video (ROAD split_ids ``train_split`` / ``val_split``), and which classes a side lacks."""
    video_config = config.override(data={"split": "video"})
    d = video_config.data
    labels, names = dataset.labels.numpy(), dataset.class_names
    report = {"train_split": d.train_split, "val_split": d.val_split}
    for side, index in zip(("train", "val"), split_indices(video_config, dataset)):
        support = np.bincount(labels[index], minlength=len(names))
        report[f"{side}_videos"] = sorted({dataset.ann.videos[v] for v in dataset.windows.video[index]})
        report[f"{side}_support"] = dict(zip(names, support.tolist()))
        report[f"absent_from_{side}"] = [n for n, s in zip(names, support) if s == 0]
    used = set(report["train_videos"]) | set(report["val_videos"])
    report["unused_videos"] = [v for v in dataset.ann.videos if v not in used]
    return report


def plan_video_split(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> list[Cell]:
    """One cell per (split, method) over the split seeds; the runs are added to ``runner``."""
    sizes = sizes or study_sizes(config)
    cells = []
    for split in ("random", "video"):
        per_seed = []
        for seeded in seed_configs(config, sizes["split_seeds"]):
            cell = seeded.override(data={"split": split})
            per_seed.append(runner.main(cell, seeded, f"split-{split}"))
        cells += [Cell({"mode": mode, "split": split}, tuple(names[mode] for names in per_seed)) for mode in MODES]
    return cells


def video_split(store: ResultsStore, config: Config, dataset: SequenceDataset, sizes: dict | None = None) -> dict:
    """The F1 table on a split by video (ROAD split_ids train_1 / val_1) beside the paper's
    random 80/20 split of windows, over the same seeds.

    A random split deals consecutive windows of one drive to both sides. Neighbouring
    windows (about 2 s apart at 2.4 fps) show the same agent tracks (a track lasts about
    7 s), the same road, light and weather, and the same ego-action segment (the rare
    actions come in few, long runs: docs/road_format.md), so most validation windows have a
    near-copy in training and the score rewards recognising a drive already seen rather
    than predicting the action in a new one. A split by video keeps each drive on one side;
    it can also leave a rare class out of validation, whose F1 is then reported ``n/a``. Read
    from the trained runs (this trains nothing).

    Its table (:class:`SeedTable`) is paper_results/table_f1_video_split.{csv,md}; returns ``cells``, ``table`` and
    the video split's :func:`split_report`.
    """
    report = split_report(config, dataset)
    cells = plan_video_split(config, PlannedRuns(), sizes)
    titles = {
        "random": f"random {1 - config.data.val_fraction:.0%}/{config.data.val_fraction:.0%}",
        "video": f"video {report['train_split']}/{report['val_split']}",
    }
    rows = [((titles[c.labels["split"]], MODE_TITLES[c.labels["mode"]]), c.f1_rows(store)) for c in cells]
    absent = ", ".join(report["absent_from_val"]) or "none"
    notes = (
        f"{report['val_split']} videos: {', '.join(report['val_videos'])}; "
        f"classes absent from its validation windows: {absent}.",
        f"Validation windows per class on the split by video: {report['val_support']}.",
    )
    table = SeedTable(
        "table_f1_video_split",
        "Per-class and weighted F1: random split of windows vs split by video",
        ("split", "method"),
        COLUMNS,
        rows,
        notes,
    )
    return {"cells": cells, "table": table, "split": report}
