"""How a number is written for a reader, once: the site's tables (sglib.site) and docs/results.md
(sglib.report.summary) both call :func:`number` on the full-precision value.

Floats get three decimals, integers stay integers, a missing value (None, NaN) reads ``n/a`` (:data:`MISSING`,
which every table and figure writes, through :func:`formatted` where it keeps its own format);
a nonzero float that three decimals would show as zero gets three significant digits instead
(a cosine distance of 0.000254 is not ``0.000``).
"""

from __future__ import annotations

import math
import numbers

DIGITS = 3
#: How a missing number (None, NaN: not computed, or undefined) reads, in every table and figure.
MISSING = "n/a"


def missing(value) -> bool:
    """Whether ``value`` is a missing number: None or NaN."""
    return value is None or (isinstance(value, numbers.Real) and math.isnan(value))


def formatted(value, spec: str) -> str:
    """``value`` in the format ``spec`` (``.3f``, ``+.3f``), or :data:`MISSING`."""
    return MISSING if missing(value) else format(value, spec)


def number(value, digits: int = DIGITS) -> str:
    """``value`` as a reader sees it: ``0.921``, ``4031``, ``n/a``; ``digits`` decimals for a float.
    What is not a number (a name, a flag) is returned as text."""
    if missing(value):
        return MISSING
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    value = float(value)
    if value != 0 and abs(value) < 0.5 * 10**-digits:
        return f"{value:.{digits}g}"
    return f"{value:.{digits}f}"


def interval(value, ci, digits: int = DIGITS, signed: bool = False) -> str:
    """``0.921 [0.908, 0.932]``: a value and its interval, each by :func:`number` (``signed``:
    with a sign, ``+0.050 [-0.010, +0.100]``); a missing value reads ``n/a``, a missing bound
    (an interval that could not be computed, saved as None or NaN) ``[no interval]``."""
    if missing(value):
        return MISSING
    shown = number(value, digits)
    sign = (lambda text: text if text.startswith("-") else f"+{text}") if signed else str
    if ci is None or any(missing(b) for b in ci):
        return f"{sign(shown)} [no interval]"
    return f"{sign(shown)} [{sign(number(ci[0], digits))}, {sign(number(ci[1], digits))}]"
