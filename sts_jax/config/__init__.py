"""Configs: TOML files -> a validated ``Config`` (every section checked, ``--quick`` overlays).

``base``: what a section is (``Section``) and the rules its checks share; ``sections``: the core sections;
``studies``: the research studies' sections; ``loader``: ``Config``, TOML parsing, ``load``; ``errors``:
``ConfigError``.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "base": "", "errors": "", "loader": "", "sections": "", "studies": "",
    "ConfigError": "errors",
    "Section": "base", "check_choices": "base", "check_positive": "base", "check_at_least_one": "base",
    "check_members": "base", "divides_unit": "base",
    "Scenario": "sections", "Wearer": "sections", "Weights": "sections", "Loop": "sections", "Sensing": "sections",
    "Actuation": "sections", "PIDTuning": "sections", "LQR": "sections", "Hybrid": "sections",
    "AlphaGrid": "sections", "Gradient": "sections", "WeightSweep": "sections", "Run": "sections",
    "Realism": "sections", "LQR_RULES": "sections",
    "Experiment": "studies", "FullGain": "studies", "Population": "studies", "Robust": "studies", "TVLQR": "studies",
    "PhaseAlpha": "studies", "WearerEffort": "studies", "Ensemble": "sections", "FULL_GAIN_METHODS": "studies",
    "FULL_GAIN_GROUPS": "studies", "ROBUST_GROUPS": "studies",
    "Config": "loader", "SECTIONS": "loader", "CHOICES": "loader", "QUICK": "loader", "INFINITE_ALLOWED": "loader",
    "CROSS_CHECKS": "loader", "PATH_SUFFIXES": "loader", "load": "loader", "from_dict": "loader",
    "apply_quick": "loader", "resolve_paths": "loader", "to_dict": "loader", "with_seed": "loader",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
