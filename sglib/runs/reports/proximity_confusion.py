"""Exact against estimated proximity on mini-ROAD (notebook 01), kept as a result.

The paper's proximity classes come from a monocular network's RIDs (Data Preprocessing). mini-ROAD
ships exact maps, and its ``estimated`` backend stands in for the network: the (3, 3) box counts of
:func:`sglib.data.rids.proximity_confusion` over the windows' frames say how often the two agree.
The exact RIDs are read from every map, the slowest step of the dataset's first chapter, so the
counts are a result of their own: ``proximity_confusion.npz`` in the store (committed in the
canonical one), under a key of the dataset, the data code and :data:`FORMAT`, and counted again
only when that key changes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sglib.core.config import Config, stable_hash
from sglib.core.fingerprint import code_fingerprint
from sglib.data import depth, rids
from sglib.data.dataset import data_inputs, load_sequences
from sglib.runs.store.results import PROXIMITY_CONFUSION, ResultsStore, keyed_arrays, saved_key

FORMAT = 1


def confusion_key(store: ResultsStore, config: Config) -> str:
    """What the counts read: the dataset's key and the code that turns maps into classes, held as
    a downstream run's key holds its code (``code_fingerprint("downstream")``: the data stage's and
    more, so a change there counts them again)."""
    dataset = data_inputs(config, store.cache)["dataset"]
    return stable_hash({"dataset": dataset, "code": code_fingerprint("downstream"), "format": FORMAT})


def has_exact_maps(config: Config) -> bool:
    """Whether the data is mini-ROAD (embedded, or a folder of its build): exact maps, and ``auto``
    is ``estimated`` there (:func:`sglib.data.depth.resolve_backend`); real ROAD has no counts."""
    return config.data.road_root is None or depth.is_mini_road(Path(config.data.road_root))


def is_cached(store: ResultsStore, config: Config) -> bool:
    """Whether the store holds the counts under their current key, or there are none to hold
    (nothing is loaded)."""
    if not has_exact_maps(config):
        return True
    return saved_key(store.root / PROXIMITY_CONFUSION) == confusion_key(store, config)


def models_read(store: ResultsStore, config: Config) -> frozenset[str]:
    """No model: the counts come from the dataset alone."""
    return frozenset()


def proximity_confusion(store: ResultsStore, config: Config) -> tuple[np.ndarray, int] | None:
    """The (3, 3) counts (exact proximity on rows, estimated on columns) and the number of window
    frames they cover; counted and saved first when stale. None without exact maps to hold the
    estimate against (:func:`has_exact_maps`)."""
    if not has_exact_maps(config):
        return None

    def count() -> dict[str, np.ndarray]:
        dataset = load_sequences(config, store.cache)
        ann = dataset.ann
        frames = np.unique(dataset.windows.rows)  # the frames the windows use
        exact, estimated = (depth.make_backend(name, ann) for name in ("files", "estimated"))
        return {
            "counts": rids.proximity_confusion(ann, frames, exact, estimated, cache=store.cache),
            "frames": np.array(len(frames)),
        }

    saved = keyed_arrays(store.root / PROXIMITY_CONFUSION, confusion_key(store, config), count)
    return saved["counts"], int(saved["frames"])
