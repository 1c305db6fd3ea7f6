"""The time-varying LQR study's report: the names of its controllers, its summary, ``tables.md``, CSVs, figures
and the exports of its TVLQR designs, from what :func:`sts_jax.studies.tvlqr.compute` computed
(:class:`~sts_jax.studies.tvlqr.Computed`). The study imports this module; nothing here runs a rollout.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from sts_jax.config.loader import Config
from sts_jax.controllers import pid_lqr as controllers
from sts_jax.controllers import tvlqr
from sts_jax.conventions import JOINT_TYPES, joint_index
from sts_jax.export import controller as export
from sts_jax.loop.rollout import Rollout
from sts_jax.report import figures
from sts_jax.report import tables as report
from sts_jax.report.clock import Clock
from sts_jax.report.write import Renderer
from sts_jax.scenario import Scenario
from sts_jax.studies import common
from sts_jax.studies.contract import Output
from sts_jax.studies.contract import output as study_output

if TYPE_CHECKING:  # the study imports this module: no import back at run time
    from sts_jax.studies.tvlqr import Computed

NAMES = ("LQR", "TVLQR", "Hybrid", "TVLQR-Hybrid")
ABLATION = "LQR+u_ff"
"""The fixed LQR gain K with TVLQR's feed-forward u_ff(t): separates what the feed-forward buys from what the
time-varying gain buys."""
DISCRETE = "TVLQR (discrete)"
"""The discrete-time TVLQR (:func:`sts_jax.controllers.discrete.design_dtvlqr_from`): the same linearisation
along the reference, each control interval held by a zero-order hold and a backward Riccati recursion from the
DARE, instead of the continuous Riccati ODE sampled; the same law and feed-forward."""
WEIGHT_TUNED = ("TVLQR (Q searched on J)", "TVLQR (Q searched on the training ensemble)")
"""TVLQR with its Q multiplied by the ``tvlqr.weight_scales`` value chosen on the nominal J, and by the one
chosen on the training ensemble's risk (:func:`weight_search`; ideal loop only)."""
INTEGRAL = ("LQR+u_ff+I", "TVLQR+I")
"""The feed-forward laws with integral action (:mod:`sts_jax.controllers.integral`): the LQI at the standing pose
with u_ff(t), and the time-varying LQI along the reference; the same Q, R, plus ``tvlqr.integral_weight``."""
COLORS = {n: figures.LAW_COLORS[n] for n in NAMES}
STYLES = {"LQR": "-", "TVLQR": "-", "Hybrid": "--", "TVLQR-Hybrid": "--"}  # a Hybrid at alpha* = 1 overlays its LQR
ENSEMBLE_ORDER = ("LQR", ABLATION, "TVLQR", DISCRETE, *WEIGHT_TUNED, *INTEGRAL, "Hybrid", "TVLQR-Hybrid")
"""The order of each rule's controllers in the ensemble tables (fixed gain, its feed-forward ablation, TVLQR
and its discrete-time design, the two with integral action, then the two Hybrids)."""
"""The order of the controllers in the ensemble tables and headline."""


def controller_row(name: str, alpha: float | None, s: dict[str, Any]) -> dict[str, Any]:
    """One table row from :func:`~sts_jax.studies.alpha_summary.controller_summary`
    (per joint type: mean of both sides)."""
    row: dict[str, Any] = {"controller": name, "alpha": alpha}
    for jt in JOINT_TYPES:
        row[f"RMSE {jt} (deg)"] = report.joint_type_value(s, "rmse_deg", jt)
    row["RMSE_total (deg)"] = s["rmse_total_deg"]
    row["effort (N^2 m^2 s)"] = s["effort_N2m2s"]
    row["J"] = s["J"]
    row["peak torque (N m)"] = max(j["peak_torque_Nm"] for j in s["joints"].values())
    row["diverged"] = s["diverged"]
    return row


