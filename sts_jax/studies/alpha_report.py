"""The files of an alpha study and the default job's side-by-side files (the realism study's own are in
:mod:`sts_jax.studies.realism`).

An alpha study's files include its tuned PID, LQR and Hybrid exported for an embedded loop and their rollouts
as time series (:func:`export_files`, :mod:`sts_jax.export`).

Each function returns ``{relative path: renderer}`` (:mod:`sts_jax.studies.contract`) from a complete summary
and the study's result; :func:`sts_jax.report.write.write_run` renders them into one staging folder and
swaps them in. Nothing here changes a summary.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from sts_jax.controllers.registry import CONTROLLER_NAMES
from sts_jax.conventions import JOINT_TYPES
from sts_jax.export import controller as export
from sts_jax.export import timeseries
from sts_jax.fileio import write_bytes
from sts_jax.loop import margins, outcomes
from sts_jax.report import figures, posture, video
from sts_jax.report import tables as report
from sts_jax.report.write import Renderer

if TYPE_CHECKING:  # the studies import this module: no import back at run time
    from sts_jax.studies.alpha import StudyResult

FILES = {
    "summary.json": "every number of the tables, the config, versions, machine, wall times",
    "metrics.csv": "every tracking metric per controller and joint (tuned controllers, default plant)",
    "controllers.csv": "RMSE_total, effort, J and divergence per controller",
    "paper_comparison.csv": "every number the paper reports beside ours, with the ratio",
    "paper_presets.csv": "the paper's Table 3 presets, as they are, on human_exo and exo",
    "tables.md": "all tables in Markdown",
    "fig3_reference.png": "reference trajectories with phase lines",
    "fig4_tracking.png": "tracking and error per joint for PID, LQR and Hybrid",
    "fig5_torques.png": "joint torques with the motor limits",
    "fig6_rmse_mae.png": "RMSE and MAE bars",
    "fig7_transient.png": "overshoot, rise and settling time bars",
    "posture_sequence.png": "stick figure of the model at 0, 25, 50, 75, 100 % of the motion",
    # posture_render.png: the same postures rendered by MuJoCo, where a GL backend (EGL) is available
    # rollouts.gif: PID, LQR and Hybrid side by side with the reference ghost, rendered by MuJoCo, where a GL
    # backend is available and STS_JAX_VIDEO is not 0 (summary.json's "video" says which, and why not)
    "cost_curve.png": "J(alpha) with grid and gradient-descent optima",
    "com_path.png": "centre-of-mass path of each controller over the feet, with seat-off",
    "alpha_vs_weight_ratio.png": "alpha*(w2/w1)",
    **{
        f"controllers/{n}{ext}": f"the tuned {n} for an embedded loop (sts_jax.controller/1: {what})"
        for n in CONTROLLER_NAMES
        for ext, what in ((".json", "gains, law, limits"), (".npz", "reference at the control rate"))
    },
    **{
        f"rollouts/{n}{ext}": f"the {n} rollout, one row per control sample ({what})"
        for n in CONTROLLER_NAMES
        for ext, what in ((".sto", "OpenSim storage, angles in deg"), (".csv", "tidy, units in the column names"))
    },
}


def _deg(x) -> np.ndarray:
    return np.rad2deg(np.asarray(x))


def _preset_rows(presets: Mapping[str, Any]) -> list[dict]:
    rows = []
    for plant_name, res in presets.items():
        for row in report.metrics_table(res["controllers"]):
            rows.append({"plant": plant_name, **row, "diverged": res["controllers"][row["controller"]]["diverged"]})
    return rows


def scenario_line(summary: Mapping[str, Any]) -> str:
    """One line naming what a study ran on: study, quick or full, plant, wearer, rates, loop stages."""
    sc = summary["scenario"]
    wearer = (
        f"wearer {sc['wearer_mass_kg']:g} kg, {sc['wearer_height_m']:g} m; "
        if sc.get("wearer_mass_kg") is not None
        else "no wearer; "
    )
    return (
        f"Study `{summary.get('study', '?')}` ({'--quick run' if summary.get('quick') else 'full run'}): "
        f"plant `{sc['model']}` ({wearer}plant {sc['plant_mass_kg']:.2f} kg), reference `{sc['reference']}`, "
        f"control {sc['control_hz']:g} Hz, physics {sc['physics_hz']:g} Hz, sensing {sc['sensing']['model']}, "
        f"actuation {sc['actuation']['model']}, delay {sc['delay_samples']} samples."
    )


def tables_markdown(summary: Mapping[str, Any]) -> str:
    """All result tables of one study as one Markdown document."""
    ctrl = summary["controllers"]
    a = summary["alpha"]
    w = summary["weights"]
    lines = [
        "# sts_jax results",
        "",
        scenario_line(summary),
        "",
        f"Weights: w1 = {w['w1_per_rad']:g} 1/rad, w2 = {w['w2_per_N2m2s']:g} 1/(N^2 m^2 s). "
        f"alpha* (grid) = {alpha_text(a['alpha_star_grid'], 3)}; alpha* (gradient descent, per start) = "
        + ", ".join(f"{x:.3f}" for x in a["alpha_star_gd"])
        + f"; paper: {a['paper_alpha']}.",
        "",
        "## Controllers (as tuned by this study)",
        "",
        report.markdown_table(report.summary_table(ctrl)),
        "",
        "## Sit-to-stand outcomes (sts_jax.loop.outcomes: seat-off = hip centre 10 mm above its seated height; CoM "
        "margin = signed distance inside the feet, heel to toe; power = sum of tau q' over the joints)",
        "",
        report.markdown_table(outcomes.table_rows(summary["outcomes"])) if "outcomes" in summary else "n/a",
        "",
        *([contact_markdown(summary)] if summary.get("contact") else []),  # the contact plant only
        ensemble_markdown(summary),
        margins_markdown(summary),
        "## Every metric per joint",
        "",
        report.markdown_table(report.metrics_table(ctrl)),
        "",
        "## Paper vs sts_jax",
        "",
        report.paper_comparison_markdown(report.paper_comparison(ctrl), sides=summary.get("sides")),
        "",
        sides_markdown(summary),
        "## The paper's presets (Table 3) as they are",
        "",
    ]
    for plant_name, res in summary["paper_presets"].items():
        lines += [
            f"### {plant_name}",
            "",
            report.markdown_table(report.summary_table(res["controllers"])),
            "",
            report.markdown_table(report.metrics_table(res["controllers"])),
            "",
        ]
    return "\n".join(lines) + "\n"


def contact_markdown(summary: Mapping[str, Any]) -> str:
    """The contact plant's outcomes and gradient checks (``summary["contact"]``); empty on the welded plant."""
    c = summary.get("contact")
    if not c:
        return ""
    rows = [
        {
            "controller": name,
            "stood": o["stood"],
            "fell": o["fell"],
            "fall at (s)": o["fall_s"],
            "seat-off (s)": o["seat_off_s"],
            "re-seated": o["reseated"],
            "min CoM margin (cm)": 100 * o["min_com_margin_m"],
            "seat + feet at t = 0 / W": o["support_over_weight"],
            "why": ", ".join(k for k in ("foot_lift", "com_outside", "body_on_floor", "pitch_out", "diverged") if o[k]),
        }
        for name, o in c["outcomes"].items()
    ]
    grads = [{"at": k, **{kk: v for kk, v in g.items()}} for k, g in c["gradient_check"].items()]
    return (
        f"## On the contact plant ({c['plant']})\n\nW = {c['weight_N']:.1f} N. Seat-off: {c['criteria']['seat_off']}. "
        f"Fall: {c['criteria']['fall']}.\n\n"
        + report.markdown_table(rows, float_fmt=".3g")
        + "\n\nThe alpha gradient against central differences (a gradient found unreliable is not used: the "
        "grid's alpha* stands):\n\n"
        + (report.markdown_table(grads, float_fmt=".4g") if grads else "no alpha inside (0, 1) to check")
        + "\n\n"
    )


