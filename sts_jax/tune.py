"""The main job: ``python -m sts_jax.tune [--config tuning/default.toml] [--out results/] [--quick] [--seed N]``.

Builds the plant, loads the reference, linearises with ``jax.jacfwd`` and designs LQR, tunes the PID gains
and the LQR weights on J, tunes the blend alpha by a vmapped grid and by gradient descent, evaluates PID,
LQR and Hybrid(alpha*) and the paper's presets, and writes tables and figures to ``results/``.
The CLI only parses arguments; :func:`run` is the library entry point (callable from a notebook).
"""

from __future__ import annotations

import argparse
import ctypes.util
import logging
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

# MuJoCo picks its GL backend when first imported: on a headless machine with EGL, ask for it so the
# posture figure can also be rendered by MuJoCo itself (a stick figure is drawn either way).
if "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"

import jax
import numpy as np

from sts_jax import anthropometry, metrics, model, presets, reference, tuning
from sts_jax import config as config_mod
from sts_jax import linearize as L
from sts_jax.controllers import HybridParams
from sts_jax.rollout import Trajectory, composite_cost

log = logging.getLogger("sts_jax.tune")

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "tuning" / "default.toml"
CONTROLLERS = ("PID", "LQR", "Hybrid")


def plant_params(plant: model.Plant, cfg: config_mod.Config) -> model.PlantParams:
    """Plant parameters of the configured wearer."""
    w = cfg.wearer
    p = model.default_params(plant)
    return p._replace(body_mass=jax.numpy.asarray(w.body_mass_kg),
                      height_scale=jax.numpy.asarray(w.height_m / anthropometry.SUBJECT_HEIGHT),
                      joint_damping=jax.numpy.full(6, w.joint_damping_Nms_per_rad))


def load_reference(cfg: config_mod.Config):
    name = cfg.scenario.reference
    if name.endswith((".csv", ".sto", ".mot")):
        return reference.load_file(name, hold_s=cfg.scenario.hold_s)
    return reference.load(name, hold_s=cfg.scenario.hold_s)


# Compiled once: op-by-op evaluation of the metrics is slower than the rollouts they describe.
_tracking_metrics = jax.jit(metrics.tracking_metrics, static_argnums=4)


def controller_summary(out, t_motion_end: float, w1: float, w2: float) -> dict[str, Any]:
    """Every SPEC §6 metric of one rollout, user-facing units (deg, s, N m), per joint."""
    m = _tracking_metrics(out.t, out.q, out.q_ref, out.tau, t_motion_end)
    m = {k: np.asarray(v) for k, v in m._asdict().items()}
    deg = np.rad2deg
    joints = {}
    for i, name in enumerate(model.JOINTS):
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
    }


def _row(batch, i):
    return jax.tree.map(lambda x: x[i], batch)


def evaluate_three(ev: tuning.Evaluator, controllers: dict[str, HybridParams], t_motion_end, w1, w2):
    """Full rollouts of the named controllers (one batch) and their summaries."""
    names = list(controllers)
    outs = ev.trajectories(tuning.stack([controllers[n] for n in names]))
    rollouts = {n: _row(outs, i) for i, n in enumerate(names)}
    return rollouts, {n: controller_summary(rollouts[n], t_motion_end, w1, w2) for n in names}


def _operating_pose(ref, which: str):
    return ref.q[-1] if which == "end" else ref.q[0]


def paper_presets(plant_name: str, cfg, ref, chunk: int, ev: tuning.Evaluator | None = None):
    """The paper's Table 3 presets, as they are, on one plant (SPEC §7); ``ev`` reuses a compiled
    evaluator of the same plant."""
    traj = Trajectory.from_reference(ref)
    if ev is None:
        plant = model.load(plant_name)
        ev = tuning.Evaluator(plant, plant_params(plant, cfg), traj, chunk=chunk)
    lin = L.linearize(ev.plant, ev.params, _operating_pose(traj, cfg.scenario.operating_point))
    lqr = L.design_lqr(lin, *presets.paper_lqr_weights())
    ctrls = {
        "PID": tuning.as_hybrid(0.0, presets.paper_pid("pid"), lqr),
        "LQR": tuning.as_hybrid(1.0, presets.paper_pid("pid"), lqr),
        "Hybrid": tuning.as_hybrid(presets.PAPER_ALPHA, presets.paper_pid("hybrid_pid"), lqr),
    }
    w = cfg.weights
    rollouts, summaries = evaluate_three(ev, ctrls, ref.t_motion_end, w.w1_per_rad, w.w2_per_N2m2s)
    diag = np.diag(np.asarray(lqr.K)[:, :6])[:3]
    return rollouts, summaries, {"K_position_diag_Nm_per_rad": diag.tolist()}


