"""What ``python -m sts_jax.tune`` runs, as library functions: one study, the default pair, or the realism study.

* :func:`run_study`: one config -> scenario -> study -> ``summary.json``, tables and figures in one folder.
* :func:`run_default`: the default job: the ``paper`` protocol and the ``retuned`` study, each in its own
  sub-folder, with the two side by side at the top level (one J(alpha) figure, one table).
* :func:`run_realism`: a config with a ``[realism]`` section: its base studies ideal and realistic, and alpha*
  against noise and delay.
* :func:`run_experiment`: a config with ``[experiment] kind``: one research experiment
  (:mod:`sts_jax.studies`).

The tuning configs ship with the package (:func:`config_dir`), so an installed package finds them without a
checkout.
"""

from __future__ import annotations

import importlib.resources
import os
import time
from pathlib import Path
from typing import Any

from sts_jax import scenario
from sts_jax.config import loader as config_mod
from sts_jax.config.loader import Config
from sts_jax.report import outputs
from sts_jax.studies import alpha as study
from sts_jax.studies import alpha_summary as summary
from sts_jax.studies import realism
from sts_jax.tuning import evaluator as tuning

DEFAULT_STUDIES: tuple[str, ...] = ("paper.toml", "retuned.toml")
"""The default job's studies (files in :func:`config_dir`), in report order."""


class InputError(ValueError):
    """Bad input found before the first rollout; the message names the file and the key."""


def config_dir() -> Path:
    """The folder of the shipped tuning configs: ``tuning/`` of a checkout, else the installed copy."""
    repo = Path(__file__).resolve().parent.parent / "tuning"
    if (repo / DEFAULT_STUDIES[0]).is_file():
        return repo
    # files() of a data-only package may be a MultiplexedPath; a file inside it is a real path.
    return Path(str(importlib.resources.files("sts_jax.configs").joinpath(DEFAULT_STUDIES[0]))).parent


def run_study(cfg: Config, out_dir: Path, progress: tuning.ProgressFn = tuning.no_progress,
              config_path: str | None = None, quick: bool = False) -> tuple[dict[str, Any], study.StudyResult]:
    """Build, run and write one study; returns its summary and result."""
    t0 = time.perf_counter()
    res = study.run(scenario.build(cfg), progress)
    s = summary.build(res, config_path=config_path, quick=quick)
    s["wall_time_s"]["total_s"] = round(time.perf_counter() - t0, 3)
    outputs.write_all(out_dir, s, res)
    s["wall_time_s"]["total_with_outputs_s"] = round(time.perf_counter() - t0, 3)
    outputs.write_summary(out_dir, s)
    return s, res


def default_configs(quick: bool = False, seed: int | None = None,
                    backend: str | None = None) -> list[tuple[Path, Config]]:
    """The default job's configs (``--quick``, ``--seed`` and ``--backend`` applied)."""
    return [(config_dir() / name,
             config_mod.with_seed(config_mod.load(config_dir() / name, quick=quick), seed, backend))
            for name in DEFAULT_STUDIES]


