"""What every research study shares: the realistic loop preset and the summary header."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from sts_jax.config import loader as config_mod
from sts_jax.config.loader import Config
from sts_jax.studies import alpha_summary as summary


def realistic(cfg: Config) -> Config:
    """``cfg`` with the ``[loop]``, ``[sensing]`` and ``[actuation]`` of ``experiment.realistic_loop`` (a config
    file, e.g. ``realism.toml``) and ``_realistic`` appended to its name; ``ConfigError`` if none is set."""
    path = cfg.experiment.realistic_loop
    if not path:
        raise config_mod.ConfigError("experiment.realistic_loop is not set (a config file with the realistic "
                                     "[loop], [sensing] and [actuation], e.g. \"realism.toml\")")
    other = config_mod.load(path)
    return dataclasses.replace(cfg, loop=other.loop, sensing=other.sensing, actuation=other.actuation,
                               scenario=dataclasses.replace(cfg.scenario, name=f"{cfg.scenario.name}_realistic"))


def header(cfg: Config, config_path: Path | str, quick: bool) -> dict[str, Any]:
    """The fields every experiment summary starts with: what ran, from which config, where and with what."""
    return {"sts_jax_version": __import__("sts_jax").__version__, "experiment": cfg.experiment.kind,
            "study": cfg.scenario.name, "quick": quick, "config_file": str(config_path),
            "config": config_mod.to_dict(cfg), "machine": summary.machine(),
            "scenario": {"model": cfg.scenario.model, "backend": cfg.scenario.backend,
                         "wearer_mass_kg": cfg.wearer.body_mass_kg, "wearer_height_m": cfg.wearer.height_m,
                         "wearer_effort_fraction": cfg.wearer.effort_fraction,
                         "weights": {"w1_per_rad": cfg.weights.w1_per_rad,
                                     "w2_per_N2m2s": cfg.weights.w2_per_N2m2s}}}
