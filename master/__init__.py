"""Co-simulation master, experiments, post-processing and the ``aefmu`` command line."""
