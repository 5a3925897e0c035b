"""The noise floor per metric: the headline's runs made on one CPU kind against the same runs made on another.

    .venv/bin/python benchmarks/noise_floor_metrics.py BEFORE AFTER [--out benchmarks/noise_floor_metrics.json]

BEFORE and AFTER are two results folders holding the seeds study's runs (4 methods x 5 seeds under
the paper profile) trained from the same inputs on two kernel dispatches (``environment.json`` says
which: the committed results of one CPU kind and a retrain on another, or ``ATEN_CPU_CAPABILITY=default``).
For each run: the change (after minus before) of weighted F1 on all validation windows and on the
transition windows, from ``predictions.npz``; for each method, seed and explainer: the change of
AUROC against the causes of the true next action, from ``explanations/groundtruth.json``. Writes,
per metric, every change, their spread and the floor :func:`sglib.analysis.evidence.noise_floor`
gives (the largest absolute change, at least its minimum). Not part of benchmarks/run.py.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sglib.analysis.evidence import noise_floor  # noqa: E402
from sglib.analysis.transitions import transition_scores  # noqa: E402
from sglib.core.config import MODES, profile_config  # noqa: E402
from sglib.runs.reports.explanation_truth import seed_runs  # noqa: E402
from sglib.runs.reports.seed_cells import SeedMeasure  # noqa: E402


def _f1(folder: Path, run: str) -> dict[str, float]:
    with np.load(folder / run / "predictions.npz") as p:
        classes = len(json.loads((folder / run / "metrics.json").read_text())["classes"])
        scores = transition_scores(p["y_true"], p["y_pred"], p["last_action"], classes)
    return {"weighted_f1": scores["all"]["weighted_f1"], "transition_f1": scores["transition"]["weighted_f1"]}


def _auroc(folder: Path) -> dict[tuple[str, str], list[float]]:
    report = json.loads((folder / "explanations" / "groundtruth.json").read_text())
    return {
        (r["mode"], r["explainer"]): SeedMeasure.from_json(r, "auroc").per_seed
        for r in report["groundtruth"]
        if r["target"] == "true" and r["class"] == "all"
    }


def _cpu(folder: Path, run: str) -> dict:
    return json.loads((folder / run / "environment.json").read_text())["cpu"]


def changes(before: Path, after: Path) -> dict:
    runs = [run for mode in MODES for run in seed_runs(profile_config("paper"))[mode]]
    deltas: dict[str, list[dict]] = {"weighted_f1": [], "transition_f1": [], "auroc": []}
    for run in runs:
        a, b = _f1(before, run), _f1(after, run)
        for metric in ("weighted_f1", "transition_f1"):
            deltas[metric].append(
                {"run": run, "before": a[metric], "after": b[metric], "change": b[metric] - a[metric]}
            )
    old, new = _auroc(before), _auroc(after)
    for (mode, explainer), values in sorted(old.items()):
        for seed, (x, y) in enumerate(zip(values, new[(mode, explainer)])):
            deltas["auroc"].append({"run": f"{mode}/{explainer}/seed{seed}", "before": x, "after": y, "change": y - x})
    return {
        "before_cpu": _cpu(before, runs[0]),
        "after_cpu": _cpu(after, runs[0]),
        "metrics": {
            metric: {
                "changes": rows,
                "n": len(rows),
                "largest": float(np.max(np.abs([r["change"] for r in rows]))),
                "spread_sd": float(np.std([r["change"] for r in rows], ddof=1)),
                "floor": noise_floor([r["change"] for r in rows]),
            }
            for metric, rows in deltas.items()
        },
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("noise_floor_metrics.json"))
    args = parser.parse_args(argv)
    result = changes(args.before, args.after)
    args.out.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    print(json.dumps({m: {k: v for k, v in r.items() if k != "changes"} for m, r in result["metrics"].items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