def run(cfg: config_mod.Config, out_dir: Path, progress: tuning.ProgressFn | None = None,
        config_path: str | None = None) -> dict[str, Any]:
    """Run the whole job and write ``out_dir``; returns the summary dict (also ``summary.json``)."""
    from sts_jax import outputs  # reports are the last stage; imported here to keep start-up light

    progress = progress or tuning._no_progress
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    def mark(name: str, t0: float) -> float:
        timings[name] = round(time.perf_counter() - t0, 3)
        return time.perf_counter()

    t0 = time.perf_counter()
    sc, w = cfg.scenario, cfg.weights
    w1, w2 = w.w1_per_rad, w.w2_per_N2m2s
    plant = model.load(sc.model)
    params = plant_params(plant, cfg)
    ref = load_reference(cfg)
    traj = Trajectory.from_reference(ref)
    q_op = _operating_pose(traj, sc.operating_point)
    lin = L.linearize(plant, params, q_op)
    ev = tuning.Evaluator(plant, params, traj, chunk=cfg.run.batch_chunk, checkpoint=cfg.gradient.checkpoint)
    t0 = mark("setup_s", t0)

    lqr_w = tuning.lqr_weights_by_rule(plant, params, q_op, cfg.lqr.rule)
    lqr0 = L.design_lqr(lin, *lqr_w)
    log.info("tuning PID gains (%d passes)", cfg.pid_tuning.passes)
    pid_search = tuning.tune_pid(ev, lqr0, cfg.pid_tuning.kp_scale, cfg.pid_tuning.kd_scale,
                                 cfg.pid_tuning.passes, w1, w2, progress=progress)
    t0 = mark("pid_tuning_s", t0)
    q_scale, lqr_gains, lqr_J = tuning.tune_lqr_scale(ev, lin, lqr_w, cfg.lqr.q_scale, pid_search.gains, w1, w2,
                                                      progress)
    t0 = mark("lqr_tuning_s", t0)

    pid_part = tuning.hybrid_pid_part(pid_search.gains, cfg.hybrid.pid_part)
    base = tuning.as_hybrid(0.5, pid_part, lqr_gains)
    n_alpha = int(round(1.0 / cfg.alpha_grid.step)) + 1
    alphas = np.linspace(0.0, 1.0, n_alpha)
    grid = tuning.alpha_grid_search(ev, base, alphas, progress)
    J_grid = grid.J(w1, w2)
    alpha_grid = float(alphas[int(np.argmin(J_grid))])
    t0 = mark("alpha_grid_s", t0)

    paths = tuning.alpha_gradient_descent(ev, base, cfg.gradient.starts, w1, w2, cfg.gradient.learning_rate,
                                          cfg.gradient.steps, cfg.gradient.optimizer, progress)
    alpha_gd = [p.best_alpha for p in paths]
    t0 = mark("gradient_descent_s", t0)

    ws = cfg.weight_sweep
    ratios = np.geomspace(ws.w2_over_w1_min, ws.w2_over_w1_max, ws.points)
    alpha_vs_ratio = tuning.alpha_star_vs_weight_ratio(alphas, grid, ratios)

    tuned = {
        "PID": tuning.as_hybrid(0.0, pid_search.gains, lqr_gains),
        "LQR": tuning.as_hybrid(1.0, pid_search.gains, lqr_gains),
        "Hybrid": base._replace(alpha=np.asarray(alpha_grid)),
    }
    rollouts, summaries = evaluate_three(ev, tuned, ref.t_motion_end, w1, w2)
    t0 = mark("evaluation_s", t0)
    preset_results = {}
    for name in cfg.run.paper_preset_plants:
        r, s, extra = paper_presets(name, cfg, ref, cfg.run.batch_chunk, ev if name == sc.model else None)
        preset_results[name] = {"controllers": s, **extra}
    t0 = mark("paper_presets_s", t0)

    def gains_dict(p):
        return {k: np.asarray(v)[:3].tolist() for k, v in p._asdict().items()}

    summary = {
        "sts_jax_version": __import__("sts_jax").__version__,
        "config": config_mod.to_dict(cfg),
        "config_file": config_path,
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "python": sys.version.split()[0], "jax": jax.__version__,
                    "jax_backend": jax.default_backend(), "devices": [str(d) for d in jax.devices()],
                    "mujoco": __import__("mujoco").__version__},
        "scenario": {
            "model": sc.model, "reference": ref.name, "plant_mass_kg": float(model.total_mass(plant.mj_model)),
            "operating_point_deg": np.rad2deg(np.asarray(q_op))[:3].tolist(),
            "u_op_Nm": np.asarray(lin.u_op)[:3].tolist(),
            "t_motion_end_s": ref.t_motion_end, "phase_times_s": list(ref.phase_times),
        },
        "weights": {"w1_per_rad": w1, "w2_per_N2m2s": w2, "w2_over_w1": w2 / w1 if w1 else None,
                    "calibrated_to_paper_alpha": False},
        "gains": {
            "note": "per joint type hip/knee/ankle, both sides equal; SI (N m/rad, N m/(rad s), N m s/rad)",
            "PID": gains_dict(pid_search.gains), "PID_scale_vs_paper": {
                "kp_ki": pid_search.kp_scale.tolist(), "kd": pid_search.kd_scale.tolist()},
            "Hybrid_PID_part": gains_dict(pid_part),
            "LQR": {"rule": cfg.lqr.rule, "q_scale": q_scale,
                    "Q11": (np.asarray(lqr_w[0]) * q_scale)[:3].tolist(),
                    "Q22": (np.asarray(lqr_w[1]) * q_scale)[:3].tolist(), "R": np.asarray(lqr_w[2])[:3].tolist(),
                    "K_position_diag_Nm_per_rad": np.diag(np.asarray(lqr_gains.K)[:, :6])[:3].tolist(),
                    "K_velocity_diag_Nms_per_rad": np.diag(np.asarray(lqr_gains.K)[:, 6:])[:3].tolist(),
                    "paper_K": list(presets.PAPER_LQR_K), "q_scale_grid": list(cfg.lqr.q_scale),
                    "q_scale_J": lqr_J.tolist()},
        },
        "alpha": {
            "grid": {"alphas": alphas.tolist(), "J": J_grid.tolist(),
                     "rmse_total_deg": np.rad2deg(grid.rmse_total).tolist(),
                     "effort_N2m2s": grid.effort.tolist(), "diverged": grid.diverged.tolist(),
                     "alpha_star": alpha_grid},
            "gradient_descent": [{"start": float(s), "alpha": p.alpha.tolist(), "J": p.J.tolist(),
                                  "alpha_star": p.best_alpha, "alpha_last": float(p.alpha[-1])}
                                 for s, p in zip(cfg.gradient.starts, paths)],
            "alpha_star_grid": alpha_grid,
            "alpha_star_gd": alpha_gd,
            "grid_gd_agree_within_0.02": bool(all(abs(a - alpha_grid) <= 0.02 for a in alpha_gd)),
            "paper_alpha": presets.PAPER_ALPHA,
            "weight_sweep": {"w2_over_w1": ratios.tolist(), "alpha_star": alpha_vs_ratio.tolist()},
        },
        "controllers": summaries,
        "paper_presets": preset_results,
    }
    timings["total_s"] = round(time.perf_counter() - t_start, 3)
    summary["wall_time_s"] = timings
    outputs.write_all(out_dir, summary, rollouts, ref, plant, alphas, J_grid, paths, ratios, alpha_vs_ratio)
    summary["wall_time_s"]["total_with_outputs_s"] = round(time.perf_counter() - t_start, 3)
    outputs.write_summary(out_dir, summary)
    return summary


