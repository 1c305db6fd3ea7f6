"""What the ``contact_design`` study writes: its summary fields, tables, figure, video and exported law.

Everything here reads what :mod:`sts_jax.studies.contact_design` computed; nothing is simulated again except
the base positions of the welded designs' rollouts, which their records give exactly
(:meth:`~sts_jax.plant.contact.ContactSimulator.base_from_com` of the joints, the pitch and the CoM).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import mujoco.mjx as mjx
import numpy as np
from matplotlib.figure import Figure

from sts_jax.conventions import JOINTS
from sts_jax.export import lqg as lqg_export
from sts_jax.fileio import write_bytes
from sts_jax.loop import contact_outcomes
from sts_jax.plant.contact import ContactSimulator
from sts_jax.report import tables, video
from sts_jax.report.write import Renderer
from sts_jax.studies.contract import csv_file, figure_file, text_file
from sts_jax.tuning import contact_nominal

if TYPE_CHECKING:
    from sts_jax.config.loader import Config
    from sts_jax.controllers.lqg_law import LQGParams
    from sts_jax.scenario import Scenario
    from sts_jax.studies.contact_design import LoopSpec, Run

VIDEO_FILE = "rollouts.gif"
"""The study's video: the contact-designed law beside the welded designs, on the contact plant."""

TARGETS = {"rmse_vs_nominal_deg": 4.0, "saturated_share": 0.10, "min_com_margin_m": 0.02}
"""Issue 30's targets for the nominal wearer: joint RMSE against the tracked motion at most 4 deg, at most
10 % of samples at a torque limit, the smallest CoM margin after seat-off at least 2 cm."""


def welded_states(sim: ContactSimulator, model: mjx.Model, roll: Any, obs: Any) -> np.ndarray:
    """[qpos, qvel] per sample of a welded design's contact rollout: the joints from its records, the base
    pitch and the base x, z from the recorded pitch and CoM (exact; velocities of the base left zero)."""
    j, base = sim.joints, np.asarray(sim.contacts.base)  # type: ignore[union-attr]

    @jax.jit
    def one(q: Any, qd: Any, pitch: Any, com: Any) -> Any:
        qpos = jnp.zeros(model.nq, q.dtype).at[j.qpos].set(q * j.sign).at[base[2]].set(pitch)
        xz = sim.base_from_com(model, qpos, com)
        qpos = qpos.at[base[0]].set(xz[0]).at[base[1]].set(xz[1])
        qvel = jnp.zeros(model.nv, q.dtype).at[j.qvel].set(qd * j.sign)
        return jnp.concatenate([qpos, qvel])

    x = jax.vmap(one)(*(jnp.asarray(a) for a in (roll.q, roll.qd, obs.base_pitch_rad, obs.com_m)))
    return np.asarray(x)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def summary_fields(
    sim: ContactSimulator,
    cfg: Config,
    plan: contact_nominal.Plan,
    nominal: contact_nominal.Nominal,
    knots: contact_nominal.Knots,
    q_moco: np.ndarray,
    limit: np.ndarray,
    specs: tuple[LoopSpec, ...],
    laws: dict[str, LQGParams],
    rows: list[dict[str, Any]],
    weight_N: float,
) -> dict[str, Any]:
    """The study's results for ``summary.json``: the nominal, the loops, every rollout, the targets."""
    jq, sign = np.asarray(sim.joints.qpos), np.asarray(sim.joints.sign)
    motion = contact_nominal.motion_samples(len(q_moco))
    q_nom = nominal.X[:, jq] * sign
    per_joint = np.rad2deg(np.sqrt(np.mean((q_nom[:motion] - q_moco[:motion]) ** 2, axis=0)))
    nominal_part = {
        "note": (
            "the motion the law is designed about: the balance reference re-planned seat-consistently, then a "
            "stiff joint PD's rollout whose target offsets at the knots CMA-ES searched on the contact plant"
        ),
        "replan": {
            "max_change_deg": float(np.rad2deg(np.max(np.abs(plan.q - q_moco)))),
            "seat_penetration_max_mm": float(max(0.0, -1e3 * np.min(plan.seat_gap_m))),
        },
        "search": {
            "knots_s": knots.times.tolist(),
            "offsets_deg": {
                jt: np.round(nominal.theta_deg.reshape(-1, 3)[:, i], 4).tolist()
                for i, jt in enumerate(("hip", "knee", "ankle"))
            },
            "fitness": nominal.fitness,
            "fitness_by_generation": nominal.history.tolist(),
            "wall_s": round(nominal.wall_s, 2),
        },
        "rmse_vs_moco_deg": float(np.rad2deg(np.sqrt(np.mean((q_nom[:motion] - q_moco[:motion]) ** 2)))),
        "rmse_vs_moco_per_joint_deg": {jt: round(float(v), 4) for jt, v in zip(JOINTS, per_joint)},
        "torque_peak_over_limit": float(np.max(np.abs(nominal.U) / limit)),
    }
    loops: dict[str, Any] = {
        s.name: {
            "delay_samples": s.delay,
            "motor_lag_coefficient": s.a,
            "encoder_noise_deg": float(np.rad2deg(s.sensors.encoder_rad)),
            "imu_pitch_noise_deg": float(np.rad2deg(s.sensors.pitch_rad)),
            "imu_rate_noise_deg_s": float(np.rad2deg(s.sensors.gyro_rad_s)),
            "gain_peak": float(np.max(np.abs(np.asarray(laws[s.name].K)))),
        }
        for s in specs
    }
    loops["note"] = (
        "the LQG loop runs the physics at the control rate; its realistic loop has the realistic config's delay, "
        "motor lag and encoder noise and the IMU's noise, but no encoder quantisation, torque-rate limit or "
        "rotor inertia"
    )
    mass = cfg.wearer.body_mass_kg
    nominal_rows = [r for r in rows if r["controller"] == "Contact LQG" and r["body_mass_kg"] == mass]
    targets = []
    for r in nominal_rows:
        ok = (
            r["stood"]
            and r["rmse_vs_nominal_deg"] <= TARGETS["rmse_vs_nominal_deg"]
            and r["saturated_share"] <= TARGETS["saturated_share"]
            and (r["min_com_margin_m"] or -1) >= TARGETS["min_com_margin_m"]
        )
        targets.append({"loop": r["loop"], "met": bool(ok)})
    real = [r for r in nominal_rows if r["loop"].startswith("realistic")]
    headline = [
        f"nominal: {nominal_part['rmse_vs_moco_deg']:.2f} deg RMS from the Moco reference, found in "
        f"{nominal.wall_s:.0f} s of shooting",
    ]
    ideal = next(r for r in nominal_rows if r["loop"] == "ideal")
    headline.append(_row_line("Contact LQG, ideal loop", ideal))
    headline.append(
        f"Contact LQG, realistic loop: {sum(r['stood'] for r in real)}/{len(real)} seeds stood, margin "
        + ", ".join(_cm(r["min_com_margin_m"]) for r in real)
        + ", RMSE "
        + ", ".join(f"{r['rmse_vs_nominal_deg']:.2f}" for r in real)
        + " deg"
    )
    for r in rows:
        if r["controller"] != "Contact LQG":
            headline.append(_row_line(r["controller"], r))
    return {
        "nominal": nominal_part,
        "loops": loops,
        "weight_N": weight_N,
        "rollouts": [{k: _clean(v) for k, v in r.items()} for r in rows],
        "targets": {"definition": TARGETS, "nominal_wearer": targets},
        "headline": headline,
        "failures": [f"{r['controller']} ({r['loop']}): {state(r)}" for r in nominal_rows if not r["stood"]],
    }


