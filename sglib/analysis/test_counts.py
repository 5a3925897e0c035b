"""How much evidence a test split holds: windows, transition windows and windows per class, per part.

Counted from the annotation file the way the dataset cuts it (:func:`sglib.data.windows.make_windows` with the
config's downsampling, window length and stride; the next kept frame's label) and split into transition and
steady windows as :mod:`sglib.analysis.transitions` does. The parts are the videos' split ids other than
``test`` (mini-ROAD's test split, :mod:`sglib.synth.test_split`); ``all`` is every window.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from sglib.core.config import DataConfig
from sglib.data import road
from sglib.data.windows import make_windows
from sglib.analysis.transitions import last_frame_actions, transition_masks
from sglib.synth.test_split import write_annotations

#: What a test split must hold at each difficulty level (issue 32, item 1).
MIN_TRANSITIONS = 500
MIN_PER_CLASS = 100


def window_counts(root, data: DataConfig | None = None) -> dict:
    """``{part: {videos, windows, transitions, steady, per_class, transitions_per_class}}`` of the ROAD folder
    (or annotation file) ``root``; ``data`` gives the windowing (default: the paper's)."""
    d = data or DataConfig()
    ann = road.load_annotations(root)
    windows = make_windows(ann, downsample=d.downsample, seq_len=d.seq_len, stride=d.stride)
    transition, steady = transition_masks(windows.label, last_frame_actions(SimpleNamespace(ann=ann, windows=windows)))
    names = list(ann.labels[road.EGO_TYPE])
    parts = sorted({s for v in ann.videos for s in ann.split_ids[v]} - {"test"})
    out = {}
    for part in ["all", *parts]:
        members = [i for i, v in enumerate(ann.videos) if part == "all" or part in ann.split_ids[v]]
        mask = np.isin(windows.video, members)

        def per_class(m):
            return dict(zip(names, np.bincount(windows.label[m], minlength=len(names)).tolist()))

        out[part] = {
            "videos": len(members),
            "windows": int(mask.sum()),
            "transitions": int((mask & transition).sum()),
            "steady": int((mask & steady).sum()),
            "per_class": per_class(mask),
            "transitions_per_class": per_class(mask & transition),
        }
    return out


def planned_counts(profile: str = "paper", seed: int = 0, level: int = 0, data: DataConfig | None = None) -> dict:
    """:func:`window_counts` of the (profile, seed, level) test split, simulated but not rendered: the same
    annotation file as :func:`sglib.synth.test_split.ensure_test_split` writes, without its images."""
    with tempfile.TemporaryDirectory(prefix="sglib-test-counts-") as tmp:
        return window_counts(write_annotations(Path(tmp), profile, seed, level), data)


def shortfalls(counts: dict, part: str = "all") -> list[str]:
    """What ``counts[part]`` lacks of :data:`MIN_TRANSITIONS` and :data:`MIN_PER_CLASS` (classes with windows)."""
    c = counts[part]
    short = [f"{c['transitions']} transition windows < {MIN_TRANSITIONS}"] if c["transitions"] < MIN_TRANSITIONS else []
    return short + [
        f"{n} {name} windows < {MIN_PER_CLASS}" for name, n in c["per_class"].items() if 0 < n < MIN_PER_CLASS
    ]
