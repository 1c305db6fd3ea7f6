"""``summary.json``: every number of a study in user-facing units (deg, s, N m), as plain JSON-ready data.

:func:`controller_summary` computes the tracking metrics (:mod:`sts_jax.loop.metrics`) of one rollout per joint
(the format documented in :mod:`sts_jax.report.tables`); :func:`build` assembles the whole summary of a
:class:`~sts_jax.studies.alpha.StudyResult`.
"""

from __future__ import annotations

import platform
import sys
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import jax
import numpy as np

from sts_jax import paper
from sts_jax.config import loader as config_mod
from sts_jax.conventions import JOINT_TYPES, JOINTS
from sts_jax.loop import metrics, outcomes
from sts_jax.loop.rollout import Rollout, composite_cost
from sts_jax.report import tables as report
from sts_jax.studies import alpha_contact
from sts_jax.tuning import ensemble
from sts_jax.tuning import evaluator as tuning

if TYPE_CHECKING:  # alpha.py builds its summary here: no import at run time
    from sts_jax.studies.alpha import StudyResult

# Compiled once: op-by-op evaluation of the metrics is slower than the rollouts they describe.
_tracking_metrics = jax.jit(metrics.tracking_metrics, static_argnums=4)


def controller_summary(out: Rollout, t_motion_end: float, w1: float, w2: float) -> dict[str, Any]:
    """Every tracking metric of one rollout, user-facing units (deg, s, N m), per joint."""
    m = _tracking_metrics(out.t, out.q, out.q_ref, out.tau, t_motion_end)
    m = {k: np.asarray(v) for k, v in m._asdict().items()}
    deg = np.rad2deg
    joints = {}
    for i, name in enumerate(JOINTS):
        joints[name] = {
            "rmse_deg": float(deg(m["rmse"][i])),
            "mae_deg": float(deg(m["mae"][i])),
            "peak_error_deg": float(deg(m["peak_error"][i])),
            "overshoot_pct": float(m["overshoot_pct"][i]),
            "rise_time_s": float(m["rise_time"][i]),
            "settling_time_s": float(m["settling_time"][i]),
            "peak_torque_Nm": float(m["peak_torque"][i]),
        }
    return {
        "joints": joints,
        "rmse_total_deg": float(deg(out.rmse_total)),
        "effort_N2m2s": float(out.effort),
        "J": float(composite_cost(out, w1, w2)),
        "diverged": bool(out.diverged),
        "invalid": bool(out.invalid),
        "rmse_side_deg": report.side_rmse({"joints": joints}),
    }


def controller_summaries(rollouts: dict[str, Rollout], t_motion_end: float, w1: float, w2: float) -> dict:
    """:func:`controller_summary` of each named rollout."""
    return {n: controller_summary(r, t_motion_end, w1, w2) for n, r in rollouts.items()}


def _per_type(x) -> list[float]:
    """Values per joint type (the right side; both sides are equal by construction)."""
    return np.asarray(x)[: len(JOINT_TYPES)].tolist()


