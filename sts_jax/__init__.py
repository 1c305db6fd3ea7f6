"""sts_jax: differentiable simulation and auto-tuning of sit-to-stand exoskeleton controllers.

The stages, in the order data flows through them (one folder each; docs, "Layout"):

* ``sts_jax.plant``: the model (MJCF -> MuJoCo), joint map, traced wearer parameters; the simulator backends.
* ``sts_jax.reference``: the OpenSim Moco sit-to-stand reference and a loader for user files.
* ``sts_jax.scenario``: a config (``sts_jax.config``) -> the problem (plant, parameters, reference, loop, ...).
* ``sts_jax.controllers``: PID, LQR, Hybrid, TVLQR, phase-scheduled Hybrid; linearisation and Riccati design.
* ``sts_jax.loop``: sensing -> controller -> actuation -> physics, the closed-loop rollout, metrics, outcomes.
* ``sts_jax.tuning``: the batched evaluator, grids, gradient descent, CMA-ES, populations and risk.
* ``sts_jax.studies``: every study (the paper / retuned alpha study, realism, the research studies).
* ``sts_jax.report``: tables, figures, the posture sequence, the staged write of ``results/``.
* ``sts_jax.export``: tuned controllers for an embedded loop (JSON + NPZ, a NumPy-only implementation) and
  rollouts as OpenSim ``.sto`` / CSV time series.
* ``sts_jax.job`` / ``sts_jax.tune``: the main job (``python -m sts_jax.tune``); ``sts_jax.bench``: benchmarks.

The names most scripts need are re-exported here (``sts_jax.build_scenario``, ``sts_jax.rollout_closed_loop``,
``sts_jax.hybrid``, ...). Everything loads on first access, so ``import sts_jax`` itself stays light and the
main job can choose MuJoCo's rendering backend before MuJoCo is imported.
"""

import importlib
from typing import Any

__version__ = "0.2.0"

_MODULES = (
    "bench",
    "compile_cache",
    "config",
    "controllers",
    "conventions",
    "export",
    "fileio",
    "job",
    "loop",
    "paper",
    "plant",
    "reference",
    "report",
    "scenario",
    "studies",
    "tune",
    "tuning",
)

_EXPORTS = {
    "build_scenario": ("scenario", "build"),
    "Scenario": ("scenario", "Scenario"),
    "load_config": ("config.loader", "load"),
    "Config": ("config.loader", "Config"),
    "rollout_closed_loop": ("loop.rollout", "rollout_closed_loop"),
    "composite_cost": ("loop.rollout", "composite_cost"),
    "Trajectory": ("loop.rollout", "Trajectory"),
    "Loop": ("loop.rollout", "Loop"),
    "LoopParams": ("loop.rollout", "LoopParams"),
    "Controller": ("controllers.base", "Controller"),
    "Observation": ("controllers.base", "Observation"),
    "pid": ("controllers.pid_lqr", "pid"),
    "lqr": ("controllers.pid_lqr", "lqr"),
    "hybrid": ("controllers.pid_lqr", "hybrid"),
    "PIDParams": ("controllers.pid_lqr", "PIDParams"),
    "LQRParams": ("controllers.pid_lqr", "LQRParams"),
    "HybridParams": ("controllers.pid_lqr", "HybridParams"),
    "linearize": ("controllers.linearize", "linearize"),
    "design_lqr": ("controllers.linearize", "design_lqr"),
    "Evaluator": ("tuning.evaluator", "Evaluator"),
    "PlantParams": ("plant.model", "PlantParams"),
    "make_simulator": ("plant.simulator", "make"),
}
"""Public names: ``sts_jax.<name>`` is ``sts_jax.<module>.<attribute>``."""

__all__ = [*_MODULES, *_EXPORTS]


def __getattr__(name: str) -> Any:
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    if name in _EXPORTS:
        module, attr = _EXPORTS[name]
        return getattr(importlib.import_module(f"{__name__}.{module}"), attr)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    """``dir(sts_jax)``: the module's own names and every lazily loaded one of ``__all__``."""
    return sorted({*globals(), *__all__})
