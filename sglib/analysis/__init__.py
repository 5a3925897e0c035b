"""Stage 6, analysis: projections, explanation metrics (fidelity, contrastivity) and retrieval metrics, computed on
arrays and models. Imports from core to learn."""
