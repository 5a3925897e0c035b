"""The SSL map's models on mini-ROAD's test split: :mod:`sglib.runs.reports.held_out` for the ``ssl_map`` study.

Its own report in the declared graph (notebook 16 reads it), so that the headline's test predictions
(notebook 05) never wait for, or train, the SSL map's runs.
"""

from __future__ import annotations

from sglib.core.config import Config
from sglib.runs.reports import held_out
from sglib.runs.store.results import ResultsStore

STUDIES = ("ssl_map",)


def test_predictions(store: ResultsStore, config: Config, *, force: bool = False) -> dict[int, list[str]]:
    """:func:`sglib.runs.reports.held_out.test_predictions` of the SSL map's runs."""
    return held_out.test_predictions(store, config, STUDIES, force=force)


def is_cached(store: ResultsStore, config: Config) -> bool:
    return held_out.is_cached(store, config, STUDIES)


def models_read(store: ResultsStore, config: Config) -> set[str]:
    return held_out.models_read(store, config, STUDIES)
