"""Tests run in float64: the physics checks compare against native MuJoCo (double precision).

The CLI tests call ``tune.main``, which switches JAX's persistent compilation cache on for the rest of the
process. The suite runs with it off (``STS_JAX_CACHE=0``): tests then never depend on, or write into, a cache
left by another run, and JAX's cache writer (which aborted the whole process here while serialising a gradient
executable) is never called. Where libEGL is found, ``MUJOCO_GL=egl`` is set before anything imports MuJoCo,
so the rendering tests (posture render, rollout videos) render offscreen.
"""

import ctypes.util
import os

import jax

jax.config.update("jax_enable_x64", True)
os.environ["STS_JAX_CACHE"] = "0"
# MuJoCo picks its GL backend when first imported: EGL renders headless (as `python -m sts_jax.tune` asks for
# it), so the rendering tests run wherever libEGL is, and skip with the reason where it is not.
if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"


import pytest  # noqa: E402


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
