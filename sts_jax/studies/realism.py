"""The realism study: does the blend pay off once sensing, delay and the motors are not ideal?

For each base study (the paper protocol and the retuned one, each its own config file):

1. the study as configured (ideal loop);
2. the same study with the realism config's loop, sensing and actuation (every gain re-tuned as the study's
   protocol says: the paper protocol keeps Table 3's gains, the retuned one retunes them under realism);
3. alpha* against the angle-noise level (the encoder's velocity estimate on, no quantisation, actuation ideal)
   and against the command delay (sensing and actuation ideal), with the gains of step 1 and alpha re-tuned
   on a grid at every level. Each sweep is one compiled batch over (level x alpha): the noise level and the
   delay are traced loop parameters, and every level sees the same seeded noise sequence (common random
   numbers), so the curves are smooth in the level.

Its files (:data:`REALISM_FILES`, :func:`realism_files`) are at the end of this module.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sts_jax import scenario
from sts_jax.config import loader as config_mod
from sts_jax.config.loader import Config
from sts_jax.controllers import pid_lqr as controllers
from sts_jax.controllers.registry import CONTROLLER_NAMES
from sts_jax.conventions import JOINT_TYPES
from sts_jax.loop.rollout import LoopParams
from sts_jax.report import figures
from sts_jax.report import tables as report
from sts_jax.report.clock import Clock
from sts_jax.report.write import Renderer
from sts_jax.studies import alpha as study
from sts_jax.studies import alpha_report, alpha_summary
from sts_jax.studies.contract import Output
from sts_jax.tuning import evaluator as tuning


@dataclasses.dataclass
class Sweep:
    """alpha* against one swept loop parameter.

    Attributes:
        parameter: ``"noise_std_deg"`` or ``"delay_samples"``.
        levels: The swept values, (L,).
        alphas: The alpha grid, (A,).
        costs: Cost terms per (level, alpha), each (L, A).
        alpha_star: argmin over alpha of J per level (NaN where every alpha diverged), (L,).
        J_star: J at alpha* per level, (L,).
        J_pid, J_lqr: J at alpha = 0 and 1 per level, (L,).
    """

    parameter: str
    levels: np.ndarray
    alphas: np.ndarray
    costs: tuning.Costs
    alpha_star: np.ndarray
    J_star: np.ndarray
    J_pid: np.ndarray
    J_lqr: np.ndarray


@dataclasses.dataclass
class RealismStudy:
    """One base study: its ideal run, its realistic run, and the two sweeps."""

    name: str
    ideal: study.StudyResult
    realistic: study.StudyResult
    noise: Sweep
    delay: Sweep


def with_loop(base: Config, realism: Config) -> Config:
    """The base study's config with the realism config's ``[loop]``, ``[sensing]`` and ``[actuation]``."""
    return dataclasses.replace(
        base,
        loop=realism.loop,
        sensing=realism.sensing,
        actuation=realism.actuation,
        scenario=dataclasses.replace(base.scenario, name=f"{base.scenario.name}_realistic"),
    )


def _sweep(
    scn: scenario.Scenario,
    base: Any,
    parameter: str,
    levels,
    loop_params: list[LoopParams],
    alpha_step: float,
    progress: tuning.ProgressFn,
) -> Sweep:
    alphas = np.linspace(0.0, 1.0, int(round(1.0 / alpha_step)) + 1)
    L, A = len(levels), len(alphas)
    ev = tuning.Evaluator(scn, controllers.hybrid(), chunk=scn.config.run.batch_chunk, vary_loop=True)
    ctrl = tuning.broadcast(base, L * A)._replace(alpha=jnp.tile(jnp.asarray(alphas, base.lqr.K.dtype), L))
    lps = jax.tree.map(lambda *xs: jnp.repeat(jnp.stack([jnp.asarray(x) for x in xs]), A, axis=0), *loop_params)
    costs = ev.costs((ctrl, lps), progress, f"{scn.config.scenario.name}: alpha vs {parameter}")
    costs = tuning.Costs(*(np.asarray(c).reshape(L, A) for c in costs))
    J = costs.J(*scn.weights)
    finite = np.isfinite(J).any(axis=1)
    best = np.argmin(J, axis=1)
    a_star = np.where(finite, alphas[best], np.nan)
    J_star = np.where(finite, J[np.arange(L), best], np.inf)
    return Sweep(parameter, np.asarray(levels, float), alphas, costs, a_star, J_star, J[:, 0], J[:, -1])


def noise_sweep(base_cfg: Config, realism: Config, gains: Any, progress: tuning.ProgressFn) -> Sweep:
    """alpha* against angle noise (rad = deg2rad(level)) with the realism config's velocity estimator."""
    se = dataclasses.replace(realism.sensing, model="encoder", counts_per_rev=0.0, noise_std_deg=0.0)
    cfg = dataclasses.replace(base_cfg, sensing=se)
    scn = scenario.build(cfg)
    levels = realism.realism.noise_std_deg
    lp0 = scn.loop_params
    lps = [
        lp0._replace(sensor=lp0.sensor._replace(noise_std_rad=jnp.full_like(lp0.sensor.noise_std_rad, np.deg2rad(v))))
        for v in levels
    ]
    return _sweep(scn, gains, "noise_std_deg", levels, lps, realism.realism.alpha_step, progress)


