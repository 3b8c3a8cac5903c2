"""Readers of SUMO's outputs."""
