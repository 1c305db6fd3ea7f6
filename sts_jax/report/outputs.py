"""Write the main job's ``results/``: summary.json, CSV and Markdown tables, and the figures.

Everything is first written into a staging folder beside ``results/`` and then moved in file by file
(each move an atomic rename), so a run interrupted before the end leaves the previous results intact.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sts_jax.controllers.registry import CONTROLLER_NAMES
from sts_jax.conventions import JOINT_TYPES
from sts_jax.loop import outcomes
from sts_jax.report import figures, posture
from sts_jax.report import tables as report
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
    "cost_curve.png": "J(alpha) with grid and gradient-descent optima",
    "com_path.png": "centre-of-mass path of each controller over the feet, with seat-off",
    "alpha_vs_weight_ratio.png": "alpha*(w2/w1)",
}


def _deg(x) -> np.ndarray:
    return np.rad2deg(np.asarray(x))


def _preset_rows(presets: Mapping[str, Any]) -> list[dict]:
    rows = []
    for plant_name, res in presets.items():
        for row in report.metrics_table(res["controllers"]):
            rows.append({"plant": plant_name, **row,
                         "diverged": res["controllers"][row["controller"]]["diverged"]})
    return rows


def scenario_line(summary: Mapping[str, Any]) -> str:
    """One line naming what a study ran on: study, quick or full, plant, wearer, rates, loop stages."""
    sc = summary["scenario"]
    wearer = (f"wearer {sc['wearer_mass_kg']:g} kg, {sc['wearer_height_m']:g} m; "
              if sc.get("wearer_mass_kg") is not None else "no wearer; ")
    return (f"Study `{summary.get('study', '?')}` ({'--quick run' if summary.get('quick') else 'full run'}): "
            f"plant `{sc['model']}` ({wearer}plant {sc['plant_mass_kg']:.2f} kg), reference `{sc['reference']}`, "
            f"control {sc['control_hz']:g} Hz, physics {sc['physics_hz']:g} Hz, sensing {sc['sensing']['model']}, "
            f"actuation {sc['actuation']['model']}, delay {sc['delay_samples']} samples.")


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
        f"alpha* (grid) = {a['alpha_star_grid']:.3f}; alpha* (gradient descent, per start) = "
        + ", ".join(f"{x:.3f}" for x in a["alpha_star_gd"]) + f"; paper: {a['paper_alpha']}.",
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
        "## Every metric per joint",
        "",
        report.markdown_table(report.metrics_table(ctrl)),
        "",
        "## Paper vs sts_jax",
        "",
        report.paper_comparison_markdown(report.paper_comparison(ctrl)),
        "",
        "## The paper's presets (Table 3) as they are",
        "",
    ]
    for plant_name, res in summary["paper_presets"].items():
        lines += [f"### {plant_name}", "", report.markdown_table(report.summary_table(res["controllers"])), "",
                  report.markdown_table(report.metrics_table(res["controllers"])), ""]
    return "\n".join(lines) + "\n"


def _figures(stage: Path, summary: dict[str, Any], res: StudyResult) -> None:
    rollouts, scn = res.rollouts, res.scenario
    ref = scn.reference
    names = list(rollouts)
    t = np.asarray(rollouts[names[0]].t)
    q_ref = _deg(rollouts[names[0]].q_ref)
    phase, t_end = tuple(ref.phase_times), float(ref.t_motion_end)
    figures.plot_reference(ref, path=stage / "fig3_reference.png")
    figures.plot_tracking(t, q_ref, {n: _deg(r.q) for n, r in rollouts.items()}, phase, t_end,
                          path=stage / "fig4_tracking.png")
    limits = np.asarray(scn.plant_params.torque_limit)  # the run's limits, not the MJCF's
    figures.plot_torques(t, {n: np.asarray(r.tau) for n, r in rollouts.items()}, path=stage / "fig5_torques.png",
                         torque_limits=limits, t_motion_end=t_end, phase_times=phase)
    ctrl = summary["controllers"]
    figures.plot_metric_bars(ctrl, ["rmse_deg", "mae_deg"], path=stage / "fig6_rmse_mae.png", paper=True)
    figures.plot_metric_bars(ctrl, ["overshoot_pct", "rise_time_s", "settling_time_s"],
                             path=stage / "fig7_transient.png", paper=True)
    n_motion = int(np.sum(ref.motion))
    idx = [int(round(f * (n_motion - 1))) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
    plant = scn.plant
    frames = np.asarray(ref.q)[idx] * plant.joints.sign
    qpos_index = plant.joints.qpos
    labels = ["0 %", "25 %", "50 %", "75 %", "100 %"]
    posture.plot_posture_sequence(plant.mj_model, qpos_index, frames, labels, path=stage / "posture_sequence.png")
    rendered = posture.render_posture_sequence(plant.mj_model, qpos_index, frames, labels,
                                               path=stage / "posture_render.png")
    summary["posture_render"] = rendered is not None
    figures.plot_cost_curve(res.alphas, res.J_grid, res.alpha_grid, [(p.alpha, p.J) for p in res.gd_paths],
                            path=stage / "cost_curve.png")
    figures.plot_alpha_vs_weight_ratio(res.ratios, res.alpha_vs_ratio, path=stage / "alpha_vs_weight_ratio.png")
    figures.plot_com_paths(summary["outcomes"], path=stage / "com_path.png")


def clean_stale_staging(out_dir: Path) -> list[Path]:
    """Remove staging folders of ``out_dir`` left by runs that were killed (their process is gone)."""
    removed = []
    for stage in Path(out_dir).parent.glob(f".{Path(out_dir).name}.staging-*"):
        try:
            pid = int(stage.name.rsplit("-", 1)[1])
        except ValueError:
            continue
        if pid != os.getpid() and not _alive(pid):
            shutil.rmtree(stage, ignore_errors=True)
            removed.append(stage)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def staged(out_dir: Path) -> Iterator[Path]:
    """Write into a staging folder beside ``out_dir``; on success move every file in (one atomic rename each).

    An exception (or a kill) before the move leaves ``out_dir`` as it was.
    """
    out_dir = Path(out_dir)
    clean_stale_staging(out_dir)
    stage = out_dir.parent / f".{out_dir.name}.staging-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    try:
        yield stage
        out_dir.mkdir(parents=True, exist_ok=True)
        for f in sorted(stage.iterdir()):
            os.replace(f, out_dir / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_all(out_dir: Path, summary: dict[str, Any], res: StudyResult) -> None:
    """Write every result file of a study into ``out_dir`` (staged; see the module docstring).

    ``summary`` (from :func:`sts_jax.studies.alpha_summary.build`) gains the output-stage fields (RMSE reductions,
    whether the posture was rendered) and is written as ``summary.json``.
    """
    with staged(out_dir) as stage:
        ctrl = summary["controllers"]
        report.write_csv(stage / "metrics.csv", report.metrics_table(ctrl))
        report.write_csv(stage / "controllers.csv", report.summary_table(ctrl))
        report.write_csv(stage / "paper_comparison.csv", report.paper_comparison(ctrl))
        report.write_csv(stage / "paper_presets.csv", _preset_rows(summary["paper_presets"]))
        report.write_text(stage / "tables.md", tables_markdown(summary))
        summary["rmse_reduction_pct"] = {b: report.rmse_reduction(ctrl, b) for b in ("PID", "LQR")}
        summary["paper_rmse_reduction_pct"] = dict(report.PAPER_RMSE_REDUCTION_PCT)
        _figures(stage, summary, res)
        report.write_json(stage / "summary.json", summary)
    if not summary["posture_render"]:
        (Path(out_dir) / "posture_render.png").unlink(missing_ok=True)  # never leave a stale render behind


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
        "study": summary["study"], "scenario": summary["scenario"], "weights": summary["weights"],
        "alpha_star_grid": a["alpha_star_grid"], "alpha_star_gd": a["alpha_star_gd"],
        "grid_gd_agree_within_0.02": a["grid_gd_agree_within_0.02"],
        "weight_sweep": {k: v for k, v in a["weight_sweep"].items() if k not in ("w2_over_w1", "alpha_star")},
        "controllers": {n: {"rmse_deg": {jt: report.joint_type_value(c, "rmse_deg", jt) for jt in JOINT_TYPES},
                            "rmse_total_deg": c["rmse_total_deg"], "effort_N2m2s": c["effort_N2m2s"], "J": c["J"],
                            "diverged": c["diverged"]}
                        for n, c in ctrl.items()},
    }


def combined_markdown(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """The studies side by side: alpha*, weights and band, then RMSE per joint type of each controller."""
    lines = ["# sts_jax results: the studies side by side", ""]
    lines += [f"- {scenario_line(s)}" for s in summaries.values()]
    lines += ["", "| study | w1 (1/rad) | w2 (1/(N^2 m^2 s)) | alpha* grid | alpha* GD (per start) | "
              "w2/w1 band with alpha* in 0.60-0.70 | reaches 0.65 |", "|---|---|---|---|---|---|---|"]
    for name, s in summaries.items():
        a, w = s["alpha"], s["weights"]
        band = a["weight_sweep"].get("band_0.60_0.70")
        lines.append(f"| {name} | {w['w1_per_rad']:g} | {w['w2_per_N2m2s']:g} | {a['alpha_star_grid']:.2f} | "
                     + ", ".join(f"{x:.3f}" for x in a["alpha_star_gd"])
                     + f" | {'none' if band is None else f'{band[0]:.3g} to {band[1]:.3g}'} | "
                     f"{'yes' if a['weight_sweep'].get('reaches_0.65') else 'no'} |")
    lines += ["", "RMSE per joint type (deg, sides averaged) beside the paper's (Table 4):", "",
              "| controller | joint | Kumbhar et al. 2026 | " + " | ".join(summaries) + " |",
              "|---|---|---|" + "---|" * len(summaries)]
    for ctrl in CONTROLLER_NAMES:
        for jt in JOINT_TYPES:
            paper_v = report.PAPER_RESULTS["rmse_deg"].get(ctrl, {}).get(jt)
            ours = [report.format_value(report.joint_type_value(s["controllers"][ctrl], "rmse_deg", jt), ".2f")
                    for s in summaries.values()]
            lines.append(f"| {ctrl} | {jt} | {report.format_value(paper_v, '.2f')} | " + " | ".join(ours) + " |")
    lines += [""]
    for name in summaries:
        lines += [f"See [`{name}/tables.md`]({name}/tables.md) for every table of the `{name}` study.", ""]
    return "\n".join(lines) + "\n"


def write_combined(out_dir: Path, summaries: Mapping[str, dict[str, Any]], results: Mapping[str, StudyResult],
                   extra: Mapping[str, Any]) -> None:
    """The default job's top level: each study's headline, the side-by-side table and the joint figures."""
    with staged(out_dir) as stage:
        combined = {"studies": {n: headline(s) for n, s in summaries.items()}, **extra}
        report.write_text(stage / "tables.md", combined_markdown(summaries))
        figures.plot_cost_curves({n: (r.alphas, r.J_grid, r.alpha_grid, r.alpha_gd) for n, r in results.items()},
                                 path=stage / "cost_curve.png")
        figures.plot_alpha_vs_weight_ratios({n: (r.ratios, r.alpha_vs_ratio) for n, r in results.items()},
                                            path=stage / "alpha_vs_weight_ratio.png")
        report.write_json(stage / "summary.json", combined)


def write_summary(out_dir: Path, summary: Mapping[str, Any]) -> None:
    """Rewrite ``summary.json`` alone (atomically), e.g. to add the final wall time."""
    report.write_json(Path(out_dir) / "summary.json", summary)



REALISM_FILES = {
    "summary.json": "per base study: alpha* and the three controllers ideal and realistic, and both sweeps",
    "tables.md": "the same as tables",
    "alpha_vs_noise.png": "alpha* against the angle-noise level, per base study",
    "alpha_vs_delay.png": "alpha* against the command delay, per base study",
}


def _sweep_dict(sw: Any) -> dict[str, Any]:
    return {"parameter": sw.parameter, "levels": sw.levels.tolist(), "alpha_star": sw.alpha_star.tolist(),
            "J_star": sw.J_star.tolist(), "J_alpha0": sw.J_pid.tolist(), "J_alpha1": sw.J_lqr.tolist(),
            "alpha_step": float(sw.alphas[1] - sw.alphas[0])}


def realism_markdown(summary: Mapping[str, Any]) -> str:
    """The realism study as Markdown tables."""
    lines = ["# sts_jax realism study", "", "Realistic loop: " + summary["realistic_loop"], ""]
    for name, st in summary["studies"].items():
        lines += [f"## `{name}`", "", "| run | alpha* grid | alpha* GD | J PID | J LQR | J Hybrid(alpha*) | "
                  "RMSE hip/knee/ankle PID | LQR | Hybrid (deg) |", "|---|---|---|---|---|---|---|---|---|"]
        for run in ("ideal", "realistic"):
            h = st[run]
            c = h["controllers"]

            def rm(n, c=c):
                return " / ".join(f"{c[n]['rmse_deg'][jt]:.2f}" for jt in JOINT_TYPES)

            lines.append(f"| {run} | {h['alpha_star_grid']:.2f} | " + ", ".join(f"{x:.3f}" for x in h["alpha_star_gd"])
                         + " | " + " | ".join(report.format_value(c[n]["J"], ".4g") for n in CONTROLLER_NAMES)
                         + " | " + " | ".join(rm(n) for n in CONTROLLER_NAMES) + " |")
        for key, label in (("noise", "angle noise (deg rms)"), ("delay", "delay (control samples)")):
            sw = st[key]
            lines += ["", f"alpha* against {label}:", "", "| level | alpha* | J(alpha*) | J(0) | J(1) |",
                      "|---|---|---|---|---|"]
            for lv, a, j, j0, j1 in zip(sw["levels"], sw["alpha_star"], sw["J_star"], sw["J_alpha0"],
                                         sw["J_alpha1"]):
                lines.append(f"| {lv:g} | {report.format_value(a, '.2f')} | {report.format_value(j, '.4g')} | "
                             f"{report.format_value(j0, '.4g')} | {report.format_value(j1, '.4g')} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def write_realism(out_dir: Path, summary: dict[str, Any], studies: Mapping[str, Any]) -> None:
    """Write the realism study (``summary`` gains the sweeps) into ``out_dir``, staged."""
    for name, st in studies.items():
        summary["studies"][name]["noise"] = _sweep_dict(st.noise)
        summary["studies"][name]["delay"] = _sweep_dict(st.delay)
    with staged(out_dir) as stage:
        report.write_text(stage / "tables.md", realism_markdown(summary))
        figures.plot_alpha_vs_level({n: (st.noise.levels, st.noise.alpha_star) for n, st in studies.items()},
                                    "angle noise (deg rms), velocity from the measured angle",
                                    path=stage / "alpha_vs_noise.png")
        figures.plot_alpha_vs_level({n: (st.delay.levels, st.delay.alpha_star) for n, st in studies.items()},
                                    "command delay (control samples of 1 ms)", path=stage / "alpha_vs_delay.png")
        report.write_json(stage / "summary.json", summary)