def delay_sweep(base_cfg: Config, realism: Config, gains: Any, progress: tuning.ProgressFn) -> Sweep:
    """alpha* against the command delay in control samples (sensing and actuation ideal)."""
    levels = realism.realism.delay_samples
    cfg = dataclasses.replace(base_cfg, loop=dataclasses.replace(base_cfg.loop, delay_samples=int(max(levels))))
    scn = scenario.build(cfg)
    lps = [scn.loop_params._replace(delay_steps=jnp.asarray(int(v))) for v in levels]
    return _sweep(scn, gains, "delay_samples", levels, lps, realism.realism.alpha_step, progress)


def study_configs(realism: Config, realism_path: str | Path) -> list[tuple[Path, Config]]:
    """The base studies' configs, paths relative to the realism config's folder; ``--quick`` applies to them
    when it applied to the realism config."""
    folder = Path(realism_path).resolve().parent
    return [(folder / name, config_mod.load(folder / name)) for name in realism.realism.studies]


def compute(
    realism: Config, bases: list[Config], progress: tuning.ProgressFn = tuning.no_progress, quick: bool = False
) -> dict[str, RealismStudy]:
    """Run the realism study over the base study configs (see the module docstring); writes nothing."""
    out = {}
    for base in bases:
        base = config_mod.apply_quick(base) if quick else base
        name = base.scenario.name
        ideal = study.compute(scenario.build(base), progress)
        realistic = study.compute(scenario.build(with_loop(base, realism)), progress)
        gains = ideal.controllers["Hybrid"]
        out[name] = RealismStudy(
            name,
            ideal,
            realistic,
            noise_sweep(base, realism, gains, progress),
            delay_sweep(base, realism, gains, progress),
        )
    return out


def loop_description(cfg: Config) -> str:
    """One line naming the realistic loop's rates, delay, sensing and actuation."""
    loop, se, ac = cfg.loop, cfg.sensing, cfg.actuation
    velocity = f"estimated, {se.velocity_cutoff_hz:g} Hz low-pass" if se.estimate_velocity else "true"
    return (
        f"control {loop.control_hz:g} Hz, physics x{loop.physics_substeps}, delay {loop.delay_samples} "
        f"samples; sensing {se.model} ({se.counts_per_rev:g} counts/rev, noise {se.noise_std_deg:g} deg, "
        f"velocity {velocity}); "
        f"actuation {ac.model} (lag {ac.time_constant_s:g} s, rate limit {ac.rate_limit_Nm_per_s:g} N m/s, "
        f"gear {ac.gear_ratio:g}, rotor {ac.rotor_inertia_kgm2:g} kg m^2)"
    )


def run(
    cfg: Config,
    config_path: str | Path | None = None,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
    plan: list[tuple[Path, Config]] | None = None,
) -> Output:
    """The realism study of a config with ``[realism] studies`` (``plan``: its base configs, as the
    preflight returned them; loaded from ``config_path`` when None)."""
    clock = Clock()
    bases = [base for _, base in (plan or study_configs(cfg, config_path or "."))]
    res = compute(cfg, bases, progress, quick)
    clock.mark("compute_s")
    s: dict[str, Any] = {
        "study": cfg.scenario.name,
        "quick": quick,
        "config": config_mod.to_dict(cfg),
        "config_file": str(config_path),
        "realistic_loop": loop_description(cfg),
        "machine": alpha_summary.machine(),
        "studies": {
            name: {
                "ideal": alpha_report.headline(alpha_summary.build(st.ideal, quick=quick)),
                "realistic": alpha_report.headline(alpha_summary.build(st.realistic, quick=quick)),
                "noise": sweep_dict(st.noise),
                "delay": sweep_dict(st.delay),
            }
            for name, st in res.items()
        },
    }
    s["wall_time_s"] = {"total_s": clock.total()}
    s["stage_times_s"] = clock.stage_times()
    return Output(s, realism_files(s, res))


