"""Taking a controller to hardware: tuned laws exported for an embedded loop, a NumPy-only reference
implementation that runs them, and rollouts as OpenSim storage and tidy CSV time series.

* ``schema``: the export format ``sts_jax.controller/1`` (its keys, the law in words, its structure).
* ``controller``: a law's parameters and scenario -> ``controllers/<stem>.json`` + ``.npz``.
* ``runtime``: reads an export and computes torques at each control sample (NumPy only: no JAX, no MuJoCo).
* ``timeseries``: a rollout -> ``rollouts/<controller>.sto`` and ``.csv``, and back.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "controller": "",
    "runtime": "",
    "schema": "",
    "timeseries": "",
    "ControllerExport": "controller",
    "npz_bytes": "controller",
    "ExportedController": "runtime",
    "load": "runtime",
    "SCHEMA": "schema",
    "KINDS": "schema",
    "KEYS": "schema",
    "LAW": "schema",
    "structure": "schema",
    "COORDINATES": "timeseries",
    "Column": "timeseries",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
