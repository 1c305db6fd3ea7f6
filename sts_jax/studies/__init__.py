"""Research experiments beyond the paper, one module each (``[experiment] kind`` in a config):

* ``full_gain`` (:mod:`.full_gain`): every Hybrid parameter tuned jointly, by gradient and by CMA-ES
  (``tuning/full_gain.toml``, ``tuning/cmaes.toml``);
* ``robust`` (:mod:`.robust`): tuning over a seeded population of wearers for the mean J or a tail risk;
* ``tvlqr`` (:mod:`.tvlqr`): time-varying LQR along the reference with inverse-dynamics feed-forward;
* ``phase_alpha`` (:mod:`.phase_alpha`): one alpha per sit-to-stand phase, tuned by gradient;
* ``wearer_effort`` (:mod:`.wearer_effort`): alpha* and the metrics against the wearer's share of the torque.

Each module has ``run(cfg, config_path, out_dir, progress, quick) -> summary``: it builds what it needs from
the config, writes its ``summary.json``, ``tables.md`` and figures into ``out_dir`` through
:func:`sts_jax.studies.common.write` (staged: a failed run leaves earlier results as they were), and
returns the summary, whose ``"headline"`` lines the CLI prints.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from sts_jax.config.loader import Config
from sts_jax.conventions import EXPERIMENT_KINDS
from sts_jax.tuning.evaluator import ProgressFn, no_progress


def run(cfg: Config, config_path: Path, out_dir: Path, progress: ProgressFn = no_progress,
        quick: bool = False) -> dict[str, Any]:
    """Run the experiment ``cfg.experiment.kind`` (see the module docstring); returns its summary."""
    kind = cfg.experiment.kind
    if kind not in EXPERIMENT_KINDS:
        raise ValueError(f"unknown experiment {kind!r}; experiments are {', '.join(EXPERIMENT_KINDS)}")
    module = importlib.import_module(f"sts_jax.studies.{kind}")
    return module.run(cfg, Path(config_path), Path(out_dir), progress, quick)
