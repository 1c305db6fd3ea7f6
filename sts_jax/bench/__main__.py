"""``python -m sts_jax.bench``: the benchmark's command line (flags and JSON in :mod:`sts_jax.bench.measure`)."""

import sys

from sts_jax.bench.measure import main

sys.exit(main())
