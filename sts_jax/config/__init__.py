"""Configs: TOML files -> a validated ``Config`` (every section checked, ``--quick`` overlays).

``base``: what a section is (``Section``) and the rules its checks share; ``sections``: the core sections;
``studies``: the research studies' sections; ``loader``: ``Config``, TOML parsing, ``load``; ``errors``:
``ConfigError``.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "base": "",
    "errors": "",
    "loader": "",
    "sections": "",
    "studies": "",
    "Section": "base",
    "coarser": "base",
    "check_choices": "base",
    "check_positive": "base",
    "check_at_least_one": "base",
    "check_members": "base",
    "divides_unit": "base",
    "MAX_SEED": "base",
    "check_seed": "base",
    "ConfigError": "errors",
    "Scenario": "loader",
    "Wearer": "loader",
    "Weights": "loader",
    "Loop": "loader",
    "Sensing": "loader",
    "Actuation": "loader",
    "PIDTuning": "loader",
    "LQR": "loader",
    "Hybrid": "loader",
    "AlphaGrid": "loader",
    "Gradient": "loader",
    "WeightSweep": "loader",
    "Run": "loader",
    "Realism": "loader",
    "Experiment": "loader",
    "FullGain": "loader",
    "Population": "loader",
    "Robust": "loader",
    "TVLQR": "loader",
    "PhaseAlpha": "loader",
    "WearerEffort": "loader",
    "Ensemble": "loader",
    "Config": "loader",
    "SECTIONS": "loader",
    "CHOICES": "loader",
    "QUICK": "loader",
    "INFINITE_ALLOWED": "loader",
    "LQR_RULES": "loader",
    "FULL_GAIN_METHODS": "loader",
    "FULL_GAIN_GROUPS": "loader",
    "ROBUST_GROUPS": "loader",
    "CROSS_CHECKS": "loader",
    "PATH_SUFFIXES": "loader",
    "config_dir": "loader",
    "from_dict": "loader",
    "apply_quick": "loader",
    "load": "loader",
    "resolve_paths": "loader",
    "to_dict": "loader",
    "with_seed": "loader",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
