"""A report's cell over seeds: each measure as a :class:`SeedMeasure` (mean, t-interval, every seed's value),
written flat into the report's JSON row as ``<m>``, ``<m>_ci`` and ``<m>_per_seed`` (:func:`over_seeds`)
and read back by :meth:`SeedMeasure.from_json`; the explanation and counterfactual reports share it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sglib.analysis.evidence import seed_comparison


@dataclass(frozen=True)
class SeedMeasure:
    """One measure of a cell: the mean over the seeds where it is defined, its t-interval over them
    (that of :func:`~sglib.analysis.evidence.seed_comparison` against 0; NaN under 2 seeds, None once
    saved) and every seed's value, seeds in run order (NaN where undefined)."""

    mean: float | None
    ci: list[float | None]
    per_seed: list[float | None]

    def to_json(self, name: str) -> dict:
        """The measure's columns of a report row."""
        return {name: self.mean, f"{name}_ci": list(self.ci), f"{name}_per_seed": list(self.per_seed)}

    @classmethod
    def from_json(cls, row: dict, name: str) -> SeedMeasure:
        """Measure ``name`` of a report row (:meth:`to_json`)."""
        return cls(row[name], row[f"{name}_ci"], row[f"{name}_per_seed"])


def over_seeds(per_seed: list[dict | None], measures, counts) -> dict:
    """One cell's row from its per-seed figures (None: the seed had no window in the cell): each of
    ``measures`` as a :class:`SeedMeasure`, each of ``counts`` as its per-seed list (0 where the seed
    had none); ``seeds``: the seeds defining the first measure."""
    out = {}
    for i, m in enumerate(measures):
        values = [float("nan") if s is None else float(s[m]) for s in per_seed]
        c = seed_comparison(values, np.zeros(len(values)))
        out.update(SeedMeasure(c.mean_a, list(c.ci), values).to_json(m))
        if i == 0:
            out["seeds"] = c.n
    out.update({n: [0 if s is None else int(s[n]) for s in per_seed] for n in counts})
    return out
