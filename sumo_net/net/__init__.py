"""The SUMO twin's input files: network, demand, detectors and events from a topology."""
