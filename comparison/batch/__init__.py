"""Batch runs on Dask: ensembles and sweeps."""
