"""Review of a fit: time series and the Rerun recording built from them."""
