"""The ablation study of PF: one encoder factor changed at a time from the default (paper,
Conclusion, Encoder Design: "an extensive ablation study on different layer types"). Each cell
is a pretraining and a PF run under its own names (``ablation-conv-rgcn-pf``); the default cell
is the main runs. :func:`plan` adds the cells' runs to a planner; :func:`ablation_table` reads
the trained runs into the table, and trains nothing.
"""

from __future__ import annotations

import numpy as np

from sglib.core.config import Config, PretrainConfig
from sglib.core.errors import InputError
from sglib.runs.store.results import ResultsStore
from sglib.runs.studies.designs import Cell, PlannedRuns, SeedTable, cell_name, seed_configs, study_sizes

#: Augmentation settings of the ablation: which of the two pretraining augmentations stay on.
AUGMENTATIONS = {
    "both": (True, True),
    "node_drop": (True, False),
    "proximity_shift": (False, True),
    "none": (False, False),
}


def _default_setting(config: Config, factor: str) -> str:
    if factor == "augment":
        on = (config.pretrain.node_drop > 0, config.pretrain.proximity_shift > 0)
        return next(name for name, flags in AUGMENTATIONS.items() if flags == on)
    return getattr(config.model, factor)


def _ablation_override(config: Config, factor: str, setting: str) -> dict:
    """Config sections that set one factor; augmentations keep the config's probabilities."""
    if factor == "augment":
        if setting not in AUGMENTATIONS:
            raise InputError(f"unknown augmentation setting {setting!r} (choose from {', '.join(AUGMENTATIONS)})")
        drop, shift = AUGMENTATIONS[setting]
        own, paper = (
            config.pretrain,
            PretrainConfig(),
        )  # an augmentation the config has off comes back at the paper's rate
        return {
            "pretrain": {
                "node_drop": (own.node_drop or paper.node_drop) if drop else 0.0,
                "proximity_shift": (own.proximity_shift or paper.proximity_shift) if shift else 0.0,
            }
        }
    if factor not in ("conv", "pooling", "temporal"):
        raise InputError(f"unknown ablation factor {factor!r} (choose from conv, pooling, temporal, augment)")
    return {"model": {factor: setting}}


def plan(config: Config, runner: PlannedRuns, sizes: dict | None = None) -> list[list[Cell]]:
    """The ablation cells, one block per factor (the default setting first); their runs
    are added to ``runner``, nothing is trained."""
    sizes = sizes or study_sizes(config)
    blocks = []
    for factor, alternatives in sizes["ablations"].items():
        default = _default_setting(config, factor)
        block = []
        for setting in (default, *(a for a in alternatives if a != default)):
            pf_runs, pretrain_runs = [], []
            for seeded in seed_configs(config, sizes["ablation_seeds"]):
                cell = seeded.override(**_ablation_override(seeded, factor, setting))
                prefix = f"ablation-{factor}-{setting}"
                pretrain_runs.append(runner.pretrain(cell, cell_name("pretrain", prefix, cell, seeded)))
                pf_runs.append(runner.downstream(cell, "pf", cell_name("pf", prefix, cell, seeded), pretrain_runs[-1]))
            block.append(
                Cell(
                    {
                        "factor": factor,
                        "setting": setting,
                        "default": setting == default,
                        "pretrain": tuple(pretrain_runs),
                    },
                    tuple(pf_runs),
                )
            )
        blocks.append(block)
    return blocks


def ablation_table(store: ResultsStore, config: Config, sizes: dict | None = None) -> dict:
    """PF with one encoder factor changed at a time (paper, Conclusion, Encoder Design), read
    from the saved runs (trained first by :func:`sglib.runs.studies.plan.train_studies`; a
    missing one is an InputError): convolution (mrgin | rgcn | rgat), pooling (sag | none),
    temporal module (lstm_attn | mean | last) and the pretraining augmentations (both |
    node_drop | proximity_shift | none). Each cell pretrains its own encoder and fine-tunes it;
    the default cell is the main pretraining and PF run. With no augmentation the two InfoNCE
    views are identical: the positive pair is trivially aligned and the loss only pushes
    different sequences apart, so contrastive pretraining degenerates to instance
    discrimination without invariance. The cell is still reported.

    Its table (:class:`SeedTable`) is paper_results/table_ablations.{csv,md}; returns ``cells`` and ``table``.
    """
    blocks = plan(config, PlannedRuns(), sizes)
    cells, rows = [], []
    for block in blocks:
        reference = block[0].values(store).mean()
        for cell in block:
            f1 = cell.values(store)
            setting = cell.labels["setting"] + (" (default)" if cell.labels["default"] else "")
            rows.append(((cell.labels["factor"], setting, " ".join(cell.runs)), np.stack([f1, f1 - reference], axis=1)))
        cells += block
    notes = ("Δ: weighted F1 minus the default setting's (mean over seeds). augment none: identical InfoNCE views.",)
    table = SeedTable(
        "table_ablations",
        "PF ablations: one factor at a time from the default",
        ("factor", "setting", "PF run"),
        ("weighted F1", "Δ vs default"),
        rows,
        notes,
    )
    return {"cells": cells, "table": table}
