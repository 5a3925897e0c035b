"""Stage 5, learn: InfoNCE, Lightning modules (Eq. 1 and Eq. 2), class-weighted sampling, evaluation
metrics, DDP and sweeps. Imports from core, data and models."""
