"""sts_jax: differentiable simulation and auto-tuning of sit-to-stand exoskeleton controllers.

The stages, in the order data flows through them (each one module; see README):

* ``sts_jax.model``: load a plant (MJCF -> MuJoCo + MJX), joint map, traced wearer parameters.
* ``sts_jax.reference``: the OpenSim Moco sit-to-stand reference and a loader for user files.
* ``sts_jax.controllers``: PID, LQR and Hybrid laws; ``sts_jax.linearize`` / ``sts_jax.riccati``: LQR design.
* ``sts_jax.rollout``: the vmapped, differentiable closed loop; ``sts_jax.metrics``: what it is judged by.
* ``sts_jax.tuning``: grid and gradient tuning; ``sts_jax.tune``: the main job (``python -m sts_jax.tune``).

Submodules load on first access (``sts_jax.model``), so ``import sts_jax`` itself stays light and the
main job can choose MuJoCo's rendering backend before MuJoCo is imported.
"""

import importlib

__version__ = "0.1.0"

__all__ = [
    "anthropometry", "config", "controllers", "figures", "linearize", "metrics", "mjcf_build", "model",
    "outputs", "presets", "reference", "report", "riccati", "rollout", "tune", "tuning",
]


def __getattr__(name: str):
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
