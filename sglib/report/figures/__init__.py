"""Every figure of the paper and of the data notebooks, drawn from saved data only.

Each function returns a matplotlib Figure; :func:`save` writes it to figures/ as PNG and
PDF. Result figures (confusion matrices, UMAP, attention) read paper_results/ only.
"""

from __future__ import annotations

from pathlib import Path

from sglib.core import paths

SHORT_CLASS_NAMES = ("Stop", "Mov", "TurRht", "TurLft", "MovRht", "MovLft", "Ovtak")
PROXIMITY_COLOURS = {"visible": "#2ca02c", "near": "#ff7f0e", "near_collision": "#d62728"}


def short_name(av_label: str) -> str:
    """'AV-TurRht' -> 'TurRht'."""
    return av_label.split("-", 1)[-1]


def save(fig, name: str) -> list[Path]:
    """Write ``figures/<name>.png`` and ``.pdf``; returns both paths."""
    from sglib.core.atomic import atomic_path

    folder = paths.figures_dir()
    written = []
    for ext in ("png", "pdf"):
        target = folder / f"{name}.{ext}"
        with atomic_path(target) as tmp:
            # no creation date in the PDF: the same results give the same bytes
            fig.savefig(tmp, format=ext, dpi=150, bbox_inches="tight", metadata={"CreationDate": None} if ext == "pdf" else None)
        written.append(target)
    return written
