"""sglib: reproducible companion to "Explainable Action Prediction through
Self-Supervision on Scene Graphs" (Kochakarn et al., ICRA 2023)."""

__version__ = "0.1.0"
