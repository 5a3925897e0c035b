"""Stage 8, report: tables and figures, drawn from saved results only (never builds a dataset). Imports from core
to runs."""
