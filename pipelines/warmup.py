"""Imported by the process pool's fork server: load the pipeline and numba's compiled kernels
once, so every worker forked from it starts ready (see :mod:`pipelines.executors`)."""

import pipelines.batch  # noqa: F401  (the task functions)
from eventkit.perception.chain import Perception, default_configs
from eventkit.synthetic import pole_pair

Perception(default_configs()).process(pole_pair(64, 8, n_events=2000, duration_us=50_000,
                                                rng=0), until=50_000)
