"""Tests run in float64: the physics checks compare against native MuJoCo (double precision).

One run of the suite shares one persistent compilation cache (:mod:`sts_jax.compile_cache`), in a fresh
temporary folder that the first process makes (its workers under ``pytest -n`` inherit it) and removes at
the end: a program that several tests compile with the same shapes (the CLI tests' studies, the fixtures of
one backend) compiles once per run. Tests never see a cache left by another run or the user's own
(``~/.cache/sts_jax``). Where libEGL is found, ``MUJOCO_GL=egl`` is set before anything imports MuJoCo, so
the rendering tests (posture render, rollout videos) render offscreen.
"""

import ctypes.util
import os
import shutil
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
if "STS_JAX_TEST_CACHE_DIR" not in os.environ:  # the first process of this run (pytest's, or its controller)
    os.environ["STS_JAX_TEST_CACHE_DIR"] = tempfile.mkdtemp(prefix="sts_jax_test_cache_")
    _OWN_CACHE = True
else:
    _OWN_CACHE = False
os.environ["STS_JAX_CACHE"] = "1"
os.environ["STS_JAX_CACHE_DIR"] = os.environ["STS_JAX_TEST_CACHE_DIR"]
from sts_jax import compile_cache  # noqa: E402

compile_cache.enable()
# MuJoCo picks its GL backend when first imported: EGL renders headless (as `python -m sts_jax.tune` asks for
# it), so the rendering tests run wherever libEGL is, and skip with the reason where it is not.
if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"


import pytest  # noqa: E402


def pytest_unconfigure(config):
    """The process that made this run's compilation cache removes it."""
    if _OWN_CACHE:
        shutil.rmtree(os.environ["STS_JAX_TEST_CACHE_DIR"], ignore_errors=True)


@pytest.fixture(scope="session")
def planar_scenario():
    """The default scenario on the closed-form planar backend (its dynamics equal MJX's to ~1e-10), built
    once: for tests of designs and analyses on the real plant where the backend is not under test."""
    from sts_jax import scenario
    from sts_jax.config import loader as config

    return scenario.build(config.from_dict({"scenario": {"backend": "planar"}}))


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code():
    """Drop JAX's compiled executables after each test module: one process runs the whole suite, and the
    accumulated executables grew it until XLA crashed late in a run (an abort while saving, a segfault while
    compiling). Fixtures are module-scoped, so nothing compiled is reused across modules anyway."""
    yield
    jax.clear_caches()
