"""What ``python -m sts_jax.tune`` runs: the preflight, then one study dispatched and written.

* :func:`preflight`: everything a run needs, checked before its first rollout (configs, plants, references,
  the output folder); :class:`InputError` names the file and the key.
* :func:`run`: the study of a config (:func:`sts_jax.studies.kind_of`: the default job, one alpha study,
  realism or a research study) computed by :func:`sts_jax.studies.run` and written by
  :func:`sts_jax.report.write.write_run` in one staged swap.

The tuning configs ship with the package (:func:`config_dir`), so an installed package finds them without a
checkout.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sts_jax import scenario, studies
from sts_jax.config import loader as config_mod
from sts_jax.config.loader import Config
from sts_jax.report import write
from sts_jax.studies import realism
from sts_jax.studies.contract import Output
from sts_jax.studies.default import STUDY_CONFIGS
from sts_jax.tuning import evaluator as tuning

DEFAULT_STUDIES: tuple[str, ...] = STUDY_CONFIGS
"""The default job's studies (files in :func:`config_dir`), in report order."""


class InputError(ValueError):
    """Bad input found before the first rollout; the message names the file and the key."""


config_dir = config_mod.config_dir
"""The folder of the shipped tuning configs (:func:`sts_jax.config.loader.config_dir`)."""


def default_configs(
    quick: bool = False,
    seed: int | None = None,
    backend: str | None = None,
    overrides: Sequence[config_mod.Override] = (),
) -> list[tuple[Path, Config]]:
    """The default job's configs (``--quick``, ``--set``, ``--seed`` and ``--backend`` applied).

    Raises:
        ConfigError: an override that either config refuses (``--set <text>: ...``).
    """
    plan = []
    for name in DEFAULT_STUDIES:
        cfg = _overridden(config_mod.load(config_dir() / name, quick=quick), overrides, quick)
        plan.append((config_dir() / name, config_mod.with_seed(cfg, seed, backend)))
    return plan


def _overridden(cfg: Config, overrides: Sequence[config_mod.Override], quick: bool) -> Config:
    return config_mod.with_overrides(cfg, overrides, quick) if overrides else cfg


def _check_names_differ(plan: list[tuple[Path, Config]], overrides: Sequence[config_mod.Override]) -> None:
    """Studies of one run write into folders named after them: a ``--set scenario.name`` must not merge them."""
    names = [c.scenario.name for _, c in plan]
    if len(set(names)) < len(names) and any((o.section, o.key) == ("scenario", "name") for o in overrides):
        raise InputError(
            f"--set scenario.name: this run's studies ({', '.join(p.name for p, _ in plan)}) would share the name "
            f"{names[0]!r} and one folder; rename one study in a config of its own and run it with --config"
        )


def preflight(
    cfg: Config | None,
    config_path: Path | None,
    out_dir: Path,
    quick: bool = False,
    seed: int | None = None,
    backend: str | None = None,
    overrides: Sequence[config_mod.Override] = (),
) -> list[tuple[Path, Config]]:
    """Check everything a run needs before its first rollout; return the configs it will run.

    Checks: the output folder can be written (its staging folder is made and removed); every plant (``scenario.model``,
    ``run.paper_preset_plants``) loads and has feet; every reference loads and stays inside the plant's range of
    motion; a realism config's studies exist and load; ``overrides`` (``--set``, already applied to ``cfg``)
    apply to the default job's and a realism config's studies. Raises :class:`InputError` naming the file and key.
    """
    try:
        write.check_writable(Path(out_dir))
    except write.OutputError as e:
        raise InputError(str(e)) from None
    if cfg is None:
        try:
            plan = default_configs(quick, seed, backend, overrides)
        except config_mod.ConfigError as e:
            raise InputError(str(e)) from None
    elif cfg.realism.studies:
        try:
            studies_ = realism.study_configs(cfg, config_path or ".")
        except config_mod.ConfigError as e:
            raise InputError(f"{config_path}: realism.studies: {e}") from None
        try:
            plan = [(p, config_mod.with_seed(_overridden(c, overrides, False), seed, backend)) for p, c in studies_]
        except config_mod.ConfigError as e:
            raise InputError(f"{config_path}: realism.studies: {e}") from None
    else:
        plan = [(config_path or Path("."), cfg)]
        if cfg.experiment.realistic_loop:
            try:
                config_mod.load(cfg.experiment.realistic_loop)
            except config_mod.ConfigError as e:
                raise InputError(f"{config_path}: experiment.realistic_loop: {e}") from None
    _check_names_differ(plan, overrides)
    for path, c in plan:
        _check_inputs(path, c)
    return plan


def _check_inputs(path: Path, cfg: Config) -> None:
    import mujoco

    from sts_jax import reference
    from sts_jax.loop import outcomes
    from sts_jax.plant import model

    plants = {}
    for key, name in [("scenario.model", cfg.scenario.model)] + [
        ("run.paper_preset_plants", n) for n in cfg.run.paper_preset_plants
    ]:
        try:
            plants[name] = model.load(name)
            outcomes.base_of_support(plants[name])  # every study reports outcomes over the feet
        except (ValueError, FileNotFoundError, mujoco.FatalError) as e:
            raise InputError(f"{path}: {key}: {_one_line(e)}") from None
        except Exception as e:  # MuJoCo's XML parser raises plain exceptions for broken files
            raise InputError(f"{path}: {key}: cannot load {name!r}: {_one_line(e)}") from None
    try:
        ref = scenario.load_reference(cfg)
        reference.check_ranges(ref, plants[cfg.scenario.model].joint_range)
    except (ValueError, FileNotFoundError) as e:
        raise InputError(f"{path}: scenario.reference: {_one_line(e)}") from None
    try:
        scenario.wearer_factors(cfg.wearer)
    except (ValueError, FileNotFoundError) as e:
        raise InputError(f"{path}: wearer.anthropometrics: {_one_line(e)}") from None


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def failures(out: Output) -> list[str]:
    """Why a finished run must not count as a success: every alpha-grid rollout of an alpha study diverged,
    its tuned Hybrid (alpha*) diverged, or a research study reports a failure. Empty when the run is sound."""
    alpha_studies = out.parts or ({out.summary["study"]: out.summary} if "alpha" in out.summary else {})
    lines = list(out.summary.get("failures", []))
    for name, s in alpha_studies.items():
        if all(s["alpha"]["grid"]["diverged"]):
            lines.append(
                f"study {name}: every rollout of the alpha grid diverged (the wearer fell); alpha* is meaningless"
            )
        elif s["controllers"]["Hybrid"]["diverged"]:
            lines.append(f"study {name}: the tuned Hybrid (alpha* = {s['alpha']['alpha_star_grid']:.2f}) diverged")
    return lines


def run(
    cfg: Config | None,
    config_path: str | Path | None,
    out_dir: Path,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
    plan: list[tuple[Path, Config]] | None = None,
) -> Output:
    """Run the study of ``cfg`` (``None``: the default job) and write it into ``out_dir`` in one staged swap;
    returns its output. ``plan``: the configs :func:`preflight` returned (built here when None).

    The output folder's lock is held from before the first rollout to the end of the write, so a second run
    into the same folder is refused at once (:class:`~sts_jax.report.write.OutputBusy`)."""
    if plan is None:
        plan = default_configs(quick) if cfg is None else preflight(cfg, Path(config_path or "."), out_dir, quick)
    with write.locked(Path(out_dir)):
        out = studies.run(cfg, config_path, progress, quick, plan)
        write.write_run(Path(out_dir), out.summary, out.files, lock=False)
    return out
