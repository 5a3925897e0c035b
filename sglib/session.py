"""What a notebook's first code cell calls: resolve the profile and where results go.

The committed results are the ``paper`` profile on mini-ROAD. Any other run (the smoke
profile, or real ROAD through ``road_root``) writes under ``build/<label>/`` unless
SGLIB_RESULTS / SGLIB_FIGURES say otherwise, so it can never overwrite them.
"""

from __future__ import annotations

import os

from sglib.core import paths
from sglib.core.config import Config, profile_config


def setup(profile: str | None = None, road_root: str | None = None) -> Config:
    """The run config of a notebook: ``profile`` or SGLIB_PROFILE (default ``paper``)."""
    config = profile_config(profile, **({"data": {"road_root": road_root}} if road_root else {}))
    if config.profile != "paper" or road_root:
        label = f"road-{config.profile}" if road_root else config.profile
        os.environ.setdefault("SGLIB_RESULTS", str(paths.build_dir() / label / "results"))
        os.environ.setdefault("SGLIB_FIGURES", str(paths.build_dir() / label / "figures"))
    return config