def _cm(m: float | None) -> str:
    return "n/a" if m is None or not math.isfinite(m) else f"{100 * m:.2f} cm"


def state(r: dict[str, Any]) -> str:
    """A rollout's outcome in words: stood, fell (when), sat back down, or never left the seat."""
    if r["stood"]:
        return "stood"
    if r["fell"]:
        return f"fell at {r['fall_s']:.2f} s" if math.isfinite(r["fall_s"]) else "fell"
    return "never left the seat" if not math.isfinite(r["seat_off_s"]) else "sat back down"


def _row_line(name: str, r: dict[str, Any]) -> str:
    return (
        f"{name}: {state(r)}, seat-off {r['seat_off_s']:.3f} s, margin {_cm(r['min_com_margin_m'])}, RMSE "
        f"{r['rmse_vs_nominal_deg']:.2f} deg (nominal) / {r['rmse_vs_moco_deg']:.2f} deg (Moco), "
        f"{100 * r['saturated_share']:.1f} % at a limit"
    )


def figure(sim: ContactSimulator, nominal: contact_nominal.Nominal, q_moco: np.ndarray, runs: dict[str, Run]) -> Figure:
    """Knee angle (the nominal, the Moco reference, each rollout; a fall marked x) and the CoM margin."""
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    jq, sign = np.asarray(sim.joints.qpos), np.asarray(sim.joints.sign)
    t = np.arange(nominal.X.shape[0]) * sim.dt
    knee = JOINTS.index("knee_r")
    ax1.plot(t, np.rad2deg(q_moco[:, knee]), color="0.5", ls="--", lw=1.0, label="Moco reference")
    ax1.plot(t, np.rad2deg(nominal.X[:, jq[knee]] * sign[knee]), color="k", lw=1.0, label="nominal")
    for i, (name, r) in enumerate(runs.items()):
        tt = np.arange(r.x.shape[0]) * sim.dt
        out = contact_outcomes.summary(tt, r.obs, r.weight_N, False)
        end = len(tt) if not math.isfinite(out["fall_s"]) else int(out["fall_s"] / sim.dt) + 1
        q = np.rad2deg(r.x[:end, jq[knee]] * sign[knee])
        ax1.plot(tt[:end], q, color=f"C{i}", lw=1.2, label=name)
        margin = np.asarray(contact_outcomes.com_margin(r.obs))[:end]
        ax2.plot(tt[:end], 100 * margin, color=f"C{i}", lw=1.2, label=name)
        if end < len(tt):
            ax1.plot(tt[end - 1], q[-1], "x", color=f"C{i}", ms=9)
            ax2.plot(tt[end - 1], 100 * margin[-1], "x", color=f"C{i}", ms=9)
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("right knee flexion (deg)")
    ax1.legend(fontsize=7)
    ax2.axhline(2.0, color="0.5", ls=":", lw=0.8, label="2 cm target")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("CoM margin over the heel-toe support (cm)")
    ax2.set_ylim(-5, 15)
    ax2.set_title("x: the wearer falls", fontsize=9)
    ax2.legend(fontsize=7)
    return fig


