"""Stage 2, synth: mini-ROAD, a driving world written in ROAD's layout (docs/mini_road.md).

Imports only from :mod:`sglib.core`.
"""

from sglib.synth.build import ANNOTATION_FILE, GENERATOR_VERSION, META_FILE, ensure_dataset, generate, plan

__all__ = ["ANNOTATION_FILE", "GENERATOR_VERSION", "META_FILE", "ensure_dataset", "generate", "plan"]
