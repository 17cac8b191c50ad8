"""The application: the ``auvsim`` command, validation, tables, reports, sweeps, the runner of one
scenario, the work bound and the kernels' prebuild."""