def _tqdm_progress():
    from tqdm.auto import tqdm

    bars: dict[str, Any] = {}

    def progress(stage: str, done: int, total: int) -> None:
        bar = bars.get(stage)
        if bar is None:
            bar = bars[stage] = tqdm(total=total, desc=stage, unit="it", leave=True, file=sys.stderr)
        bar.n = done
        bar.refresh()
        if done >= total:
            bar.close()

    return progress


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sts_jax.tune", description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                        help="TOML config (default: tuning/default.toml)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results/)")
    parser.add_argument("--quick", action="store_true", help="coarse grids and few GD steps: a smoke run (~1 min)")
    parser.add_argument("--seed", type=int, default=None, help="override run.seed")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s", stream=sys.stderr)
    log.setLevel(logging.INFO)
    try:
        cfg = config_mod.load(args.config, quick=args.quick)
        if args.seed is not None:
            cfg = config_mod.dataclasses.replace(cfg, run=config_mod.dataclasses.replace(cfg.run, seed=args.seed))
    except config_mod.ConfigError as e:
        parser.error(str(e))
    jax.config.update("jax_enable_x64", cfg.scenario.precision == "float64")
    try:
        cfg_label = str(args.config.resolve().relative_to(Path.cwd()))
    except ValueError:
        cfg_label = str(args.config)
    summary = run(cfg, args.out, _tqdm_progress(), config_path=cfg_label)
    a = summary["alpha"]
    print(f"alpha* grid = {a['alpha_star_grid']:.3f}; GD = {', '.join(f'{x:.3f}' for x in a['alpha_star_gd'])}")
    for name in CONTROLLERS:
        s = summary["controllers"][name]
        rm = [s["joints"][j]["rmse_deg"] for j in model.JOINTS[:3]]
        print(f"{name:7s} RMSE hip/knee/ankle (deg): {rm[0]:.2f} / {rm[1]:.2f} / {rm[2]:.2f}   J = {s['J']:.4f}")
    print(f"wrote {args.out}/ in {summary['wall_time_s']['total_with_outputs_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
