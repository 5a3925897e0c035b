"""Bootstrap confidence intervals over sequences and CSV tables with intervals, shared by
the explanation metrics (sglib.analysis.occlusion) and the retrieval metrics (sglib.analysis.retrieval)."""

from __future__ import annotations

import csv
import io

import numpy as np

BOOTSTRAP = 1000
CONFIDENCE = 0.95


def resample(n: int, n_boot: int = BOOTSTRAP, seed: int = 0) -> np.ndarray:
    """(n_boot, n) indices of a seeded bootstrap over ``n`` items (with replacement)."""
    return np.random.default_rng(seed).integers(0, n, size=(n_boot, n))


def interval(samples: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile interval of bootstrap ``samples`` (NaN samples ignored; NaN if none)."""
    samples = np.asarray(samples, dtype=np.float64)
    samples = samples[~np.isnan(samples)]
    if not len(samples):
        return float("nan"), float("nan")
    tail = 50 * (1 - confidence)
    lo, hi = np.percentile(samples, [tail, 100 - tail])
    return float(lo), float(hi)


def ci_table(rows: list[dict], plain: tuple[str, ...], with_ci: tuple[str, ...]) -> str:
    """CSV of ``rows``: the ``plain`` columns, then each ``with_ci`` value with its interval
    (``name``, ``name_lo``, ``name_hi``); missing values are empty cells."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([*plain, *(c for n in with_ci for c in (n, f"{n}_lo", f"{n}_hi"))])
    for row in rows:
        cells = [_cell(row[n]) for n in plain]
        for n in with_ci:
            cells += [_cell(v) for v in (row[n], *(row.get(f"{n}_ci") or (None, None)))]
        writer.writerow(cells)
    return out.getvalue()


def _cell(value) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return ""
    return f"{value:.4f}" if isinstance(value, float) else str(value)
