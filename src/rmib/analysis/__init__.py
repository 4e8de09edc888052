"""Post-processing of runs: crack patterns, broken pieces."""
