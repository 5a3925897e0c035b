"""Stage 3, data: the ROAD reader, depth, scene graphs, collated batches, the window dataset and
its augmentations. Imports from core and synth."""
