"""sglib: reproducible companion to "Explainable Action Prediction through Self-Supervision on
Scene Graphs" (Kochakarn et al., ICRA 2023)."""

import os

# OpenMP threads that spin while waiting make PyTorch's small CPU kernels up to 10x slower
# when the laptop has other work on its cores; passive waiting costs little when it does
# not. Takes effect when sglib is imported before torch (notebooks, CLI, tests).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
