"""Observed detector data: readers of agencies' files and the traffic state they give."""
