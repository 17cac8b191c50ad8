"""What a run leaves behind: the summary metrics, the HDF5 results file (written atomically, read
back and probed before an untrusted file is opened), the output lock, and the xarray/pandas readers."""
