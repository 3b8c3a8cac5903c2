"""Figures of one run and of a topology's layout."""