def plot(
    rule: str,
    rollouts: dict[str, Rollout],
    design: tvlqr.TVLQRDesign,
    lqr: controllers.LQRParams,
    t_motion_end: float,
    side: str = "r",
) -> Figure:
    """Top: tracking error q_ref - q (deg, symmetric-log axis) per joint of one side for the four controllers;
    middle: TVLQR's position-gain diagonal K_jj(t) against the fixed LQR's; bottom: u_ff(t) against u_op."""
    fig = Figure(figsize=(13, 9.5), layout="constrained")
    axes = fig.subplots(3, len(JOINT_TYPES), sharex=True)
    t = np.asarray(design.t)
    K, u_ff = np.asarray(design.params.K), np.asarray(design.params.u_ff)
    for k, jt in enumerate(JOINT_TYPES):
        j = joint_index(jt, side)
        ax_e, ax_k, ax_u = axes[:, k]
        for name, r in rollouts.items():
            e = np.rad2deg(np.asarray(r.q_ref)[:, j] - np.asarray(r.q)[:, j])
            ax_e.plot(
                np.asarray(r.t), e, STYLES[name], color=COLORS[name], lw=1.6 if STYLES[name] == "-" else 1.1, label=name
            )
        ax_e.set_yscale("symlog", linthresh=1e-2)
        ax_e.set_title(f"{jt} ({side}): error q_ref - q")
        ax_k.plot(t, K[:, j, j], color=COLORS["TVLQR"], lw=1.3, label="TVLQR K(t)")
        ax_k.axhline(float(np.asarray(lqr.K)[j, j]), color=COLORS["LQR"], ls="--", lw=1.2, label="fixed LQR K")
        ax_k.set_title(f"{jt}: position gain K_jj")
        ax_u.plot(t, u_ff[:, j], color=COLORS["TVLQR"], lw=1.3, label="u_ff(t) (inverse dynamics)")
        ax_u.axhline(float(np.asarray(lqr.u_op)[j]), color=COLORS["LQR"], ls="--", lw=1.2, label="u_op (standing)")
        ax_u.set_title(f"{jt}: feed-forward torque")
        ax_u.set_xlabel("time (s)")
        for ax in (ax_e, ax_k, ax_u):
            ax.axvline(t_motion_end, color="0.3", ls="-.", lw=0.9)
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("error (deg, symlog)")
    axes[1, 0].set_ylabel("N m/rad")
    axes[2, 0].set_ylabel("N m")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    axes[2, 0].legend(fontsize=8)
    fig.suptitle(f"TVLQR vs fixed LQR, Q/R rule '{rule}' (dash-dot: end of motion; hold after)")
    return fig


