"""Tests run in float64: the physics checks compare against native MuJoCo (double precision).

The persistent compilation cache (which the CLI tests switch on in this process) lives in a folder of this
test session, so a suite never shares cache files with another process writing the user's cache at once.
"""

import os
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
os.environ.setdefault("STS_JAX_CACHE_DIR", tempfile.mkdtemp(prefix="sts_jax-test-cache-"))


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def planar_scenario():
    """The default scenario on the closed-form planar backend (its dynamics equal MJX's to ~1e-10), built
    once: for tests of designs and analyses on the real plant where the backend is not under test."""
    from sts_jax import scenario
    from sts_jax.config import loader as config

    return scenario.build(config.from_dict({"scenario": {"backend": "planar"}}))
