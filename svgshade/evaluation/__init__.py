"""Evaluation helpers shared by tools/ and tests/: the resvg harness, the target degradation, the tables."""
