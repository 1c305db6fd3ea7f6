"""Tests run in float64: the physics checks compare against native MuJoCo (double precision)."""

import jax

jax.config.update("jax_enable_x64", True)
