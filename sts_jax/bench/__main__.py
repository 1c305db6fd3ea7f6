"""``python -m sts_jax.bench``: the benchmark's command line (:mod:`sts_jax.bench.cli`)."""

import sys

from sts_jax.bench.cli import main

sys.exit(main())
