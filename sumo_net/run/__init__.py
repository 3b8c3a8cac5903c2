"""Running SUMO: binaries, the twin study, capacity measurement and matching."""
