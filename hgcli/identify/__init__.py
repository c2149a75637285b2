"""Identification: every relation that gives the stiffness, fitted on observer-filtered
signals (pure NumPy/SciPy: no files, no Rerun, no Dask)."""
