"""A face: ``wspc batch``, many jobs on a local process pool or a Ray cluster."""
