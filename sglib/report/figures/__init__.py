"""Every figure of the paper and of the data notebooks, drawn from saved data only.

Each function returns a matplotlib Figure; :func:`save` writes it to figures/ as PNG and
PDF, or to one path. Result figures (confusion matrices, UMAP, attention) read
paper_results/ only.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib as mpl

from sglib.core.config import MODES
from sglib.core.errors import InputError
from sglib.runs.store.results import ResultsStore

PROXIMITY_COLOURS = {"visible": "#2ca02c", "near": "#ff7f0e", "near_collision": "#d62728"}

#: One colour per method, used by every figure (Okabe-Ito, colour-blind safe).
MODE_COLOURS = dict(zip(MODES, ("#999999", "#E69F00", "#0072B2", "#D55E00")))

#: Figure widths in inches for a two-column paper (IEEE: 3.5 in column, 7.16 in page).
SINGLE_COLUMN, DOUBLE_COLUMN = 3.5, 7.16
#: The smallest font size (pt) used; at the widths above every label stays readable.
MIN_FONT = 7

# every figure is drawn at print size: text is never scaled down when placed in the paper
mpl.rcParams.update(
    {
        "font.size": 8,
        "axes.titlesize": 8,
        "axes.labelsize": 8,
        "xtick.labelsize": 7,
        "ytick.labelsize": 7,
        "legend.fontsize": 7,
        "figure.titlesize": 9,
        "legend.title_fontsize": 7,
        "axes.linewidth": 0.6,
    }
)


def short_name(av_label: str) -> str:
    """'AV-TurRht' -> 'TurRht'."""
    return av_label.split("-", 1)[-1]


#: The formats :func:`save_as` writes.
FORMATS = ("png", "pdf", "svg")


def note_in_title(fig, note: str | None) -> None:
    """Add ``note`` (a run's :attr:`~sglib.runs.store.results.ResultsStore.depth_note`) to the
    figure's title, once, the title moved above everything else the figure draws (its layout
    was done without the note); None changes nothing."""
    title = fig._suptitle.get_text() if fig._suptitle is not None else ""
    if note and note not in title:
        if fig._suptitle is not None:
            fig._suptitle.set_in_layout(False)  # replaced below
        fig.draw_without_rendering()
        top = (fig.get_tightbbox().y1 + 2 / 72) / fig.get_figheight()  # 2 pt above the rest, in figure fraction
        fig.suptitle(f"{title}\n{note}" if title else note, y=top, verticalalignment="bottom", color="#b00000")
        fig._suptitle.set_in_layout(True)


def save_as(fig, path: str | Path, note: str | None = None) -> Path:
    """Write ``fig`` to ``path`` in the format of its suffix (one of :data:`FORMATS`, else
    InputError), atomically, with ``note`` in its title (:func:`note_in_title`); a PDF carries
    no creation date, so the same results give the same bytes."""
    from sglib.core.atomic import atomic_path

    path = Path(path)
    ext = path.suffix.lstrip(".").lower()
    if ext not in FORMATS:
        raise InputError(f"{path}: unsupported figure format {ext!r} (use .png, .pdf or .svg)")
    note_in_title(fig, note)
    with atomic_path(path) as tmp:
        fig.savefig(
            tmp, format=ext, dpi=150, bbox_inches="tight", metadata={"CreationDate": None} if ext == "pdf" else None
        )
    return path


def save(store: ResultsStore, fig, name: str) -> list[Path]:
    """Write ``<store's figures>/<name>.png`` and ``.pdf``, naming the store's depth note in the
    title; returns both paths."""
    return [save_as(fig, store.figures / f"{name}.{ext}", store.depth_note) for ext in ("png", "pdf")]
