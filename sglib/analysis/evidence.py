"""Seeds as the unit of evidence: two methods compared over their training seeds, the adjustment
of a declared family of comparisons, and the one decision rule that turns a comparison into a
finding (docs/statistics.md; issues 25 and 32).

The interval is a t-interval over the per-seed paired differences (Bouthillier et al. 2021,
"Accounting for Variance in Machine Learning Benchmarks"; Dror et al. 2018, "The Hitchhiker's
Guide to Testing Statistical Significance in NLP"); the probability of improvement and its
stratified bootstrap interval are those of Agarwal et al. 2021, "Deep Reinforcement Learning at
the Edge of the Statistical Precipice". Within a family (:mod:`sglib.analysis.families`) the
p-values are adjusted by Holm's step-down method and each interval is taken at the confidence
Holm tests its comparison at (docs/statistics.md, "Families and their adjustment"). Four
verdicts (:data:`VERDICTS`): better and worse need the whole adjusted interval beyond the noise
floor, equivalent needs it inside the margin, anything else is inconclusive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import stdtr, stdtrit

CONFIDENCE = 0.95
#: The smallest noise floor, whatever the retrained runs measured.
NOISE_FLOOR_MIN = 0.01
#: Resamples of the stratified bootstrap of P(improvement) (rliable's default is 50 000; 5 seeds
#: per side have 126 distinct resamples each, so more resamples change nothing visible).
BOOTSTRAP_REPS = 2000
#: The four words of the decision rule (docs/statistics.md, "The decision rule").
VERDICTS = ("better", "worse", "equivalent", "inconclusive")


def probability_of_improvement(a, b) -> float:
    """P(a > b) over all pairs (i, j) of values, a tie counting 1/2 (Agarwal et al. 2021); NaN if
    either side is empty."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if not (a.size and b.size):
        return float("nan")
    wins = (a[:, None] > b[None, :]) + 0.5 * (a[:, None] == b[None, :])
    return float(wins.mean())


