"""The one exception of configuration parsing and validation."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration problem; the message names the offending key (``weights.w2_per_N2m2s``)."""
