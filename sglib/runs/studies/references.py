"""The reference predictors' validation predictions (:mod:`sglib.analysis.reference`), kept as a result.

The headline (notebook 05; docs/statistics.md, "References and chance") places the methods among
the reference predictors on the validation windows. Fitting the two boosted trees is its slowest
step and needs the dataset, so their predictions are a result of their own: ``references.npz``
in the store (committed in the canonical one) holds each predictor's predictions and the
windows' ``index``, ``y_true`` and ``last_action``, under a key of the training data (its dataset
key), the split, the seed and :data:`FORMAT`. The headline reads it without the dataset; it is
fitted again only when its key changes. The test split's references are
:mod:`sglib.runs.reports.held_out`'s.
"""

from __future__ import annotations

import numpy as np

from sglib.analysis.reference import reference_predictions
from sglib.analysis.transitions import last_frame_actions
from sglib.core.config import Config, stable_hash
from sglib.data.dataset import data_inputs, load_sequences, split_indices
from sglib.runs.store.results import REFERENCES, ResultsStore, keyed_arrays, saved_key

FORMAT = 1
WINDOWS = ("index", "y_true", "last_action")  # beside the predictions: the windows they are of


def references_key(store: ResultsStore, config: Config) -> str:
    """What the fit reads: the training data's key, the split's settings and the seed."""
    d = config.data
    split = [d.split, d.val_fraction, d.split_seed, d.train_split, d.val_split]
    dataset = data_inputs(config, store.cache)["dataset"]
    return stable_hash({"dataset": dataset, "split": split, "seed": config.seed, "format": FORMAT})


def is_cached(store: ResultsStore, config: Config) -> bool:
    """Whether the store holds the references under their current key (nothing is loaded)."""
    return saved_key(store.root / REFERENCES) == references_key(store, config)


def models_read(store: ResultsStore, config: Config) -> frozenset[str]:
    """No model: the references are fitted on the dataset alone."""
    return frozenset()


def validation_references(store: ResultsStore, config: Config) -> dict[str, np.ndarray]:
    """Each of :data:`~sglib.analysis.reference.PREDICTORS`' predictions on the validation windows,
    and the windows' :data:`WINDOWS`; fitted on the training windows and saved first when stale."""

    def fit() -> dict[str, np.ndarray]:
        dataset = load_sequences(config, store.cache)
        train, val = split_indices(config, dataset)
        windows = (val, dataset.labels.numpy()[val], last_frame_actions(dataset, val))
        return {**dict(zip(WINDOWS, windows)), **reference_predictions(dataset, train, val, config.seed)}

    return keyed_arrays(store.root / REFERENCES, references_key(store, config), fit)