def probability_of_improvement_interval(
    a, b, *, confidence: float = CONFIDENCE, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> tuple[float, float]:
    """Percentile interval of :func:`probability_of_improvement` under rliable's stratified
    bootstrap (Agarwal et al. 2021): the runs of each side are resampled with replacement,
    independently, ``reps`` times from a generator seeded with ``seed``; NaN with fewer than 2
    runs on a side."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    ra = a[rng.integers(0, a.size, (reps, a.size))][:, :, None]
    rb = b[rng.integers(0, b.size, (reps, b.size))][:, None, :]
    values = ((ra > rb) + 0.5 * (ra == rb)).mean(axis=(1, 2))
    tail = 50 * (1 - confidence)
    lo, hi = np.percentile(values, [tail, 100 - tail])
    return float(lo), float(hi)


def _standard_error(d: np.ndarray) -> float:
    """s / sqrt(n) with the n - 1 standard deviation, the same bits as ``scipy.stats.sem``."""
    return float(np.std(d, ddof=1) / np.sqrt(d.size))


def _no_spread(d: np.ndarray) -> bool:
    """The differences are equal up to rounding (their standard error below 1e-12 of their size)."""
    return _standard_error(d) <= 1e-12 * max(1.0, float(np.abs(d).max()))


def t_interval(differences, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """mean +- t_{(1+confidence)/2, n-1} s / sqrt(n) over ``differences``; NaN for n < 2, the
    point (mean, mean) when they do not spread (``scipy.stats.t.interval`` gives NaN there).
    The t quantiles are ``scipy.special.stdtrit``'s, as ``scipy.stats.t`` computes them (the same
    bits; importing scipy.stats would cost every notebook's kernel most of a second)."""
    d = np.asarray(differences, dtype=np.float64)
    if d.size < 2:
        return float("nan"), float("nan")
    mean, sem = float(d.mean()), _standard_error(d)
    if _no_spread(d):
        return mean, mean
    lo, hi = (stdtrit(d.size - 1, q) * sem + mean for q in ((1.0 - confidence) / 2, (1.0 + confidence) / 2))
    return float(lo), float(hi)


def t_p_value(differences) -> float:
    """Two-sided p of the paired t-test of mean 0 (the test :func:`t_interval` inverts: the
    interval at confidence 1 - a excludes 0 exactly when p < a); NaN for n < 2, 0 or 1 for
    differences that do not spread (a non-zero or a zero mean). Computed as
    ``scipy.stats.ttest_1samp(d, 0).pvalue`` is (the central second moment times n / (n - 1) as the
    variance, the tail from ``scipy.special.stdtr``), to the same bits."""
    d = np.asarray(differences, dtype=np.float64)
    if d.size < 2:
        return float("nan")
    if _no_spread(d):
        return 0.0 if d.mean() != 0 else 1.0
    n = float(d.size)
    variance = np.mean((d - d.mean(keepdims=True)) ** 2) * (n / (n - 1.0))
    t = d.mean() / np.sqrt(variance / n)
    return float(2 * stdtr(n - 1.0, -abs(t)))


@dataclass(frozen=True)
class SeedComparison:
    """Per-seed values ``a`` and ``b`` of one metric compared, paired by position (:func:`seed_comparison`).

    ``a``, ``b`` and ``differences`` (a_i - b_i) hold the kept seeds, ``n`` counts them, ``dropped`` lists the
    positions left out for NaN; ``ci`` is the unadjusted :func:`t_interval` at ``confidence``, ``p`` its
    :func:`t_p_value`; ``probability_of_improvement`` comes with its stratified bootstrap interval."""

    a: list[float]
    b: list[float]
    differences: list[float]
    n: int
    mean_a: float
    mean_b: float
    difference: float
    ci: tuple[float, float]
    confidence: float
    p: float
    probability_of_improvement: float
    probability_of_improvement_ci: tuple[float, float]
    dropped: list[int]

    def adjusted(self, p_adjusted: float, confidence: float, family_size: int) -> AdjustedComparison:
        """This comparison within a family of ``family_size`` (:func:`adjust_family`): Holm's ``p_adjusted`` and
        the t-interval at the ``confidence`` Holm tests it at."""
        return AdjustedComparison(
            **vars(self),
            p_adjusted=p_adjusted,
            adjusted_confidence=confidence,
            adjusted_ci=t_interval(self.differences, confidence),
            family_size=family_size,
        )


@dataclass(frozen=True)
class AdjustedComparison(SeedComparison):
    """A :class:`SeedComparison` adjusted within its declared family (:func:`adjust_family`): ``p_adjusted``
    (:func:`holm`), ``adjusted_confidence`` (:func:`holm_confidences`), ``adjusted_ci`` (the t-interval at that
    confidence) and ``family_size`` (m)."""

    p_adjusted: float
    adjusted_confidence: float
    adjusted_ci: tuple[float, float]
    family_size: int


def seed_comparison(a, b, *, confidence: float = CONFIDENCE) -> SeedComparison:
    """Compare per-seed values ``a`` and ``b`` of one metric, paired by position (seed i of both
    was trained with the same seed on the same split): a :class:`SeedComparison`, NaN positions of
    either side left out."""
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"seed_comparison pairs seeds by position: {a.size} values against {b.size}")
    keep = ~(np.isnan(a) | np.isnan(b))
    a, b = a[keep], b[keep]
    differences = a - b
    n = int(differences.size)
    return SeedComparison(
        a=a.tolist(),
        b=b.tolist(),
        differences=differences.tolist(),
        n=n,
        mean_a=float(a.mean()) if n else float("nan"),
        mean_b=float(b.mean()) if n else float("nan"),
        difference=float(differences.mean()) if n else float("nan"),
        ci=t_interval(differences, confidence),
        confidence=confidence,
        p=t_p_value(differences),
        probability_of_improvement=probability_of_improvement(a, b),
        probability_of_improvement_ci=probability_of_improvement_interval(a, b, confidence=confidence),
        dropped=np.flatnonzero(~keep).tolist(),
    )


def holm(p_values) -> np.ndarray:
    """Holm's (1979) step-down adjusted p-values: with the m p-values sorted, the k-th smallest
    becomes max over j <= k of min(1, (m - j + 1) p_(j)). A NaN p (no test: fewer than 2 seeds)
    stays NaN and still counts in m, since the comparison was declared."""
    p = np.asarray(p_values, dtype=np.float64)
    order = np.argsort(np.nan_to_num(p, nan=1.0), kind="stable")
    steps = np.minimum(1.0, (p.size - np.arange(p.size)) * np.nan_to_num(p[order], nan=1.0))
    adjusted = np.empty(p.size)
    adjusted[order] = np.maximum.accumulate(steps)
    return np.where(np.isnan(p), np.nan, adjusted)


def holm_confidences(p_values, confidence: float = CONFIDENCE) -> np.ndarray:
    """The confidence at which Holm tests each comparison: the k-th smallest p (k = 1..m) is
    tested at a = (1 - confidence) / (m - k + 1) until the first that fails; that one and every
    later one keep the threshold of the failure. An interval at 1 - a excludes 0 exactly when Holm
    rejects (docs/statistics.md, "Families and their adjustment")."""
    p = np.nan_to_num(np.asarray(p_values, dtype=np.float64), nan=1.0)
    order = np.argsort(p, kind="stable")
    levels = (1 - confidence) / (p.size - np.arange(p.size))
    failed = np.flatnonzero(p[order] >= levels)
    if failed.size:
        levels[failed[0] :] = levels[failed[0]]
    out = np.empty(p.size)
    out[order] = 1 - levels
    return out


