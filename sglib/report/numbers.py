"""How a number is written for a reader, once: the site's tables (sglib.site) and docs/results.md
(sglib.report.summary) both call :func:`number` on the full-precision value.

Floats get three decimals, integers stay integers, a missing value (None, NaN) reads ``n/a``;
a nonzero float that three decimals would show as zero gets three significant digits instead
(a cosine distance of 0.000254 is not ``0.000``).
"""

from __future__ import annotations

import math
import numbers

DIGITS = 3


def number(value, digits: int = DIGITS) -> str:
    """``value`` as a reader sees it: ``0.921``, ``4031``, ``n/a``; ``digits`` decimals for a float.
    What is not a number (a name, a flag) is returned as text."""
    if value is None:
        return "n/a"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    value = float(value)
    if math.isnan(value):
        return "n/a"
    if value != 0 and abs(value) < 0.5 * 10**-digits:
        return f"{value:.{digits}g}"
    return f"{value:.{digits}f}"


def interval(value, ci, digits: int = DIGITS, signed: bool = False) -> str:
    """``0.921 [0.908, 0.932]``: a value and its interval, each by :func:`number` (``signed``:
    with a sign, ``+0.050 [-0.010, +0.100]``); a missing value reads ``n/a``, a missing bound
    (an interval that could not be computed, saved as None or NaN) ``[no interval]``."""
    shown = number(value, digits)
    if shown == "n/a":
        return shown
    sign = (lambda text: text if text.startswith("-") else f"+{text}") if signed else str
    if ci is None or any(number(b) == "n/a" for b in ci):
        return f"{sign(shown)} [no interval]"
    return f"{sign(shown)} [{sign(number(ci[0], digits))}, {sign(number(ci[1], digits))}]"
