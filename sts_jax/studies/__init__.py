"""Every study, one module each, all under one contract (:mod:`sts_jax.studies.contract`):
``run(cfg, config_path, progress, quick, plan) -> Output`` computes everything and returns the complete
summary and the files that render it; :func:`sts_jax.report.write.write_run` writes them in one staged swap.

The kinds and their modules are one table, :data:`sts_jax.conventions.STUDIES` (the config's
``experiment.kind`` choices derive from it): ``default`` (the paper and retuned studies side by side),
``alpha`` (one alpha study), ``realism``, and the research studies ``full_gain``, ``robust``, ``tvlqr``,
``phase_alpha``, ``wearer_effort``, and on the contact plant ``contact_design`` and ``contact_robust``.
:func:`kind_of` says which kind a config is; :func:`run` dispatches.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from sts_jax.conventions import STUDIES

if TYPE_CHECKING:
    from sts_jax.config.loader import Config
    from sts_jax.studies.contract import Output
    from sts_jax.tuning.evaluator import ProgressFn

__all__ = ["STUDIES", "get", "kind_of", "run"]


def get(kind: str) -> ModuleType:
    """The module of study ``kind`` (:data:`STUDIES`); ``ValueError`` naming the kinds for any other."""
    if kind not in STUDIES:
        raise ValueError(f"unknown study {kind!r}; studies are {', '.join(STUDIES)}")
    return importlib.import_module(f"{__name__}.{kind}")


def kind_of(cfg: Config | None) -> str:
    """The study a config runs: ``default`` without one, ``realism`` with ``[realism] studies``, the
    ``[experiment] kind`` if set, else ``alpha``."""
    if cfg is None:
        return "default"
    if cfg.realism.studies:
        return "realism"
    return cfg.experiment.kind or "alpha"


def run(
    cfg: Config | None,
    config_path: str | Path | None = None,
    progress: ProgressFn | None = None,
    quick: bool = False,
    plan: Any = None,
) -> Output:
    """Run the study of ``cfg`` (:func:`kind_of`); returns its :class:`~sts_jax.studies.contract.Output`.

    ``plan``: the configs the preflight checked (:func:`sts_jax.job.preflight`), used by the default and
    realism studies (several configs); the others run ``cfg``.
    """
    from sts_jax.tuning.evaluator import no_progress

    return get(kind_of(cfg)).run(cfg, config_path, progress or no_progress, quick, plan)
