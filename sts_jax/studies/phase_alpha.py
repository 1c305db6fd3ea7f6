"""Experiment ``phase_alpha``: one alpha per sit-to-stand phase against the single alpha of the paper.

1. The config's alpha study (:func:`sts_jax.studies.alpha.run`): gains, the single alpha* by grid and gradient.
2. The same gains with a phase-scheduled alpha (:mod:`sts_jax.controllers.phase_hybrid`): a coarse grid over the three
   alphas (``phase_alpha.grid_step``; (1/step + 1)^3 rollouts in one vmapped batch) and gradient descent on
   the three logits (forward mode: three parameters) from the single alpha* and from the grid's best point.
3. Both controllers' full rollouts: J, RMSE per phase, outcome metrics; a figure of alpha(t) and the error.
4. Beside those nominal numbers (``"ensemble"``, :func:`ensemble_study`): the three alphas tuned again on the
   training ensemble's risk (``[ensemble]``: CVaR of J + a fall penalty, gradient descent), and the single
   alpha*, the phase alphas, the single ensemble alpha* and the ensemble-tuned phase alphas on the held-out
   test ensemble; the sampled-loop margins of each at the seated and standing poses (``"margins"``).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure
from scipy.special import expit

from sts_jax import conventions, scenario
from sts_jax.config.loader import Config
from sts_jax.controllers import phase_hybrid
from sts_jax.controllers.pid_lqr import HybridParams
from sts_jax.loop import outcomes
from sts_jax.loop.rollout import Rollout, composite_cost
from sts_jax.report import tables as report
from sts_jax.report.clock import Clock
from sts_jax.studies import alpha as study
from sts_jax.studies import common
from sts_jax.studies.contract import Output, output
from sts_jax.tuning import descent
from sts_jax.tuning import ensemble as ensemble_mod
from sts_jax.tuning import evaluator as tuning


def phase_rmse_deg(r: Rollout, phase_times: tuple[float, float], t_motion_end: float) -> list[float]:
    """Pooled RMS tracking error (deg, all joints) in each of the three phases of the motion."""
    t, e = np.asarray(r.t), np.asarray(r.q_ref) - np.asarray(r.q)
    t1, t2 = phase_times
    masks = [t < t1, (t >= t1) & (t < t2), (t >= t2) & np.asarray(conventions.motion_mask(t, t_motion_end))]
    return [float(np.rad2deg(np.sqrt(np.mean(e[m] ** 2)))) for m in masks]


def plot(
    t: np.ndarray,
    schedules: dict[str, np.ndarray],
    errors: dict[str, np.ndarray],
    phase_times: tuple[float, float],
    t_motion_end: float,
) -> Figure:
    """alpha(t) of each controller (top) and its RMS error over the joints, deg (bottom)."""
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i, (name, a) in enumerate(schedules.items()):
        ax1.plot(t, a, label=name, color=f"C{i}")
        ax2.plot(t, errors[name], label=name, color=f"C{i}")
    for ax in (ax1, ax2):
        for tb in (*phase_times, t_motion_end):
            ax.axvline(tb, color="0.6", lw=0.8, ls="--")
    ax1.set_ylabel("alpha(t)")
    ax1.set_ylim(-0.02, 1.02)
    ax1.legend(fontsize=8)
    ax1.set_title("Single alpha vs one alpha per phase (dashed: phase boundaries, motion end)")
    ax2.set_ylabel("RMS error over joints (deg)")
    ax2.set_xlabel("t (s)")
    return fig


def run(
    cfg: Config,
    config_path: Path,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
    plan: Any = None,
) -> Output:
    """Run the study (see the module docstring); returns its summary and files (``plan`` is not used: one
    config)."""
    clock = Clock()
    scn = scenario.build(cfg)
    w1, w2 = scn.weights
    single = study.compute(scn, progress)
    clock.mark("single_alpha_study_s")
    base = single.controllers["Hybrid"]
    t1, t2 = (float(x) for x in scn.reference.phase_times)
    phase_times = (t1, t2)
    ph = cfg.phase_alpha
    p0 = phase_hybrid.from_hybrid(base, base.alpha, phase_times, ph.blend_s)
    ev = tuning.Evaluator(scn, phase_hybrid.phase_hybrid(), chunk=cfg.run.batch_chunk)

    levels = np.linspace(0.0, 1.0, int(round(1.0 / ph.grid_step)) + 1)
    combos = np.array(list(itertools.product(levels, repeat=3)))
    batch = tuning.broadcast(p0, len(combos))._replace(alphas=jnp.asarray(combos, base.lqr.K.dtype))
    costs, best_grid = tuning.grid_search(ev, batch, w1, w2, progress, "phase alpha grid")
    J_grid = costs.J(w1, w2)
    clock.mark("phase_grid_s")

    starts = [np.full(3, float(single.alpha_grid))]
    if best_grid >= 0:
        starts.append(combos[best_grid])
    s = np.clip(np.array(starts), 1e-3, 1 - 1e-3)
    theta0 = jnp.asarray(np.log(s) - np.log1p(-s), base.lqr.K.dtype)
    g = cfg.gradient
    paths = descent.gradient_descent(
        ev, phase_hybrid.with_logits, theta0, w1, w2, ph.learning_rate, ph.steps, g.optimizer, progress, extra=p0
    )
    clock.mark("phase_gradient_s")
    best_path = min(paths, key=lambda p: p.J[p.best_index])
    alphas_gd = expit(best_path.theta[best_path.best_index])
    candidates = {"GD": (alphas_gd, float(best_path.J[best_path.best_index]))}
    if best_grid >= 0:
        candidates["grid"] = (combos[best_grid], float(J_grid[best_grid]))
    how, (alphas_best, _) = min(candidates.items(), key=lambda kv: kv[1][1])
    phased = p0._replace(alphas=jnp.asarray(alphas_best, base.lqr.K.dtype))
    single_p = p0  # all three alphas at the single alpha*: the single-alpha Hybrid, bit for bit
    outs = ev.trajectories(tuning.stack([single_p, phased]))
    rolls = {name: Rollout(*(x[i] for x in outs)) for i, name in enumerate(("single alpha", "phase alpha"))}
    clock.mark("evaluation_s")
    ens, named = ensemble_study(ev, scn, single, p0, phased, progress)
    clock.mark("ensemble_s")
    margins = phase_margins(scn, named)
    clock.mark("margins_s")

    t_end = scn.t_motion_end
    rows, outc = [], {}
    for name, r in rolls.items():
        rmse_ph = phase_rmse_deg(r, phase_times, t_end)
        alphas = np.asarray(p0.alphas if name == "single alpha" else phased.alphas)
        rows.append(
            {
                "controller": name,
                "alpha_1": alphas[0],
                "alpha_2": alphas[1],
                "alpha_3": alphas[2],
                "J": float(composite_cost(r, w1, w2)),
                "RMSE_total (deg)": float(np.rad2deg(r.rmse_total)),
                "RMSE phase 1 (deg)": rmse_ph[0],
                "RMSE phase 2 (deg)": rmse_ph[1],
                "RMSE phase 3 (deg)": rmse_ph[2],
                "effort (N^2 m^2 s)": float(r.effort),
                "diverged": bool(r.diverged),
            }
        )
        outc[name] = outcomes.from_rollout(scn.plant, scn.plant_params, r, t_end)
    J_single, J_phase = rows[0]["J"], rows[1]["J"]
    improvement = 100.0 * (1.0 - J_phase / J_single) if np.isfinite(J_single) and J_single > 0 else float("nan")
    t = np.asarray(rolls["single alpha"].t)
    schedules = {
        "single alpha": np.asarray(phase_hybrid.alpha_at(p0, t)),
        "phase alpha": np.asarray(phase_hybrid.alpha_at(phased, t)),
    }
    errors = {
        n: np.rad2deg(np.sqrt(np.mean((np.asarray(r.q_ref) - np.asarray(r.q)) ** 2, axis=1))) for n, r in rolls.items()
    }
    fig = plot(t, schedules, errors, phase_times, t_end)

    summary = common.header(cfg, config_path, quick)
    summary.update(
        {
            "single_alpha": {"alpha_star_grid": single.alpha_grid, "alpha_star_gd": single.alpha_gd},
            "phase_alpha": {
                "phase_times_s": list(phase_times),
                "blend_s": ph.blend_s,
                "grid": {
                    "levels": levels.tolist(),
                    "n": len(combos),
                    "best": combos[best_grid].tolist() if best_grid >= 0 else None,
                    "J_best": float(J_grid[best_grid]) if best_grid >= 0 else None,
                    "diverged_fraction": float(np.mean(costs.diverged)),
                },
                "gradient_descent": [
                    {
                        "start": expit(p.theta[0]).tolist(),
                        "alphas_best": expit(p.theta[p.best_index]).tolist(),
                        "J": p.J.tolist(),
                    }
                    for p in paths
                ],
                "alphas": np.asarray(phased.alphas).tolist(),
                "chosen_by": how,
            },
            "controllers": rows,
            "outcomes": outc,
            "J_reduction_pct": improvement,
            "ensemble": ens,
            "margins": margins,
            "wall_time_s": clock.wall_times(),
            "stage_times_s": clock.stage_times(),
        }
    )
    a = np.asarray(phased.alphas)
    summary["headline"] = [
        f"single alpha* = {single.alpha_grid:.3f}: J = {J_single:.5g}",
        f"phase alphas = {a[0]:.3f} / {a[1]:.3f} / {a[2]:.3f} (by {how}): J = {J_phase:.5g} "
        f"({improvement:+.1f} % vs single)",
        *ensemble_headline(ens),
    ]
    summary["failures"] = [f"the {r['controller']} Hybrid diverged" for r in rows if r["diverged"]]
    md = (
        "\n".join(
            [
                "# Phase-scheduled alpha",
                "",
                outputs_line(summary),
                "",
                report.markdown_table(rows, float_fmt=".4g"),
                "",
                "## Sit-to-stand outcomes",
                "",
                report.markdown_table(outcomes.table_rows(outc), float_fmt=".3g"),
                "",
                common.ensemble_markdown(ens),
                ensemble_tuning_line(ens),
                "",
                common.margins_markdown(margins),
            ]
        )
        + "\n"
    )
    return output(summary, md, {"phase_alpha.png": fig}, {"controllers.csv": rows})


NOMINAL_START = "phase alpha"
ENSEMBLE_TUNED = "phase alpha (ensemble-tuned)"


def ensemble_study(
    ev: tuning.Evaluator,
    scn: scenario.Scenario,
    single: study.StudyResult,
    p0: phase_hybrid.PhaseHybridParams,
    phased: phase_hybrid.PhaseHybridParams,
    progress: tuning.ProgressFn,
) -> tuple[dict[str, Any], dict[str, phase_hybrid.PhaseHybridParams]]:
    """The phase alphas tuned on the training ensemble's risk (:func:`sts_jax.tuning.ensemble.descend`: CVaR of
    J + P x fell over the training members, forward-mode gradient on the three logits, ``[phase_alpha]`` steps
    and learning rate) from the nominal phase alphas and from the single alpha study's ensemble alpha*; the
    best kept iterate of the two with the lower training risk is the answer. Then the single alpha*, the
    nominal phase alphas, the single ensemble alpha* and the ensemble-tuned phase alphas on the held-out test
    ensemble. Returns the summary's ``"ensemble"`` section and the four controllers by name."""
    cfg, spec, (w1, w2) = scn.config, scn.config.ensemble, scn.weights
    if single.ensemble is not None:  # the alpha study drew the same pair
        train, test, alpha_ens = single.ensemble.train, single.ensemble.test, single.ensemble.alpha_star
    else:
        (train, test), alpha_ens = ensemble_mod.pair(scn), None
    dtype = p0.lqr.K.dtype
    starts = {"nominal phase alphas": np.asarray(phased.alphas)}
    if alpha_ens is not None:
        starts["single ensemble alpha*"] = np.full(3, alpha_ens)
    paths = {}
    for label, a in starts.items():
        a = np.clip(a, 1e-3, 1 - 1e-3)
        logits = jnp.asarray(np.log(a) - np.log1p(-a), dtype)
        paths[label] = ensemble_mod.descend(
            ev,
            phase_hybrid.with_logits,
            logits,
            p0,
            train,
            spec,
            w1,
            w2,
            cfg.phase_alpha.learning_rate,
            cfg.phase_alpha.steps,
            cfg.gradient.optimizer,
            progress,
            f"phase alphas on the training ensemble (from the {label})",
        )
    chosen = min(paths, key=lambda k: paths[k].objective[paths[k].best_index])
    tuned = p0._replace(alphas=jnp.asarray(expit(np.asarray(paths[chosen].best_theta)), dtype))
    named = {"single alpha": p0, NOMINAL_START: phased}
    if alpha_ens is not None:
        named["single alpha (ensemble alpha*)"] = p0._replace(alphas=jnp.full(3, alpha_ens, dtype))
    named[ENSEMBLE_TUNED] = tuned
    ens = common.ensemble_section(ev, scn, named, w1, w2, progress, test)
    ens["train"] = ensemble_mod.describe(train)
    key = common.penalized_key(spec.cvar_level)
    r = ens["test_results"]
    ens["tuning"] = {
        "objective": f"CVaR_{spec.cvar_level:g} of J + {spec.fall_penalty:g} x fell over the {train.size} training "
        f"members (seed {train.seed}), gradient descent on the three alpha logits",
        "starts": {
            label: {
                "alphas_start": expit(np.asarray(p.theta[0])).tolist(),
                "alphas_best": expit(np.asarray(p.best_theta)).tolist(),
                "training_risk_start": float(p.objective[0]),
                "training_risk_best": float(p.objective[p.best_index]),
                "training_fall_rate_start": float(p.fall_rate[0]),
                "training_fall_rate_best": float(p.fall_rate[p.best_index]),
                "steps": len(p.objective) - 1,
                "rejected_steps": int((~p.accepted).sum()),
            }
            for label, p in paths.items()
        },
        "chosen_start": chosen,
        "alphas": np.asarray(tuned.alphas).tolist(),
        "claim": {
            "statement": f"the ensemble-tuned phase alphas beat the nominal-tuned ones on the test members' "
            f"penalised CVaR_{spec.cvar_level:g} of J (the tuner's objective)",
            "holds": bool(r[ENSEMBLE_TUNED][key] < r[NOMINAL_START][key]),
            "ensemble_tuned": r[ENSEMBLE_TUNED][key],
            "nominal_tuned": r[NOMINAL_START][key],
            "stand_rate": {
                "ensemble_tuned": r[ENSEMBLE_TUNED]["stand_rate"],
                "nominal_tuned": r[NOMINAL_START]["stand_rate"],
            },
            "note": "where the tail's members fall under both controllers, the penalised CVaR compares the "
            "J of their rollouts frozen at the fall: read it beside the stand rate",
        },
    }
    return ens, named