def clips(sim: ContactSimulator, runs: dict[str, Run]) -> list[video.Clip]:
    """The rollouts as video clips with their floating base (a fall labelled)."""
    jq, sign, base = np.asarray(sim.joints.qpos), np.asarray(sim.joints.sign), np.asarray(sim.contacts.base)  # type: ignore[union-attr]
    out = []
    for name, r in runs.items():
        t = np.arange(r.x.shape[0]) * sim.dt
        fall = contact_outcomes.summary(t, r.obs, r.weight_N, False)["fall_s"]
        note = "" if not math.isfinite(fall) else f"fell at {fall:.2f} s"
        out.append(video.Clip(name, t, r.x[:, jq] * sign, note, base=r.x[:, base]))
    return out


def markdown(summary: dict[str, Any]) -> str:
    """``tables.md``: the nominal, the loops and every rollout."""
    nom = summary["nominal"]
    cols = {
        "controller": "controller",
        "loop": "loop",
        "body_mass_kg": "mass (kg)",
        "stood": "stood",
        "fall_s": "fall (s)",
        "seat_off_s": "seat-off (s)",
        "min_com_margin_m": "min CoM margin (m)",
        "rmse_vs_nominal_deg": "RMSE vs nominal (deg)",
        "rmse_vs_moco_deg": "RMSE vs Moco (deg)",
        "saturated_share": "share at a limit",
        "peak_torque_over_limit": "peak |tau| / limit",
        "joint_estimate_rms_deg": "joint estimate RMS error (deg)",
    }
    rows = [{label: r.get(k) for k, label in cols.items()} for r in summary["rollouts"]]
    lines = [
        "# A law designed on the contact plant",
        "",
        f"The nominal motion is {nom['rmse_vs_moco_deg']:.2f} deg RMS from the Moco reference "
        f"(per joint: {', '.join(f'{k} {v:.2f}' for k, v in nom['rmse_vs_moco_per_joint_deg'].items())} deg); "
        f"the re-plan moved the reference by at most {nom['replan']['max_change_deg']:.2f} deg. "
        f"Targets for the nominal wearer: RMSE against the tracked nominal <= 4 deg, <= 10 % of samples at a "
        f"limit, CoM margin after seat-off >= 2 cm. {summary['loops']['note'][0].upper()}"
        f"{summary['loops']['note'][1:]}. The welded designs are the paper's Table 3 presets on the same contact "
        "plant, tracking the balance reference (their RMSE against the nominal is for comparison only).",
        "",
        tables.markdown_table(rows, float_fmt=".4g"),
        "",
    ]
    return "\n".join(lines) + "\n"


def files(
    sim: ContactSimulator,
    scn: Scenario,
    model: mjx.Model,
    nominal: contact_nominal.Nominal,
    q_moco: np.ndarray,
    lqg_runs: dict[str, Run],
    welded_runs: dict[str, Run],
    laws: dict[str, LQGParams],
    rows: list[dict[str, Any]],
    summary: dict[str, Any],
    start: Any = None,
) -> dict[str, Renderer]:
    """Every file of the run but ``summary.json`` (which gets the video's and the export's fields here)."""
    shown = {
        "Contact LQG (ideal)": lqg_runs["ideal"],
        "Contact LQG (realistic)": lqg_runs["realistic, seed 0"],
        **welded_runs,
    }
    out: dict[str, Renderer] = {
        "rollouts.csv": csv_file([{k: _clean(v) for k, v in r.items()} for r in rows]),
        "contact_design.png": figure_file(figure(sim, nominal, q_moco, shown)),
    }
    plant = sim.plant
    vid = video.rollout_video(
        plant.mj_model,
        plant.joints,
        clips(sim, shown),
        base_qpos=np.asarray(sim.contacts.base),  # type: ignore[union-attr]
    )
    summary["video"] = {
        "file": None if vid.data is None else VIDEO_FILE,
        "skipped": vid.skipped,
        "tiles": list(vid.tiles),
        "frames": vid.frames,
        "fps": vid.fps,
    }
    if vid.data is not None:
        data = vid.data
        out[VIDEO_FILE] = lambda path: write_bytes(path, data)
    exported = {name: lqg_export.build(law, sim, model, scn, loop=name, start=start) for name, law in laws.items()}
    summary["export"] = {name: lqg_export.describe(e) for name, e in exported.items()}
    for name, e in exported.items():
        out.update(lqg_export.files(e, f"contact_lqg_{name}"))
    out["tables.md"] = text_file(markdown(summary))
    return out
