"""Analysis of detector tables and grids: alignment, jams, fronts, shock waves, metrics."""