def phase_margins(scn: scenario.Scenario, named: dict[str, phase_hybrid.PhaseHybridParams]) -> dict[str, Any]:
    """Margins of each phase-scheduled controller as the Hybrid it is at each pose: alpha(0) (the first
    phase's alpha) at the seated start, alpha at the end of the motion (the extension phase's, held after it)
    at the standing operating pose."""

    def at(p: phase_hybrid.PhaseHybridParams, t: float) -> HybridParams:
        return HybridParams(phase_hybrid.alpha_at(p, t), p.pid, p.lqr)

    lins = common.poses(scn)
    times = {common.STANDING: scn.t_motion_end, common.SEATED: 0.0}
    return {
        "note": common.margins_note(
            "a phase-scheduled alpha is a time-varying law: each pose is scored as "
            "the fixed Hybrid at alpha(t) of its time (seated: t = 0, phase 1; "
            "standing: the end of the motion, phase 3 and the hold)"
        ),
        **{
            pose: common.margins_at(scn, lins[pose], {n: at(p, t) for n, p in named.items()})
            for pose, t in times.items()
        },
    }


def ensemble_headline(ens: dict[str, Any]) -> list[str]:
    """The ensemble lines of the headline: stand rates and penalised CVaR on the test members, the claim."""
    key = common.penalized_key(ens["cvar_level"])
    c = ens["tuning"]["claim"]
    return [
        f"held-out test ensemble (N = {ens['test']['members']}): stand rate, penalised CVaR_{ens['cvar_level']:g}: "
        + "; ".join(f"{n} {100 * r['stand_rate']:.0f}%, {r[key]:.4g}" for n, r in ens["test_results"].items()),
        "ensemble-tuned phase alphas "
        + "/".join(f"{x:.3f}" for x in ens["tuning"]["alphas"])
        + f" vs nominal-tuned on the test members: penalised CVaR {c['ensemble_tuned']:.4g} vs "
        f"{c['nominal_tuned']:.4g} ({'better' if c['holds'] else 'NOT better'}), stand rate "
        f"{100 * c['stand_rate']['ensemble_tuned']:.0f}% vs {100 * c['stand_rate']['nominal_tuned']:.0f}%",
    ]


