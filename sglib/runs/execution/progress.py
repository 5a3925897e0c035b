"""Live progress of training: one ``sglib: ...`` line on stderr per event.

Stderr, flushed at once, because papermill streams a notebook's stderr as it runs
(``log_output``) and the pool's workers inherit it: a run that starts or ends, a study's
runs done / total, show up while ``sglib reproduce`` works.
"""

from __future__ import annotations

import sys


def report(message: str) -> None:
    """Print ``sglib: <message>`` on stderr now."""
    print(f"sglib: {message}", file=sys.stderr, flush=True)
