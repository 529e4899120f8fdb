"""Stage 5, campaigns: the spec and its draws, one trial, the Dask runner, the trials table and the
report."""
