"""Taking a controller to hardware: tuned laws exported for an embedded loop, a NumPy-only reference
implementation that runs them, and rollouts as OpenSim storage and tidy CSV time series.

* ``schema``: the export format ``sts_jax.controller/1`` (its keys, the law in words, its structure).
* ``controller``: a law's parameters and scenario -> ``controllers/<stem>.json`` + ``.npz``.
* ``runtime``: reads an export and computes torques at each control sample (NumPy only: no JAX, no MuJoCo),
  enforcing its ``safety`` block and following its ``start`` block; ``joint_permutation`` maps joints by name.
* ``limits``: the config's ``[hardware]`` section -> an export's ``safety`` and ``start`` blocks.
* ``c_source``: an export -> a dependency-free C99 header and source; ``c_runtime`` builds and calls it (ctypes).
* ``ros2``: an export -> a ros2_control-style parameter YAML.
* ``sil``, ``sil_controller``: software in the loop, in real time, against native MuJoCo, and its report.
* ``timeseries``: a rollout -> ``rollouts/<controller>.sto`` and ``.csv``, and back.
* ``lqg``, ``lqg_runtime``, ``lqg_c``: the contact-designed LQG's export, its NumPy runtime and its C99 law.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "controller": "",
    "runtime": "",
    "schema": "",
    "timeseries": "",
    "limits": "",
    "c_source": "",
    "c_runtime": "",
    "ros2": "",
    "lqg_c": "",
    "sil": "",
    "sil_controller": "",
    "ControllerExport": "controller",
    "npz_bytes": "controller",
    "ExportedController": "runtime",
    "load": "runtime",
    "joint_permutation": "runtime",
    "trunk_lean": "runtime",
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