def plot_alpha(curves: dict[str, tuple[np.ndarray, np.ndarray]]) -> Figure:
    """J(alpha) of both Hybrids for every rule (log axis; missing points: the wearer fell)."""
    fig = Figure(figsize=(7, 4.2), layout="constrained")
    ax = fig.subplots()
    for i, (label, (alphas, J)) in enumerate(curves.items()):
        ok = np.isfinite(J)
        ax.plot(alphas[ok], J[ok], "o-" if "TVLQR" in label else "s--", ms=3, color=f"C{i}", label=label)
    ax.set_yscale("log")
    ax.set_xlabel("alpha (0 = PID part alone, 1 = (TV)LQR alone)")
    ax.set_ylabel("J")
    ax.set_title("J(alpha) of the Hybrid and the TVLQR-Hybrid (gaps: the wearer falls)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def ensemble_headline(ens: dict[str, Any], rules: list[str]) -> list[str]:
    """Per loop and rule: each controller's stand rate and penalised CVaR on the held-out test ensemble."""
    key = common.penalized_key(ens["cvar_level"])
    parts = {"": ens, **({", realistic loop": ens["realistic_loop"]} if "realistic_loop" in ens else {})}
    out = []
    for loop, part in parts.items():
        r = part["test_results"]
        out += [
            f"[{rule} Q,R{loop}] held-out test ensemble (N = {part['test']['members']}): stand rate, penalised "
            f"CVaR_{ens['cvar_level']:g}: "
            + "; ".join(
                f"{n} {100 * r[f'{n} ({rule} Q,R)']['stand_rate']:.0f}%, {r[f'{n} ({rule} Q,R)'][key]:.4g}"
                for n in ENSEMBLE_ORDER
                if f"{n} ({rule} Q,R)" in r  # the weight search's answers: ideal loop only
            )
            for rule in rules
        ]
    return out


MARGINS_NOTE = (
    "standing operating pose only; TVLQR and TVLQR-Hybrid: K(t) and u_ff(t) at the end of the motion "
    "(standing, where the linearisation is taken) frozen as a fixed LQR, a frozen-time view, not a "
    'proof of stability of the time-varying loop (with final_cost = "care" the Riccati ODE starts '
    "from the fixed LQR's CARE solution, so K there is close to the fixed LQR's K); no seated margins "
    "(K(t) there belongs to the seated pose of the reference, not to one fixed law); "
    f"{ABLATION} is left out: its feedback is the fixed LQR's K (the feed-forward does not enter the "
    "margins), so its margins are the LQR's; the integral-action laws (LQI) are left out: the margins "
    "module knows the PID's integrator, not the LQI's matrix one (their augmented closed loop is Hurwitz by "
    "design, a test checks it)"
)


def export_files(scn: Scenario, results: dict[str, dict[str, Any]], cfg: Config) -> dict[str, Renderer]:
    """``controllers/TVLQR_<rule>.json`` + ``.npz`` (:mod:`sts_jax.export`): each rule's TVLQR of the ideal
    loop, as designed for the nominal wearer and rolled out here (the TVLQR-Hybrid law at alpha = 1)."""
    tv = cfg.tvlqr
    out: dict[str, Renderer] = {}
    for rule, res in results.items():
        q11, q22, r = res["weights"]
        design = export.design_info(
            rule, q11, q22, r, method=export.TVLQR_METHOD, final_cost=tv.final_cost, rtol=tv.rtol, atol=tv.atol
        )
        name = f"TVLQR ({rule} Q,R)"
        ex = export.build(name, "tvlqr", res["params"]["TVLQR"], scn, stem=f"TVLQR_{rule}", design=design)
        out.update(export.files(ex))
    return out


def output(c: Computed, cfg: Config, config_path: Path, quick: bool, clock: Clock) -> Output:
    """The study's summary (its wall and compile times from ``clock``), ``tables.md``, CSVs, figures and
    controller exports, from what :func:`sts_jax.studies.tvlqr.compute` computed."""
    scn, scn_r, results, realistic = c.scn, c.scn_realistic, c.results, c.realistic
    searches, ablation, mism, ens, margins = c.searches, c.ablation, c.mismatch, c.ensemble, c.margins
    out = common.header(cfg, config_path, quick)
    rows, studies, figs = [], {}, {}
    for rule, res in results.items():
        for n in NAMES:
            rows.append({"rule": rule, **controller_row(n, res["alpha_of"][n], res["summaries"][n])})
        d = res["design"]
        studies[rule] = {
            "lqr_weights": {"Q11": res["weights"][0], "Q22": res["weights"][1], "R": res["weights"][2]},
            "alpha_grid": {
                "alphas": res["alphas"],
                "J_Hybrid": res["J_grid"]["Hybrid"],
                "J_TVLQR_Hybrid": res["J_grid"]["TVLQR-Hybrid"],
            },
            "alpha_star": res["alpha_star"],
            "design": res["timing"],
            "K_position_diag_Nm_per_rad": {
                "fixed_LQR": np.diag(np.asarray(res["lqr"].K)[:, :6]),
                "TVLQR_start": np.diag(np.asarray(d.params.K[0])[:, :6]),
                "TVLQR_end": np.diag(np.asarray(d.params.K[-1])[:, :6]),
            },
            "u_op_Nm": res["lqr"].u_op,
            "weight_search": searches[rule],
            "u_ff_peak_abs_Nm": np.abs(np.asarray(d.params.u_ff)).max(0),
            "controllers": res["summaries"],
        }
        figs[f"tvlqr_{rule}.png"] = plot(rule, res["rollouts"], d, res["lqr"], scn.t_motion_end)
    figs["alpha_curves.png"] = plot_alpha(
        {
            f"{n} ({rule})": (res["alphas"], res["J_grid"][n])
            for rule, res in results.items()
            for n in ("Hybrid", "TVLQR-Hybrid")
        }
    )
    rows_r = [
        {"rule": rule, **controller_row(n, res["alpha_of"][n], res["summaries"][n])}
        for rule, res in realistic.items()
        for n in NAMES
    ]
    out["realistic_loop"] = {
        "config": cfg.experiment.realistic_loop or None,
        "studies": {
            rule: {"alpha_star": res["alpha_star"], "controllers": res["summaries"]} for rule, res in realistic.items()
        },
    }
    out.update(
        {
            "studies": studies,
            "feedforward_only_ablation": ablation,
            "model_mismatch": mism,
            "ensemble": ens,
            "margins": margins,
            "wall_time_s": clock.wall_times(),
            "stage_times_s": clock.stage_times(),
        }
    )

    def rmse(s: dict[str, Any], name: str) -> str:
        return f"{s[name]['rmse_total_deg']:.4g} deg" + (" (falls)" if s[name]["diverged"] else "")

    headline, failures = [], []
    for rule, res in results.items():
        s = res["summaries"]
        lq, tv_ = s["LQR"]["rmse_total_deg"], s["TVLQR"]["rmse_total_deg"]
        headline.append(
            f"[{rule} Q,R] RMSE_total: TVLQR {rmse(s, 'TVLQR')} vs fixed LQR {rmse(s, 'LQR')} "
            f"({100 * (tv_ - lq) / lq:+.1f} %); Hybrid {rmse(s, 'Hybrid')} (alpha* "
            f"{res['alpha_star']['Hybrid']:.2f}), TVLQR-Hybrid {rmse(s, 'TVLQR-Hybrid')} (alpha* "
            f"{res['alpha_star']['TVLQR-Hybrid']:.2f})"
        )
        tm = res["timing"]
        headline.append(
            f"[{rule} Q,R] design of {tm['samples']} samples: {tm['design_warm_s']:.3f} s warm "
            f"(linearisation {tm['linearisation_warm_s']:.3f} s, Riccati ODE {tm['riccati_warm_s']:.3f} s, "
            f"{tm['ode_steps']} steps), {tm['design_first_call_s']:.1f} s first call"
        )
        ws = searches[rule]
        headline.append(
            f"[{rule} Q,R] TVLQR's Q x s searched over {list(ws['q_scales'])}: s = {ws['q_scale_nominal_tuned']:g} "
            f"on the nominal J, s = {ws['q_scale_ensemble_tuned']:g} on the training ensemble's risk"
        )
        failures += [f"[{rule}] {n} diverged on the nominal wearer" for n in NAMES if s[n]["diverged"]]
        if not tm["K_finite"]:
            failures.append(f"[{rule}] the TVLQR design is not finite")
        if tm["K_rel_dev_vs_tol_over_100"] > 1e-4:
            failures.append(
                f"[{rule}] K(t) moves by {tm['K_rel_dev_vs_tol_over_100']:.2g} (relative) when the "
                "Riccati tolerances are divided by 100: loosely converged"
            )
    for row in ablation:

        def cell(n: str, r: dict[str, Any] = row) -> str:
            return f"{r[f'{n} RMSE_total (deg)']:.4g} deg" + (" (falls)" if r[f"{n} falls"] else "")

        headline.append(
            f"[{row['rule']} Q,R] fixed K with u_ff(t): RMSE_total {cell(ABLATION)} (LQR {cell('LQR')}, "
            f"TVLQR {cell('TVLQR')}, {DISCRETE} {cell(DISCRETE)}); with integral action: "
            f"{INTEGRAL[0]} {cell(INTEGRAL[0])}, "
            f"{INTEGRAL[1]} {cell(INTEGRAL[1])}"
        )
    for rule, res in realistic.items():
        s = res["summaries"]
        headline.append(
            f"[{rule} Q,R, realistic loop] RMSE_total: TVLQR {rmse(s, 'TVLQR')} vs fixed LQR "
            f"{rmse(s, 'LQR')}; Hybrid {rmse(s, 'Hybrid')} (alpha* {res['alpha_star']['Hybrid']:.2f}), "
            f"TVLQR-Hybrid {rmse(s, 'TVLQR-Hybrid')} (alpha* {res['alpha_star']['TVLQR-Hybrid']:.2f})"
        )
    headline += ensemble_headline(ens, list(results))
    out["headline"], out["failures"] = headline, failures
    sc = out["scenario"]
    md = [
        f"# Time-varying LQR along the reference{' (quick run)' if quick else ''}",
        "",
        f"Plant {sc['model']} ({sc['backend']} backend), wearer {sc['wearer_mass_kg']:g} kg / "
        f"{sc['wearer_height_m']:g} m, control {cfg.loop.control_hz:g} Hz x {cfg.loop.physics_substeps} "
        f"physics substeps, J weights w1 = {sc['weights']['w1_per_rad']:g}, w2 = {sc['weights']['w2_per_N2m2s']:g}; "
        f"Hybrid PID part `{cfg.hybrid.pid_part}`; alpha grid step {cfg.tvlqr.alpha_step:g}. RMSE per joint "
        "type: mean of both sides over the motion window; effort and peak torque over motion + hold.",
        "",
        "## Controllers",
        "",
        report.markdown_table(rows, float_fmt=".4g"),
        "",
        "## Design (linearisation at every control sample + Riccati ODE)",
        "",
        report.markdown_table([{"rule": r, **res["timing"]} for r, res in results.items()], float_fmt=".4g"),
        "",
        f"## Feed-forward or time-varying gain? ({ABLATION}: the fixed K with TVLQR's u_ff(t); {INTEGRAL[0]} and "
        f"{INTEGRAL[1]}: with integral action, Q on int (q - q_ref) dt = {cfg.tvlqr.integral_weight:g} 1/s^2 x Q's "
        "angle block; nominal wearer)",
        "",
        report.markdown_table(ablation, float_fmt=".4g"),
        "",
        f"## Model mismatch: the designs for {sc['wearer_mass_kg']:g} kg run on other wearers",
        "",
        report.markdown_table(mism, float_fmt=".4g"),
        "",
    ]
    if realistic:
        assert scn_r is not None
        lc = scn_r.config
        md += [
            f"## Realistic loop ({Path(cfg.experiment.realistic_loop).name}: {lc.loop.physics_substeps} physics "
            f"substeps, {lc.loop.delay_samples}-sample delay, sensing {lc.sensing.model}, actuation "
            f"{lc.actuation.model}; designs redone, alpha re-tuned by the same grid)",
            "",
            report.markdown_table(rows_r, float_fmt=".4g"),
            "",
        ]
    md += [
        common.ensemble_markdown(ens, "## On the held-out test ensemble (ideal loop)"),
        f"{ens['note'][0].upper()}{ens['note'][1:]}.",
        "",
    ]
    if realistic:
        part = ens["realistic_loop"]
        md += [
            "## On the held-out test ensemble (realistic loop)",
            "",
            f"{part['note'][0].upper()}{part['note'][1:]}.",
            "",
            common.ensemble_table(part, ens["cvar_level"]),
        ]
    md += [common.margins_markdown(margins)]
    csvs = {
        "controllers.csv": [{"loop": "ideal", **r} for r in rows] + [{"loop": "realistic", **r} for r in rows_r],
        "model_mismatch.csv": mism,
    }
    result = study_output(out, "\n".join(md) + "\n", figs, csvs)
    result.files.update(export_files(scn, results, cfg))
    return result
