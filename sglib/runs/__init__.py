"""Stage 7, runs: the results store, experiments and studies. Imports from core to analysis."""