def adjust_family(comparisons: list[SeedComparison], confidence: float = CONFIDENCE) -> list[AdjustedComparison]:
    """Each :func:`seed_comparison` of one declared family adjusted within it (:meth:`SeedComparison.adjusted`):
    ``p_adjusted`` by :func:`holm`, the interval at the confidence of :func:`holm_confidences`."""
    p = [c.p for c in comparisons]
    return [
        c.adjusted(float(q), float(level), len(comparisons))
        for c, q, level in zip(comparisons, holm(p), holm_confidences(p, confidence))
    ]


def noise_floor(deltas: list[float]) -> float:
    """The larger of max |delta| and :data:`NOISE_FLOOR_MIN`; ``deltas`` are the weighted-F1
    changes (retrained minus committed) measured by ``sglib verify``. No deltas give the minimum;
    a NaN delta (a run that gave no F1) is an error, not a small change."""
    values = np.abs(np.asarray(deltas, dtype=np.float64))
    if np.isnan(values).any():
        raise ValueError("noise_floor: a delta is NaN; a retrained run gave no weighted F1")
    return float(max(values.max(initial=0.0), NOISE_FLOOR_MIN))


def verdict(comparison: AdjustedComparison, floor: float, margin: float) -> str:
    """One of :data:`VERDICTS` from the family-adjusted interval of :func:`adjust_family`:
    "better" when its lower bound is above 0 and above ``floor``, "worse" when its upper bound is
    below 0 and below -``floor``, "equivalent" when it lies inside (-``margin``, ``margin``) (two
    one-sided tests), else "inconclusive" (no interval included)."""
    lo, hi = comparison.adjusted_ci
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "inconclusive"
    if lo > max(floor, 0.0):
        return "better"
    if hi < -max(floor, 0.0):
        return "worse"
    return "equivalent" if -margin < lo and hi < margin else "inconclusive"


def _why_inconclusive(lo: float, hi: float, floor: float) -> str:
    """Why an interval decides nothing (:func:`verdict` said inconclusive)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "no interval with fewer than 2 seeds"
    if lo <= 0 <= hi:
        return "the interval includes 0 and reaches beyond the margin"
    return "the interval excludes 0 but reaches inside the noise floor"


def finding(
    name_a: str,
    name_b: str,
    comparison: AdjustedComparison,
    floor: float,
    margin: float,
    *,
    metric: str = "weighted F1",
    where: str = "",
) -> str:
    """One Markdown sentence from an adjusted comparison's numbers and its :func:`verdict`; the
    only place where a comparison is put into words."""
    word = verdict(comparison, floor, margin)
    lo, hi = comparison.adjusted_ci
    n = comparison.n
    defined = math.isfinite(lo) and math.isfinite(hi)
    interval = f"[{lo:+.3f}, {hi:+.3f}]" if defined else "[no interval]"
    p_lo, p_hi = comparison.probability_of_improvement_ci
    improvement = f"P(improvement) {comparison.probability_of_improvement:.2f}" + (
        f" [{p_lo:.2f}, {p_hi:.2f}]" if math.isfinite(p_lo) else ""
    )
    p_adjusted = comparison.p_adjusted
    details = [
        f"{100 * comparison.adjusted_confidence:.1f} % interval, Holm over {comparison.family_size}",
        f"adjusted p {p_adjusted:.3f}" if math.isfinite(p_adjusted) else "no p",
        improvement,
        f"noise floor {floor:.3f}",
        f"margin {margin:.3f}",
    ]
    if comparison.dropped:
        details.append(f"{len(comparison.dropped)} seed(s) dropped for NaN")
    if word == "equivalent":
        details.append(f"{interval} lies inside +-{margin:.3f}: two one-sided tests")
    if word == "inconclusive":
        details.append(_why_inconclusive(lo, hi, floor))
    scope = f" in {metric}" + (f" {where}" if where else "")
    head = {
        "better": f"{name_a} is better than {name_b}",
        "worse": f"{name_a} is worse than {name_b}",
        "equivalent": f"{name_a} and {name_b} are equivalent",
        "inconclusive": f"{name_a} against {name_b} is inconclusive",
    }[word]
    return (
        f"{head}{scope}: {comparison.difference:+.3f} {interval} over {n} seed{'' if n == 1 else 's'}"
        f" ({'; '.join(details)})."
    )


#: The keys of a decided row (:func:`sglib.analysis.families.decide`) that :func:`finding` reads.
FINDING_KEYS = ("name_a", "name_b", "comparison", "floor", "margin", "metric", "where")


def findings_markdown(rows) -> str:
    """A Markdown bullet list of :func:`finding` sentences; each row is a mapping with (at least)
    the :data:`FINDING_KEYS`, as :func:`sglib.analysis.families.decide` returns them."""
    return "\n".join(f"- {finding(**{k: row[k] for k in FINDING_KEYS if k in row})}" for row in rows)
