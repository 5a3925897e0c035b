"""What a notebook's first code cell calls: resolve the profile and where results go.

The committed results are the ``paper`` profile on mini-ROAD. Any other run (the smoke
profile, or real ROAD through ``road_root``) writes under ``build/<label>/`` unless
SGLIB_RESULTS / SGLIB_FIGURES say otherwise, so it can never overwrite them.
"""

from __future__ import annotations

from sglib.core import paths
from sglib.core.config import Config, profile_config


def setup(profile: str | None = None, road_root: str | None = None) -> Config:
    """The run config of a notebook: ``profile`` or SGLIB_PROFILE (default ``paper``); routes
    this process's outputs through :func:`sglib.core.paths.route_outputs` (the guard)."""
    config = profile_config(profile, **({"data": {"road_root": road_root}} if road_root else {}))
    paths.route_outputs(config)
    return config
