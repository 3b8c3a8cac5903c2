"""Studies that run both models: the pair and the capacity measurement."""
