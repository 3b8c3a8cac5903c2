"""Observed loop-detector data: reading, checking and aggregating real detector files."""
