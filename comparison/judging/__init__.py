"""Judging: expectations and the verdicts of a run or a pair on them."""
