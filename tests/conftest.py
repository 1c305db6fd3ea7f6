"""Tests run in float64: the physics checks compare against native MuJoCo (double precision).

The persistent compilation cache (which the CLI tests switch on in this process) lives in a folder of this
test session, so a suite never shares cache files with another process writing the user's cache at once.
"""

import os
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
os.environ.setdefault("STS_JAX_CACHE_DIR", tempfile.mkdtemp(prefix="sts_jax-test-cache-"))