def ensemble_tuning_line(ens: dict[str, Any]) -> str:
    """How the ensemble-tuned phase alphas were found, and the claim, for the tables."""
    t = ens["tuning"]
    starts = "; ".join(
        f"from the {k} "
        + "/".join(f"{x:.3f}" for x in v["alphas_start"])
        + f": training risk {v['training_risk_start']:.4g} -> {v['training_risk_best']:.4g}"
        for k, v in t["starts"].items()
    )
    return (
        f"Ensemble-tuned phase alphas: {t['objective']}; {starts}; chosen: from the {t['chosen_start']}, "
        + "/".join(f"{x:.3f}" for x in t["alphas"])
        + f". Claim: {t['claim']['statement']}: "
        f"**{'holds' if t['claim']['holds'] else 'does not hold'}** (stand rate "
        f"{t['claim']['stand_rate']['ensemble_tuned']:.0%} ensemble-tuned vs "
        f"{t['claim']['stand_rate']['nominal_tuned']:.0%} nominal-tuned; {t['claim']['note']})."
    )


def outputs_line(summary: dict[str, Any]) -> str:
    """One line of what was compared, for the tables."""
    p = summary["phase_alpha"]
    return (
        f"Plant {summary['scenario']['model']} ({summary['scenario']['backend']}), weights w1 = "
        f"{summary['scenario']['weights']['w1_per_rad']:g}, w2 = "
        f"{summary['scenario']['weights']['w2_per_N2m2s']:g}; "
        f"phases switch at {p['phase_times_s'][0]:.2f} s and {p['phase_times_s'][1]:.2f} s (blend "
        f"{p['blend_s']:g} s); grid of {p['grid']['n']} alpha triples, then gradient descent; single alpha* = "
        f"{summary['single_alpha']['alpha_star_grid']:.3f}."
    )
