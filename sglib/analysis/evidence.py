"""Seeds as the unit of evidence: two methods compared over their training seeds, and the one
decision rule that turns a comparison into a finding (docs/statistics.md; issue 25).

The interval is a t-interval over the per-seed paired differences (Bouthillier et al. 2021,
"Accounting for Variance in Machine Learning Benchmarks"; Dror et al. 2018, "The Hitchhiker's
Guide to Testing Statistical Significance in NLP"); the probability of improvement is that of
Agarwal et al. 2021, "Deep Reinforcement Learning at the Edge of the Statistical Precipice".
A difference counts only when its interval excludes 0 and it exceeds the noise floor, the
largest weighted-F1 change of the paper's runs retrained on another CPU kernel dispatch.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import scipy.stats

CONFIDENCE = 0.95
#: The smallest noise floor, whatever the retrained runs measured.
NOISE_FLOOR_MIN = 0.01


def probability_of_improvement(a, b) -> float:
    """P(a > b) over all pairs (i, j) of values, a tie counting 1/2 (Agarwal et al. 2021); NaN if
    either side is empty."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if not (a.size and b.size):
        return float("nan")
    wins = (a[:, None] > b[None, :]) + 0.5 * (a[:, None] == b[None, :])
    return float(wins.mean())


def seed_comparison(a, b, *, confidence: float = CONFIDENCE) -> dict:
    """Compare per-seed values ``a`` and ``b`` of one metric, paired by position (seed i of both
    was trained with the same seed on the same split).

    Positions where either value is NaN are left out and listed in ``dropped``; ``a``, ``b`` and
    ``differences`` (a_i - b_i) hold the kept seeds, ``n`` counts them. ``ci`` is the t-interval
    over the differences (mean +- t_{(1+confidence)/2, n-1} s / sqrt(n)); NaN for n < 2.
    """
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"seed_comparison pairs seeds by position: {a.size} values against {b.size}")
    keep = ~(np.isnan(a) | np.isnan(b))
    a, b = a[keep], b[keep]
    differences = a - b
    n = int(differences.size)
    mean = float(differences.mean()) if n else float("nan")
    ci = (float("nan"), float("nan"))
    if n >= 2:
        sem = float(scipy.stats.sem(differences))
        # With no spread over seeds the interval shrinks to its centre (t.interval gives NaN).
        ci = (mean, mean) if sem == 0 else tuple(
            float(x) for x in scipy.stats.t.interval(confidence, n - 1, loc=mean, scale=sem))
    return {"a": a.tolist(), "b": b.tolist(), "differences": differences.tolist(), "n": n,
            "mean_a": float(a.mean()) if n else float("nan"), "mean_b": float(b.mean()) if n else float("nan"),
            "difference": mean, "ci": ci, "confidence": confidence,
            "probability_of_improvement": probability_of_improvement(a, b),
            "dropped": np.flatnonzero(~keep).tolist()}


def noise_floor(deltas: list[float]) -> float:
    """The larger of max |delta| and :data:`NOISE_FLOOR_MIN`; ``deltas`` are the weighted-F1
    changes (retrained minus committed) measured by ``sglib verify``. No deltas give the minimum;
    a NaN delta (a run that gave no F1) is an error, not a small change."""
    values = np.abs(np.asarray(deltas, dtype=np.float64))
    if np.isnan(values).any():
        raise ValueError("noise_floor: a delta is NaN; a retrained run gave no weighted F1")
    return float(max(values.max(initial=0.0), NOISE_FLOOR_MIN))


def verdict(comparison: dict, floor: float) -> str:
    """"better" when the interval lies above 0 and |difference| > ``floor``, "worse" when it
    lies below 0 and |difference| > ``floor``, else "level" (an undefined interval included)."""
    lo, hi = comparison["ci"]
    difference = comparison["difference"]
    if not (math.isfinite(lo) and math.isfinite(hi)) or not abs(difference) > floor:
        return "level"
    return "better" if lo > 0 else "worse" if hi < 0 else "level"


def finding(name_a: str, name_b: str, comparison: dict, floor: float, *, metric: str = "weighted F1",
            where: str = "") -> str:
    """One Markdown sentence from the comparison's numbers and its :func:`verdict`; the only
    place where a comparison is put into words."""
    word = verdict(comparison, floor)
    lo, hi = comparison["ci"]
    n = comparison["n"]
    defined = math.isfinite(lo) and math.isfinite(hi)
    interval = f"[{lo:+.3f}, {hi:+.3f}]" if defined else "[no interval]"
    details = [f"P(improvement) {comparison['probability_of_improvement']:.2f}", f"noise floor {floor:.3f}"]
    if comparison.get("dropped"):
        details.append(f"{len(comparison['dropped'])} seed(s) dropped for NaN")
    if word == "level":
        details.append("the interval is undefined with fewer than 2 seeds" if not defined
                       else "the interval includes 0" if lo <= 0 <= hi
                       else "the difference is within the noise floor")
    scope = f" in {metric}" + (f" {where}" if where else "")
    head = f"{name_a} and {name_b} are level{scope}" if word == "level" else f"{name_a} is {word} than {name_b}{scope}"
    return (f"{head}: {comparison['difference']:+.3f} {interval} over {n} seed{'' if n == 1 else 's'}"
            f" ({'; '.join(details)}).")


def findings_markdown(rows) -> str:
    """A Markdown bullet list of :func:`finding` sentences; each row is a mapping of its
    arguments (``name_a``, ``name_b``, ``comparison``, ``floor``, optional ``metric``, ``where``)
    or a tuple ``(name_a, name_b, comparison, floor)``."""
    return "\n".join(f"- {finding(**row) if isinstance(row, Mapping) else finding(*row)}" for row in rows)
