"""What a notebook's first code cell calls: resolve the profile and where results go.

The committed results are the ``paper`` profile on mini-ROAD. Any other run (the smoke
profile, or real ROAD through ``road_root``) writes under ``build/<label>/`` unless
SGLIB_RESULTS / SGLIB_FIGURES say otherwise, so it can never overwrite them.
"""

from __future__ import annotations

from sglib.core.config import Config, profile_config
from sglib.runs.store.results import ResultsStore


def setup(profile: str | None = None, road_root: str | None = None) -> tuple[Config, ResultsStore]:
    """The run config of a notebook (``profile`` or SGLIB_PROFILE, default ``paper``) and
    its results store, decided once by the guard (:meth:`ResultsStore.for_config`)."""
    config = profile_config(profile, **({"data": {"road_root": road_root}} if road_root else {}))
    return config, ResultsStore.for_config(config)
