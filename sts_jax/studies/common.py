"""What every experiment shares: the realistic loop preset, the summary header and staged writing."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from sts_jax.config import loader as config_mod
from sts_jax.config.loader import Config
from sts_jax.report import figures, outputs
from sts_jax.report import tables as report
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


class Clock:
    """Wall-time marks of an experiment's stages (s), for its summary."""

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.marks: dict[str, float] = {}

    def mark(self, name: str) -> float:
        """Record the time since the previous mark under ``name``; return it."""
        now = time.perf_counter()
        self.marks[name] = round(now - self.last, 3)
        self.last = now
        return self.marks[name]

    def total(self) -> float:
        return round(time.perf_counter() - self.t0, 3)


def write(out_dir: Path, summary_: dict[str, Any], tables_md: str, figs: Mapping[str, Figure],
          csvs: Mapping[str, list[dict]] | None = None) -> None:
    """Write ``summary.json``, ``tables.md``, the figures (``name.png``) and CSV tables into ``out_dir``,
    staged (all or nothing)."""
    with outputs.staged(out_dir) as stage:
        for name, rows in (csvs or {}).items():
            report.write_csv(stage / name, rows)
        for name, fig in figs.items():
            figures.save_figure(fig, stage / name)
        report.write_text(stage / "tables.md", tables_md)
        report.write_json(stage / "summary.json", summary_)
