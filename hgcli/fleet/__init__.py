"""Fleet calibration: many logs identified on Dask (``hgobs batch``), then flagged
for outliers and drift (``hgobs fleet report``)."""