def preflight(cfg: Config | None, config_path: Path | None, out_dir: Path, quick: bool = False,
              seed: int | None = None, backend: str | None = None) -> list[tuple[Path, Config]]:
    """Check everything a run needs before its first rollout; return the configs it will run.

    Checks: the output folder can be written (and is not a file); every plant (``scenario.model``,
    ``run.paper_preset_plants``) loads; every reference loads and stays inside the plant's range of motion;
    a realism config's studies exist and load. Raises :class:`InputError` naming the file and key.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: exists and is not a folder")
    parent = next((p for p in [out_dir, *out_dir.parents] if p.exists()), Path("."))
    if not os.access(parent, os.W_OK):
        raise InputError(f"--out {out_dir}: {parent} is not writable")
    if cfg is None:
        plan = default_configs(quick, seed, backend)
    elif cfg.realism.studies:
        try:
            plan = [(p, config_mod.with_seed(c, seed, backend))
                    for p, c in realism.study_configs(cfg, config_path or ".")]
        except config_mod.ConfigError as e:
            raise InputError(f"{config_path}: realism.studies: {e}") from None
    else:
        plan = [(config_path or Path("."), cfg)]
        if cfg.experiment.realistic_loop:
            try:
                config_mod.load(cfg.experiment.realistic_loop)
            except config_mod.ConfigError as e:
                raise InputError(f"{config_path}: experiment.realistic_loop: {e}") from None
    for path, c in plan:
        _check_inputs(path, c)
    return plan


def _check_inputs(path: Path, cfg: Config) -> None:
    import mujoco

    from sts_jax import reference
    from sts_jax.plant import model

    plants = {}
    for key, name in [("scenario.model", cfg.scenario.model)] + [
            ("run.paper_preset_plants", n) for n in cfg.run.paper_preset_plants]:
        try:
            plants[name] = model.load(name)
        except (ValueError, FileNotFoundError, mujoco.FatalError) as e:
            raise InputError(f"{path}: {key}: {_one_line(e)}") from None
        except Exception as e:  # MuJoCo's XML parser raises plain exceptions for broken files
            raise InputError(f"{path}: {key}: cannot load {name!r}: {_one_line(e)}") from None
    try:
        ref = scenario.load_reference(cfg)
        reference.check_ranges(ref, plants[cfg.scenario.model].joint_range)
    except (ValueError, FileNotFoundError) as e:
        raise InputError(f"{path}: scenario.reference: {_one_line(e)}") from None


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def failures(studies: dict[str, dict[str, Any]]) -> list[str]:
    """Why a finished run must not count as a success: every alpha-grid rollout diverged, or the tuned
    Hybrid (alpha*) diverged. Empty when the run is sound."""
    out = []
    for name, s in studies.items():
        if "alpha" not in s:
            continue
        if all(s["alpha"]["grid"]["diverged"]):
            out.append(f"study {name}: every rollout of the alpha grid diverged (the wearer fell); alpha* is "
                       "meaningless")
        elif s["controllers"]["Hybrid"]["diverged"]:
            out.append(f"study {name}: the tuned Hybrid (alpha* = {s['alpha']['alpha_star_grid']:.2f}) diverged")
    return out


def run_default(out_dir: Path, progress: tuning.ProgressFn = tuning.no_progress, quick: bool = False,
                seed: int | None = None, plan: list[tuple[Path, Config]] | None = None) -> dict[str, Any]:
    """The default job (see the module docstring); returns the top-level summary."""
    t0 = time.perf_counter()
    summaries, results = {}, {}
    for path, cfg in plan or default_configs(quick, seed):
        label = f"tuning/{path.name}"
        summaries[cfg.scenario.name], results[cfg.scenario.name] = run_study(
            cfg, Path(out_dir) / cfg.scenario.name, progress, label, quick)
    extra = {"quick": quick, "machine": summary.machine(),
             "wall_time_s": {"total_s": round(time.perf_counter() - t0, 3),
                             **{n: s["wall_time_s"]["total_with_outputs_s"] for n, s in summaries.items()}}}
    outputs.write_combined(out_dir, summaries, results, extra)
    return {"studies": summaries, **extra}


def run_experiment(cfg: Config, config_path: Path, out_dir: Path, progress: tuning.ProgressFn = tuning.no_progress,
                   quick: bool = False) -> dict[str, Any]:
    """The research experiment of a config with ``[experiment] kind`` (:mod:`sts_jax.studies`); returns its
    summary (``"headline"``: lines for the CLI; ``"failures"``: why the run must not count as a success)."""
    from sts_jax import studies as experiments

    t0 = time.perf_counter()
    s = experiments.run(cfg, config_path, out_dir, progress, quick)
    s.setdefault("wall_time_s", {})["total_s"] = round(time.perf_counter() - t0, 3)
    return s


def run_realism(cfg: Config, config_path: Path, out_dir: Path, progress: tuning.ProgressFn = tuning.no_progress,
                quick: bool = False, plan: list[tuple[Path, Config]] | None = None) -> dict[str, Any]:
    """The realism study of a config with ``[realism] studies`` (``plan``: its base configs, as preflight
    returned them); returns its summary."""
    t0 = time.perf_counter()
    bases = [base for _, base in (plan or realism.study_configs(cfg, config_path))]
    res = realism.run(cfg, bases, progress, quick)
    loop, se, ac = cfg.loop, cfg.sensing, cfg.actuation
    velocity = f"estimated, {se.velocity_cutoff_hz:g} Hz low-pass" if se.estimate_velocity else "true"
    desc = (f"control {loop.control_hz:g} Hz, physics x{loop.physics_substeps}, delay {loop.delay_samples} "
            f"samples; sensing {se.model} ({se.counts_per_rev:g} counts/rev, noise {se.noise_std_deg:g} deg, "
            f"velocity {velocity}); "
            f"actuation {ac.model} (lag {ac.time_constant_s:g} s, rate limit {ac.rate_limit_Nm_per_s:g} N m/s, "
            f"gear {ac.gear_ratio:g}, rotor {ac.rotor_inertia_kgm2:g} kg m^2)")
    s: dict[str, Any] = {
        "study": cfg.scenario.name, "quick": quick, "config": config_mod.to_dict(cfg),
        "config_file": str(config_path), "realistic_loop": desc, "machine": summary.machine(),
        "studies": {name: {"ideal": outputs.headline(summary.build(st.ideal, quick=quick)),
                           "realistic": outputs.headline(summary.build(st.realistic, quick=quick))}
                    for name, st in res.items()},
    }
    s["wall_time_s"] = {"total_s": round(time.perf_counter() - t0, 3)}
    outputs.write_realism(out_dir, s, res)
    return s
