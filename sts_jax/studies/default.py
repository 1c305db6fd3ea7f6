"""The default job (``python -m sts_jax.tune`` with no ``--config``): the paper protocol and the retuned study
side by side.

Each alpha study (:mod:`sts_jax.studies.alpha`) keeps its own sub-folder (``paper/``, ``retuned/``) with all
its files; the top level holds their headlines (``summary.json``), one side-by-side table and the joint
J(alpha) and alpha*(w2/w1) figures. The whole tree is one :class:`~sts_jax.studies.contract.Output`, so it is
written in one staged swap: an interrupt never leaves one study new and the other old.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sts_jax.config.loader import Config
from sts_jax.report.clock import Clock
from sts_jax.report.tables import write_json
from sts_jax.report.write import Renderer
from sts_jax.studies import alpha, alpha_report, alpha_summary
from sts_jax.studies.contract import Output
from sts_jax.tuning import evaluator as tuning

STUDY_CONFIGS: tuple[str, ...] = ("paper.toml", "retuned.toml")
"""The default job's studies (files in :func:`sts_jax.job.config_dir`), in report order."""


def run(
    cfg: Config | None,
    config_path: str | Path | None = None,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
    plan: list[tuple[Path, Config]] | None = None,
) -> Output:
    """Run the default job over ``plan`` (the default configs as the preflight returned them; ``cfg`` and
    ``config_path`` are unused: the job has no config of its own)."""
    if not plan:
        raise ValueError("the default job needs its plan: the study configs (sts_jax.job.default_configs)")
    clock = Clock()
    summaries: dict[str, dict[str, Any]] = {}
    results = {}
    files: dict[str, Renderer] = {}
    for path, study_cfg in plan:
        name = study_cfg.scenario.name
        results[name], s, study_files = alpha.summarised(study_cfg, f"tuning/{Path(path).name}", progress, quick)
        clock.mark(f"{name}_s")
        summaries[name] = s
        files.update({f"{name}/{rel}": r for rel, r in study_files.items()})
        files[f"{name}/summary.json"] = _json_file(s)
    files.update(alpha_report.combined_files(summaries, results))
    top = {
        "studies": {n: alpha_report.headline(s) for n, s in summaries.items()},
        "quick": quick,
        "seeds": {
            c.scenario.name: {
                "run": c.run.seed,
                "ensemble_train": c.ensemble.train_seed,
                "ensemble_test": c.ensemble.test_seed,
            }
            for _, c in plan
        },
        "machine": alpha_summary.machine(),
        "wall_time_s": {"total_s": clock.total(), **{n: s["wall_time_s"]["total_s"] for n, s in summaries.items()}},
    }
    clock.mark("combined_figures_s")
    top["stage_times_s"] = clock.stage_times()
    return Output(top, files, summaries)


def _json_file(data: dict[str, Any]) -> Renderer:
    return lambda path: write_json(path, data)
