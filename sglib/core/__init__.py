"""Stage 1, core: configuration, paths (where outputs may go), errors, atomic writes, statistics
and the paper's RID -> proximity table. Imports nothing from sglib."""