def machine() -> dict[str, Any]:
    """The machine and versions a run used."""
    import mujoco

    return {
        "platform": platform.platform(),
        "processor": platform.processor(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "mujoco": mujoco.__version__,
    }


MARGINS_NOTE = (
    "linearised plant sampled at the control rate (zero-order hold), the loop's delay as states, "
    "the PID integrator as a state; spectral radius < 1 is stable; delay margin: the largest "
    "delay (control samples) stable at every delay up to it; gain margin: the largest scale of "
    "tau - u_op that stays stable (gain_margin_low: the smallest)"
)
"""What every summary's ``"margins"`` section says they are (:mod:`sts_jax.loop.margins`)."""


def _discrete_summary(d: Any, w1: float, w2: float, level: float) -> dict[str, Any]:
    n = d.gains.K.shape[0]
    K = np.asarray(d.gains.K)
    return {
        "note": "LQR from the DARE of the zero-order-hold discretisation at the control rate (Q dt, R dt), "
        "beside the CARE design of the same weights",
        "dt_s": d.dt,
        "K_rel_diff_vs_care": d.K_rel_diff,
        "K_position_diag_Nm_per_rad": _per_type(np.diag(K[:, :n])),
        "nominal": {
            "rmse_total_deg": float(np.rad2deg(d.nominal.rmse_total[0])),
            "effort_N2m2s": float(d.nominal.effort[0]),
            "J": float(d.nominal.J(w1, w2)[0]),
            "diverged": bool(d.nominal.diverged[0]),
        },
        "test_ensemble": None if d.test is None else ensemble.summary(d.test, w1, w2, level),
    }


def build(
    res: StudyResult,
    config_path: str | None = None,
    quick: bool = False,
    posture_rendered: bool = False,
    video: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The complete summary of an alpha study (what ``summary.json`` holds; the caller adds ``total_s``).

    ``posture_rendered``: whether MuJoCo rendered the posture sequence (``posture_render.png`` is written);
    ``video``: what became of ``rollouts.gif`` (:func:`sts_jax.studies.alpha_report.video_summary`: the file,
    or the one-line reason it was skipped), None where the caller made none.
    """
    scn, cfg = res.scenario, res.scenario.config
    w1, w2 = scn.weights
    t_end = scn.t_motion_end

    def gains_dict(p):
        return {k: _per_type(v) for k, v in p._asdict().items()}

    K = np.asarray(res.lqr_gains.K)
    n = scn.plant.joints.n
    q11, q22, r = res.lqr_weights
    J_grid = res.J_grid
    ctrl = controller_summaries(res.rollouts, t_end, w1, w2)
    # Every grid rollout fell (or was invalid): there is no alpha*, and the summary says so (null), not 0.0.
    alpha_grid = None if bool(np.all(res.alpha_costs.unusable)) else res.alpha_grid
    presets = {
        name: {
            "controllers": controller_summaries(p.rollouts, p.scenario.t_motion_end, w1, w2),
            "K_position_diag_Nm_per_rad": _per_type(p.K_position_diag),
        }
        for name, p in res.presets.items()
    }
    return {
        "sts_jax_version": __import__("sts_jax").__version__,
        "config": config_mod.to_dict(cfg),
        "config_file": config_path,
        "machine": machine(),
        "study": cfg.scenario.name,
        "quick": quick,
        "scenario": {
            "model": scn.name,
            "backend": cfg.scenario.backend,
            "reference": scn.reference.name,
            "wearer_mass_kg": cfg.wearer.body_mass_kg if scn.plant.has_wearer else None,
            "wearer_height_m": cfg.wearer.height_m if scn.plant.has_wearer else None,
            "plant_mass_kg": scn.plant_mass_kg,
            "model_wearer_mass_kg": scn.plant.nominal_mass if scn.plant.has_wearer else None,
            "model_wearer_height_m": scn.plant.nominal_height if scn.plant.has_wearer else None,
            "control_hz": cfg.loop.control_hz,
            "physics_hz": 1.0 / scn.sim.dt,
            "sensing": config_mod.to_dict(cfg)["sensing"],
            "actuation": config_mod.to_dict(cfg)["actuation"],
            "delay_samples": cfg.loop.delay_samples,
            "operating_point_deg": np.rad2deg(np.asarray(scn.q_op))[: len(JOINT_TYPES)].tolist(),
            "u_op_Nm": _per_type(res.lin.u_op),
            "t_motion_end_s": t_end,
            "phase_times_s": list(scn.reference.phase_times),
        },
        "weights": {
            "w1_per_rad": w1,
            "w2_per_N2m2s": w2,
            "w2_over_w1": w2 / w1 if w1 else None,
            "calibrated_to_paper_alpha": False,
        },
        "gains": {
            "note": "per joint type hip/knee/ankle, both sides equal; SI (N m/rad, N m/(rad s), N m s/rad)",
            "PID": gains_dict(res.pid_search.gains),
            "PID_scale_vs_paper": {"kp_ki": res.pid_search.kp_scale.tolist(), "kd": res.pid_search.kd_scale.tolist()},
            **(
                {}
                if res.pid_ensemble_search is None
                else {
                    "PID_ensemble_tuned": gains_dict(res.pid_ensemble_search.gains),
                    "PID_ensemble_tuned_scale_vs_paper": {
                        "kp_ki": res.pid_ensemble_search.kp_scale.tolist(),
                        "kd": res.pid_ensemble_search.kd_scale.tolist(),
                    },
                }
            ),
            "Hybrid_PID_part": gains_dict(res.hybrid_pid),
            "LQR": {
                "rule": cfg.lqr.rule,
                "q_scale": res.lqr_scale,
                "Q11": _per_type(np.asarray(q11) * res.lqr_scale),
                "Q22": _per_type(np.asarray(q22) * res.lqr_scale),
                "R": _per_type(r),
                "K_position_diag_Nm_per_rad": _per_type(np.diag(K[:, :n])),
                "K_velocity_diag_Nms_per_rad": _per_type(np.diag(K[:, n:])),
                "paper_K": list(paper.PAPER_LQR_K),
                "q_scale_grid": list(cfg.lqr.q_scale),
                "q_scale_J": res.lqr_scale_J.tolist(),
            },
        },
        "alpha": {
            "grid": {
                "alphas": res.alphas.tolist(),
                "J": J_grid.tolist(),
                "rmse_total_deg": np.rad2deg(res.alpha_costs.rmse_total).tolist(),
                "effort_N2m2s": res.alpha_costs.effort.tolist(),
                "diverged": res.alpha_costs.diverged.tolist(),
                "invalid": np.asarray(res.alpha_costs.unusable & ~res.alpha_costs.diverged).tolist(),
                "alpha_star": alpha_grid,
            },
            "gradient_descent": [
                {
                    "start": float(s),
                    "alpha": p.alpha.tolist(),
                    "J": p.J.tolist(),
                    "alpha_star": p.best_alpha,
                    "alpha_last": float(p.alpha[-1]),
                }
                for s, p in zip(cfg.gradient.starts, res.gd_paths)
            ],
            "alpha_star_grid": alpha_grid,
            "alpha_star_gd": res.alpha_gd,
            "grid_gd_agree_within_0.02": bool(all(abs(a - res.alpha_grid) <= 0.02 for a in res.alpha_gd)),
            "paper_alpha": paper.PAPER_ALPHA,
            "weight_sweep": {
                "w2_over_w1": res.ratios.tolist(),
                "alpha_star": res.alpha_vs_ratio.tolist(),
                **tuning.alpha_band(res.ratios, res.alpha_vs_ratio),
            },
        },
        "controllers": ctrl,
        "sides": report.sides_summary(ctrl, scn.reference.symmetric),
        "outcomes": {n: outcomes.from_rollout(scn.plant, scn.plant_params, r, t_end) for n, r in res.rollouts.items()},
        "sampled_pd_stability": {
            "note": "per joint type: a = Kp dt^2 / I, b = Kd dt / I at the operating pose; stable iff 0 < b < 2 "
            "and 0 < a < 4 - 2 b (integral neglected)",
            **{
                n: {"a": _per_type(st.a), "b": _per_type(st.b), "stable": [bool(x) for x in st.stable[:3]]}
                for n, st in res.pd_stability.items()
            },
        },
        "paper_presets": presets,
        "wall_time_s": dict(res.timings),
        "rmse_reduction_pct": {b: report.rmse_reduction(ctrl, b) for b in ("PID", "LQR")},
        "paper_rmse_reduction_pct": dict(report.PAPER_RMSE_REDUCTION_PCT),
        "posture_render": posture_rendered,
        "video": None if video is None else dict(video),
        "ensemble": None
        if res.ensemble is None
        else ensemble.alpha_summary(res.ensemble, w1, w2, cfg.ensemble.cvar_level),
        "discrete_lqr": None
        if res.discrete_lqr is None
        else _discrete_summary(res.discrete_lqr, w1, w2, cfg.ensemble.cvar_level),
        "margins": {
            "note": MARGINS_NOTE,
            **{pose: {n: m.to_dict() for n, m in per.items()} for pose, per in res.margins.items()},
        },
        # The contact plant's outcomes: a key only where the study ran on it (welded summaries stay as they were).
        **({} if res.contact is None else {"contact": alpha_contact.summary(res.contact)}),
    }
