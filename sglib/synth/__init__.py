"""Stage 2, synth: mini-ROAD, a driving world written in ROAD's layout (docs/mini_road.md).

Imports only from :mod:`sglib.core`.
"""

from sglib.synth.build import (
    ANNOTATION_FILE,
    GENERATOR_VERSION,
    META_FILE,
    ensure_dataset,
    generate,
    mini_road_folder,
    plan,
)
from sglib.synth.causes import CAUSES_FILE, load_causes, window_causes

__all__ = [
    "ANNOTATION_FILE",
    "CAUSES_FILE",
    "GENERATOR_VERSION",
    "META_FILE",
    "ensure_dataset",
    "generate",
    "load_causes",
    "mini_road_folder",
    "plan",
    "window_causes",
]