REALISM_FILES = {
    "summary.json": "per base study: alpha* and the three controllers ideal and realistic, and both sweeps",
    "tables.md": "the same as tables",
    "alpha_vs_noise.png": "alpha* against the angle-noise level, per base study",
    "alpha_vs_delay.png": "alpha* against the command delay, per base study",
}


def realism_markdown(summary: Mapping[str, Any]) -> str:
    """The realism study as Markdown tables."""
    lines = ["# sts_jax realism study", "", "Realistic loop: " + summary["realistic_loop"], ""]
    for name, st in summary["studies"].items():
        lines += [
            f"## `{name}`",
            "",
            "| run | alpha* grid | alpha* GD | J PID | J LQR | J Hybrid(alpha*) | "
            "RMSE hip/knee/ankle PID | LQR | Hybrid (deg) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for run in ("ideal", "realistic"):
            h = st[run]
            c = h["controllers"]

            def rm(n, c=c):
                return " / ".join(f"{c[n]['rmse_deg'][jt]:.2f}" for jt in JOINT_TYPES)

            gd = ", ".join(f"{x:.3f}" for x in h["alpha_star_gd"])
            lines.append(
                f"| {run} | {alpha_report.alpha_text(h['alpha_star_grid'], 2)} | "
                + gd
                + " | "
                + " | ".join(report.format_value(c[n]["J"], ".4g") for n in CONTROLLER_NAMES)
                + " | "
                + " | ".join(rm(n) for n in CONTROLLER_NAMES)
                + " |"
            )
        for key, label in (("noise", "angle noise (deg rms)"), ("delay", "delay (control samples)")):
            sw = st[key]
            lines += [
                "",
                f"alpha* against {label}:",
                "",
                "| level | alpha* | J(alpha*) | J(0) | J(1) |",
                "|---|---|---|---|---|",
            ]
            for lv, a, j, j0, j1 in zip(sw["levels"], sw["alpha_star"], sw["J_star"], sw["J_alpha0"], sw["J_alpha1"]):
                lines.append(
                    f"| {lv:g} | {report.format_value(a, '.2f')} | {report.format_value(j, '.4g')} | "
                    f"{report.format_value(j0, '.4g')} | {report.format_value(j1, '.4g')} |"
                )
        lines.append("")
    return "\n".join(lines) + "\n"


def sweep_dict(sw: Any) -> dict[str, Any]:
    """A realism sweep (:class:`sts_jax.studies.realism.Sweep`) as summary data."""
    return {
        "parameter": sw.parameter,
        "levels": sw.levels.tolist(),
        "alpha_star": sw.alpha_star.tolist(),
        "J_star": sw.J_star.tolist(),
        "J_alpha0": sw.J_pid.tolist(),
        "J_alpha1": sw.J_lqr.tolist(),
        "alpha_step": float(sw.alphas[1] - sw.alphas[0]),
    }


def realism_files(summary: Mapping[str, Any], studies: Mapping[str, Any]) -> dict[str, Renderer]:
    """The realism study's files (see :data:`REALISM_FILES`) but ``summary.json``."""
    return {
        "tables.md": lambda p: report.write_text(p, realism_markdown(summary)),
        "alpha_vs_noise.png": lambda p: figures.plot_alpha_vs_level(
            {n: (st.noise.levels, st.noise.alpha_star) for n, st in studies.items()},
            "angle noise (deg rms), velocity from the measured angle",
            path=p,
        ),
        "alpha_vs_delay.png": lambda p: figures.plot_alpha_vs_level(
            {n: (st.delay.levels, st.delay.alpha_star) for n, st in studies.items()},
            "command delay (control samples of 1 ms)",
            path=p,
        ),
    }
