"""Configs: TOML files -> a validated ``Config`` (every section checked, ``--quick`` overlays).
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "loader": "", "load": "loader", "ConfigError": "loader", "Scenario": "loader", "Wearer": "loader",
    "Weights": "loader", "Loop": "loader", "Sensing": "loader", "Actuation": "loader", "PIDTuning": "loader",
    "LQR": "loader", "Hybrid": "loader", "AlphaGrid": "loader", "Gradient": "loader", "WeightSweep": "loader",
    "Run": "loader", "Realism": "loader", "Experiment": "loader", "FullGain": "loader", "Population": "loader",
    "Robust": "loader", "TVLQR": "loader", "PhaseAlpha": "loader", "WearerEffort": "loader", "Config": "loader",
    "CHOICES": "loader", "FULL_GAIN_METHODS": "loader", "FULL_GAIN_GROUPS": "loader", "ROBUST_GROUPS": "loader",
    "QUICK": "loader", "INFINITE_ALLOWED": "loader", "from_dict": "loader", "apply_quick": "loader",
    "PATH_SUFFIXES": "loader", "resolve_paths": "loader", "to_dict": "loader", "with_seed": "loader",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