def sides_markdown(summary: Mapping[str, Any]) -> str:
    """The per-side RMSE table of a study whose right and left sides differ (empty where they agree)."""
    sides = summary.get("sides")
    if not sides or not sides.get("differ"):
        return ""
    why = (
        "the reference is left/right asymmetric"
        if not sides["reference_symmetric"]
        else f"the sides' RMSE differ by up to {sides['max_rmse_diff_deg']:.3g} deg"
    )
    return (
        f"## RMSE per side (deg): the right and left sides differ ({why})\n\n"
        + report.markdown_table(report.side_rows(summary["controllers"]))
        + "\n"
    )


def _J(value: float | None) -> str:
    """A J statistic; +inf where a member who fell counts (CVaR and worst when any member falls)."""
    return "inf (falls)" if value == float("inf") else report.format_value(value, ".4g")


def _pct(value: float | None, digits: int = 0) -> str:
    return "n/a" if value is None else f"{value:.{digits}%}"


def ensemble_rows(ens: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per controller on the held-out test ensemble (deg, N m, fractions). Counts are of the scored
    members (an invalid member, whose controller parameters no law accepts, is neither a stand nor a fall and
    is counted apart); the per-side RMSE where the summary has it."""
    level = ens["cvar_level"]
    rows = []
    for name, r in ens["test_results"].items():
        scored = r["members"] - r.get("invalid", 0)
        row = {
            "controller": name,
            "stand rate": f"{_pct(r['stand_rate'])} ({scored - r['falls']}/{scored})"
            + (f", {r['invalid']} invalid" if r.get("invalid") else ""),
            "J median": _J(r["J"]["median"]),
            f"J CVaR {level:g}": _J(r["J"][f"cvar_{level:g}"]),
            "J worst": _J(r["J"]["worst"]),
            "RMSE median (deg)": report.format_value(r["rmse_total_deg"]["median"], ".3g"),
            f"RMSE CVaR {level:g} (deg)": report.format_value(r["rmse_total_deg"][f"cvar_{level:g}"], ".3g"),
        }
        if "rmse_side_deg" in r:
            side = r["rmse_side_deg"]
            row["RMSE median right / left (deg)"] = (
                f"{report.format_value(side['r']['median'], '.3g')} / {report.format_value(side['l']['median'], '.3g')}"
            )
        row["peak torque worst (N m)"] = report.format_value(r["peak_torque_Nm"]["worst"], ".4g")
        sat = r["saturated_fraction"]
        row["saturated (mean / worst)"] = f"{_pct(sat['mean'], 1)} / {_pct(sat['worst'], 1)}"
        rows.append(row)
    return rows


def ensemble_ranges(t: Mapping[str, Any]) -> str:
    """What an ensemble's members span (:func:`sts_jax.tuning.ensemble.describe`), in words."""
    return (
        f"body mass {t['body_mass_kg'][0]:.0f}-{t['body_mass_kg'][1]:.0f} kg, stature "
        f"{t['height_m'][0]:.2f}-{t['height_m'][1]:.2f} m, asymmetry {100 * t['asymmetry'][0]:+.0f} to "
        f"{100 * t['asymmetry'][1]:+.0f} %, actual effort {t['effort_fraction_actual'][0]:.2f}-"
        f"{t['effort_fraction_actual'][1]:.2f} (assumed {t['effort_fraction_assumed']:g}), delay "
        f"{t['delay_samples'][0]:g}-{t['delay_samples'][1]:g} samples, angle noise "
        f"{t['noise_std_deg'][0]:.3f}-{t['noise_std_deg'][1]:.3f} deg rms, motor lag "
        f"{1e3 * t['motor_lag_s'][0]:.1f}-{1e3 * t['motor_lag_s'][1]:.1f} ms."
    )


def ensemble_markdown(summary: Mapping[str, Any]) -> str:
    """The held-out ensemble section of an alpha study's tables (empty without one)."""
    ens = summary.get("ensemble")
    if not ens:
        return ""
    t, a = ens["test"], summary["alpha"]
    lines = [
        "## On the held-out test ensemble (beside the nominal numbers above)",
        "",
        f"{t['members']} members (seed {t['seed']}; the tuners saw only the training ensemble, seed "
        f"{ens['train']['seed']}): {ensemble_ranges(t)} Fall: {ens['fall_criterion']}.",
        "",
        f"alpha* nominal (grid) = {alpha_text(a['alpha_star_grid'], 3)}; alpha* on the training ensemble (CVaR "
        f"{ens['cvar_level']:g} of J + fall penalty, grid step {ens['alpha_grid']['alphas'][1]:g}) = "
        f"{ens['alpha_star_ensemble']:.3f}.",
        "",
        report.markdown_table(ensemble_rows(ens)),
        "",
    ]
    d = summary.get("discrete_lqr")
    if d:
        te = d["test_ensemble"]
        cvar_key = f"cvar_{ens['cvar_level']:g}"
        lines += [
            f"LQR from the DARE at {1e3 * d['dt_s']:g} ms (K differs from the CARE design by "
            f"{100 * d['K_rel_diff_vs_care']:.2f} %): nominal J = {report.format_value(d['nominal']['J'], '.4g')}"
            + (
                ""
                if te is None
                else f"; test ensemble stand rate {_pct(te['stand_rate'])}, J CVaR {_J(te['J'][cvar_key])}"
            )
            + ".",
            "",
        ]
    return "\n".join(lines) + "\n"


def _posture_frames(res: StudyResult) -> tuple[Any, np.ndarray, list[str]]:
    ref, plant = res.scenario.reference, res.scenario.plant
    n_motion = int(np.sum(ref.motion))
    idx = [int(round(f * (n_motion - 1))) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
    return plant.joints.qpos, np.asarray(ref.q)[idx] * plant.joints.sign, ["0 %", "25 %", "50 %", "75 %", "100 %"]


def posture_images(res: StudyResult) -> np.ndarray | None:
    """The reference postures at 0, 25, 50, 75, 100 % rendered by MuJoCo, or None where no GL backend is."""
    qpos_index, frames, _ = _posture_frames(res)
    return posture.render_posture_images(res.scenario.plant.mj_model, qpos_index, frames)


EXPORTED: dict[str, str] = {"PID": "pid", "LQR": "lqr", "Hybrid": "hybrid"}
"""The controllers an alpha study exports, with their kinds (:mod:`sts_jax.export.schema`)."""


def export_files(res: StudyResult, source: Mapping[str, Any] | None = None) -> dict[str, Renderer]:
    """``controllers/<name>.json`` + ``.npz`` and ``rollouts/<name>.sto`` + ``.csv`` of the tuned PID, LQR and
    Hybrid (:mod:`sts_jax.export`), from the study's own parameters and rollouts (no rollout is added)."""
    scn = res.scenario
    q11, q22, r = (np.asarray(w, dtype=float) for w in res.lqr_weights)
    design = export.design_info(scn.config.lqr.rule, res.lqr_scale * q11, res.lqr_scale * q22, r)
    out: dict[str, Renderer] = {}
    for name, kind in EXPORTED.items():
        ex = export.build(name, kind, res.controllers[name], scn, design=design, source=source)
        out.update(export.files(ex))
        out.update(timeseries.files(name, res.rollouts[name], scn))
    return out


def rollout_clips(res: StudyResult) -> tuple[list[video.Clip], video.Clip]:
    """The study's evaluated rollouts (PID, LQR, Hybrid at alpha*) as clips, and their reference (rad)."""
    clips = []
    for name, r in res.rollouts.items():
        t, q = np.asarray(r.t), np.asarray(r.q)
        fell = video.fell_at(t, q) if bool(np.asarray(r.diverged)) else None
        clips.append(video.Clip(name, t, q, "" if fell is None else f"fell at {fell:.2f} s"))
    first = next(iter(res.rollouts.values()))
    return clips, video.Clip("reference", np.asarray(first.t), np.asarray(first.q_ref))


def rollout_video(res: StudyResult) -> video.Video:
    """``rollouts.gif`` from the rollouts the study already computed (no extra rollout), or why it was skipped.

    The model is drawn as its MJCF is (the nominal wearer): a study whose wearer differs in stature or mass
    from the file's is shown with the file's segment lengths.
    """
    clips, ref = rollout_clips(res)
    plant = res.scenario.plant
    return video.rollout_video(plant.mj_model, plant.joints, clips, ref)


def video_summary(v: video.Video) -> dict[str, Any]:
    """What ``summary.json`` records about ``rollouts.gif``: the file or why there is none, and its frames."""
    return {
        "file": None if v.data is None else VIDEO_FILE,
        "skipped": v.skipped,
        "tiles": list(v.tiles),
        "ghost": "the reference posture (q_ref), translucent green, in every tile",
        "camera": video.CAMERA,
        "frames": v.frames,
        "fps": v.fps,
        "tile_px": [video.TILE_WIDTH, video.TILE_HEIGHT],
        "bytes": 0 if v.data is None else len(v.data),
    }


VIDEO_FILE = "rollouts.gif"
"""The alpha study's video (:func:`rollout_video`)."""


def files(
    summary: Mapping[str, Any], res: StudyResult, images: np.ndarray | None, vid: video.Video | None = None
) -> dict[str, Renderer]:
    """Every file of one alpha study but ``summary.json`` (see :data:`FILES`); ``rollouts.gif`` where ``vid``
    holds one."""
    rollouts, scn = res.rollouts, res.scenario
    ref = scn.reference
    names = list(rollouts)
    t = np.asarray(rollouts[names[0]].t)
    q_ref = _deg(rollouts[names[0]].q_ref)
    phase, t_end = tuple(ref.phase_times), float(ref.t_motion_end)
    limits = np.asarray(scn.plant_params.torque_limit)  # the run's limits, not the MJCF's
    ctrl = summary["controllers"]
    qpos_index, frames, labels = _posture_frames(res)
    out: dict[str, Renderer] = {
        "metrics.csv": lambda p: report.write_csv(p, report.metrics_table(ctrl)),
        "controllers.csv": lambda p: report.write_csv(p, report.summary_table(ctrl)),
        "paper_comparison.csv": lambda p: report.write_csv(p, report.paper_comparison(ctrl)),
        "paper_presets.csv": lambda p: report.write_csv(p, _preset_rows(summary["paper_presets"])),
        "tables.md": lambda p: report.write_text(p, tables_markdown(summary)),
        "fig3_reference.png": lambda p: figures.plot_reference(ref, path=p),
        "fig4_tracking.png": lambda p: figures.plot_tracking(
            t, q_ref, {n: _deg(r.q) for n, r in rollouts.items()}, phase, t_end, path=p
        ),
        "fig5_torques.png": lambda p: figures.plot_torques(
            t,
            {n: np.asarray(r.tau) for n, r in rollouts.items()},
            path=p,
            torque_limits=limits,
            t_motion_end=t_end,
            phase_times=phase,
        ),
        "fig6_rmse_mae.png": lambda p: figures.plot_metric_bars(ctrl, ["rmse_deg", "mae_deg"], path=p, paper=True),
        "fig7_transient.png": lambda p: figures.plot_metric_bars(
            ctrl, ["overshoot_pct", "rise_time_s", "settling_time_s"], path=p, paper=True
        ),
        "posture_sequence.png": lambda p: posture.plot_posture_sequence(
            scn.plant.mj_model, qpos_index, frames, labels, path=p
        ),
        "cost_curve.png": lambda p: figures.plot_cost_curve(
            res.alphas, res.J_grid, res.alpha_grid, [(g.alpha, g.J) for g in res.gd_paths], path=p
        ),
        "alpha_vs_weight_ratio.png": lambda p: figures.plot_alpha_vs_weight_ratio(
            res.ratios, res.alpha_vs_ratio, path=p
        ),
        "com_path.png": lambda p: figures.plot_com_paths(summary["outcomes"], path=p),
    }
    if images is not None:
        out["posture_render.png"] = lambda p: posture.plot_posture_images(images, labels, path=p)
    if res.contact is not None:
        part = res.contact
        out["contact.png"] = lambda p: figures.plot_contact(part.series, part.outcomes, part.weight_N, path=p)
    out.update(export_files(res, {"config_file": summary.get("config_file")}))
    if vid is not None and vid.data is not None:
        data = vid.data
        out[VIDEO_FILE] = lambda p: write_bytes(p, data)
    return out


COMBINED_FILES = {
    "summary.json": "the headline of each study (alpha*, weights, weight band, the three controllers), versions",
    "tables.md": "the studies side by side, then each study's tables",
    "cost_curve.png": "J(alpha) of every study (each divided by its minimum), grid and gradient-descent optima",
    "alpha_vs_weight_ratio.png": "alpha*(w2/w1) of every study with the 0.60-0.70 band",
}
"""Top-level files of the default job (each study's own files are in its sub-folder)."""


def headline(summary: Mapping[str, Any]) -> dict[str, Any]:
    """A study's headline numbers (what the default job's top-level summary and table show)."""
    a = summary["alpha"]
    ctrl = summary["controllers"]
    return {
        "study": summary["study"],
        "scenario": summary["scenario"],
        "weights": summary["weights"],
        "alpha_star_grid": a["alpha_star_grid"],
        "alpha_star_gd": a["alpha_star_gd"],
        "grid_gd_agree_within_0.02": a["grid_gd_agree_within_0.02"],
        "weight_sweep": {k: v for k, v in a["weight_sweep"].items() if k not in ("w2_over_w1", "alpha_star")},
        "controllers": {
            n: {
                "rmse_deg": {jt: report.joint_type_value(c, "rmse_deg", jt) for jt in JOINT_TYPES},
                "rmse_total_deg": c["rmse_total_deg"],
                "effort_N2m2s": c["effort_N2m2s"],
                "J": c["J"],
                "diverged": c["diverged"],
            }
            for n, c in ctrl.items()
        },
        **({"ensemble": ensemble_headline(summary["ensemble"])} if summary.get("ensemble") else {}),
        **(
            {
                "margins": {
                    n: {k: r[k] for k in ("spectral_radius", "delay_margin_samples", "gain_margin")}
                    for n, r in summary["margins"][MARGIN_POSE].items()
                }
            }
            if summary.get("margins")
            else {}
        ),
    }


MARGIN_POSE = "standing (operating pose)"
"""The pose whose margins the headlines carry."""


def margins_markdown(summary: Mapping[str, Any]) -> str:
    """The margins table of an alpha study (empty without margins)."""
    m = summary.get("margins")
    if not m:
        return ""
    lines = [
        "## Stability margins of the sampled loop",
        "",
        m["note"] + ".",
        "",
        "| pose | controller | spectral radius | delay margin (samples) | gain margin (low / high) |",
        "|---|---|---|---|---|",
    ]
    for pose, per in m.items():
        if pose == "note":
            continue
        for name, r in per.items():
            d = r["delay_margin_samples"]
            dm = "unstable" if d < 0 else (f">= {d}" if d >= margins.D_MAX else str(d))
            at_cap = r["gain_margin"] >= margins.K_MAX * (1 - 1e-6)
            high = f">= {r['gain_margin']:.3g}" if at_cap else f"{r['gain_margin']:.3g}"
            gm = "unstable" if r["gain_margin"] != r["gain_margin"] else f"{r['gain_margin_low']:.3g} / {high}"
            lines.append(f"| {pose} | {name} | {r['spectral_radius']:.6f} | {dm} | {gm} |")
    return "\n".join(lines) + "\n\n"


def ensemble_headline(ens: Mapping[str, Any]) -> dict[str, Any]:
    """alpha* on the training ensemble and, per controller, stand rate and CVaR J on the test ensemble."""
    level = ens["cvar_level"]
    return {
        "alpha_star_ensemble": ens["alpha_star_ensemble"],
        "members": ens["test"]["members"],
        "cvar_level": level,
        "controllers": {
            n: {"stand_rate": r["stand_rate"], "J_cvar": r["J"][f"cvar_{level:g}"], "J_median": r["J"]["median"]}
            for n, r in ens["test_results"].items()
        },
    }


def combined_markdown(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """The studies side by side: alpha*, weights and band, then RMSE per joint type of each controller."""
    lines = ["# sts_jax results: the studies side by side", ""]
    lines += [f"- {scenario_line(s)}" for s in summaries.values()]
    lines += [
        "",
        "| study | w1 (1/rad) | w2 (1/(N^2 m^2 s)) | alpha* grid | alpha* GD (per start) | "
        "w2/w1 band with alpha* in 0.60-0.70 | reaches 0.65 |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, s in summaries.items():
        a, w = s["alpha"], s["weights"]
        band = a["weight_sweep"].get("band_0.60_0.70")
        lines.append(
            f"| {name} | {w['w1_per_rad']:g} | {w['w2_per_N2m2s']:g} | {alpha_text(a['alpha_star_grid'], 2)} | "
            + ", ".join(f"{x:.3f}" for x in a["alpha_star_gd"])
            + f" | {'none' if band is None else f'{band[0]:.3g} to {band[1]:.3g}'} | "
            f"{'yes' if a['weight_sweep'].get('reaches_0.65') else 'no'} |"
        )
    ens = {n: s["ensemble"] for n, s in summaries.items() if s.get("ensemble")}
    if ens:
        lines += [
            "",
            "On each study's held-out test ensemble (stand rate; CVaR of J):",
            "",
            "| study | alpha* nominal | alpha* ensemble | "
            + " | ".join(next(iter(ens.values()))["test_results"])
            + " |",
            "|---|---|---|" + "---|" * len(next(iter(ens.values()))["test_results"]),
        ]
        for name, e in ens.items():
            level = e["cvar_level"]
            cells = [
                f"{_pct(r['stand_rate'])}; {report.format_value(r['J'][f'cvar_{level:g}'], '.4g')}"
                for r in e["test_results"].values()
            ]
            lines.append(
                f"| {name} | {alpha_text(summaries[name]['alpha']['alpha_star_grid'], 2)} | "
                f"{e['alpha_star_ensemble']:.2f} | " + " | ".join(cells) + " |"
            )
    lines += [
        "",
        "RMSE per joint type (deg, sides averaged) beside the paper's (Table 4):",
        "",
        "| controller | joint | Kumbhar et al. 2026 | " + " | ".join(summaries) + " |",
        "|---|---|---|" + "---|" * len(summaries),
    ]
    for ctrl in CONTROLLER_NAMES:
        for jt in JOINT_TYPES:
            paper_v = report.PAPER_RESULTS["rmse_deg"].get(ctrl, {}).get(jt)
            ours = [
                report.format_value(report.joint_type_value(s["controllers"][ctrl], "rmse_deg", jt), ".2f")
                for s in summaries.values()
            ]
            lines.append(f"| {ctrl} | {jt} | {report.format_value(paper_v, '.2f')} | " + " | ".join(ours) + " |")
    lines += [""]
    for name, s in summaries.items():
        if s.get("sides", {}).get("differ"):
            per_side = "; ".join(
                f"{ctrl} right "
                + " / ".join(report.format_value(v, ".2f") for v in s["controllers"][ctrl]["rmse_side_deg"]["r"])
                + ", left "
                + " / ".join(report.format_value(v, ".2f") for v in s["controllers"][ctrl]["rmse_side_deg"]["l"])
                for ctrl in CONTROLLER_NAMES
            )
            lines += [f"The `{name}` study's sides differ: RMSE hip / knee / ankle (deg) {per_side}.", ""]
    for name in summaries:
        lines += [f"See [`{name}/tables.md`]({name}/tables.md) for every table of the `{name}` study.", ""]
    return "\n".join(lines) + "\n"


def combined_files(
    summaries: Mapping[str, Mapping[str, Any]], results: Mapping[str, StudyResult]
) -> dict[str, Renderer]:
    """The default job's top-level files (see :data:`COMBINED_FILES`) but ``summary.json``."""
    return {
        "tables.md": lambda p: report.write_text(p, combined_markdown(summaries)),
        "cost_curve.png": lambda p: figures.plot_cost_curves(
            {n: (r.alphas, r.J_grid, r.alpha_grid, r.alpha_gd) for n, r in results.items()}, path=p
        ),
        "alpha_vs_weight_ratio.png": lambda p: figures.plot_alpha_vs_weight_ratios(
            {n: (r.ratios, r.alpha_vs_ratio) for n, r in results.items()}, path=p
        ),
    }


def alpha_text(value: float | None, digits: int) -> str:
    """alpha* for a table or a line: ``none (every rollout fell)`` where no alpha kept the wearer up."""
    return "none (every rollout fell)" if value is None else f"{value:.{digits}f}"
