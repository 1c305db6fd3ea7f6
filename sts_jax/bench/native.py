"""The native MuJoCo baselines the package's rollouts are compared with.

(a) A Python loop over ``mujoco.mj_step`` with a numpy implementation of the same Hybrid law
(:func:`native_closed_loop`), checked to reproduce the package's trajectory; (b) ``mujoco.rollout`` replaying
the package's torques open loop at each batch size on as many threads as cores (:func:`native_rollout`).
Both run on the detailed model (the MJCF as written) and the fused one (what the JAX backends integrate).
:func:`ratios`: package steps/s over each baseline's. Times are wall clock in s, angles in rad, torques in N m.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from sts_jax.bench.budget import measured
from sts_jax.bench.measure import Echo, say
from sts_jax.bench.problem import BenchConfig, Problem


def native_model(problem: Problem, which: str = "detailed") -> Any:
    """A native ``MjModel`` with the scenario's plant parameters.

    Joint damping, armature and torque limits are written in; the wearer must be the MJCF's own (the body
    masses and inertias are then the model's).

    Args:
        problem: The problem.
        which: ``"detailed"``: the MJCF as written (``plant.mj_model``); ``"fused"``: with welded bodies merged
            (``plant.sim_model``, what the backends integrate).

    Returns:
        A copy of the model, its timestep the problem's.

    Raises:
        ValueError: The wearer is not the MJCF's own (nominal mass and stature).
    """
    import copy

    plant, p = problem.scenario.plant, problem.scenario.plant_params
    if not (
        np.isclose(float(p.body_mass), plant.nominal_mass)
        and np.isclose(float(p.height_scale), 1.0)
        and np.allclose(np.asarray(p.segment_mass_scale), 1.0)
    ):
        raise ValueError("the native baselines need the MJCF's own wearer (nominal mass and stature)")
    m = copy.copy(plant.mj_model if which == "detailed" else plant.sim_model)
    j = plant.joints
    lim = np.asarray(p.torque_limit, float)
    m.dof_damping[j.qvel] = np.asarray(p.joint_damping, float)
    m.dof_armature[j.qvel] = np.asarray(p.armature, float)
    m.actuator_ctrlrange[j.actuator] = np.stack([-lim, lim], -1)
    m.opt.timestep = problem.dt
    return m


def _numpy_gains(problem: Problem) -> dict[str, np.ndarray]:
    b = problem.base
    return {
        "alpha": np.asarray(b.alpha, float),
        "kp": np.asarray(b.pid.kp, float),
        "ki": np.asarray(b.pid.ki, float),
        "kd": np.asarray(b.pid.kd, float),
        "K": np.asarray(b.lqr.K, float),
        "u_op": np.asarray(b.lqr.u_op, float),
        "lim": np.asarray(problem.scenario.plant_params.torque_limit, float),
    }


def native_closed_loop(
    model: Any, joints: Any, gains: dict[str, np.ndarray], q_ref: np.ndarray, qd_ref: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Hybrid law in numpy around ``mujoco.mj_step``.

    The law is :func:`sts_jax.controllers.pid_lqr.hybrid`'s: tau = alpha (u_op - K (x - x_ref)) + (1 - alpha) (Kp e +
    Ki int e + Kd e'), the integrator held while the command is beyond its limit with the error of the same
    sign (conditional integration), then clipped to the torque limits.

    Args:
        model: The ``MjModel`` (:func:`native_model`).
        joints: The plant's joint map (qpos, qvel, actuator indices and signs).
        gains: alpha, kp, ki, kd, K, u_op and the torque limit lim (N m), as numpy arrays.
        q_ref: Reference angles (N, 6), rad.
        qd_ref: Reference angular velocities (N, 6), rad/s.
        dt: The control step, s.

    Returns:
        (q, qd, tau), (N, 6) each, in rad, rad/s and N m, recorded as the package does (the state before each
        step and the torque applied over it).
    """
    import mujoco

    n = q_ref.shape[0]
    qi, vi, ai, sg = joints.qpos, joints.qvel, joints.actuator, joints.sign
    a, kp, ki, kd, K, u_op, lim = (gains[k] for k in ("alpha", "kp", "ki", "kd", "K", "u_op", "lim"))
    d = mujoco.MjData(model)
    d.qpos[qi], d.qvel[vi] = q_ref[0] * sg, qd_ref[0] * sg
    integral = np.zeros(len(qi))
    Q, QD, TAU = np.empty((n, len(qi))), np.empty((n, len(qi))), np.empty((n, len(qi)))
    step = mujoco.mj_step
    for k in range(n):
        q, qd = d.qpos[qi] * sg, d.qvel[vi] * sg
        e, de = q_ref[k] - q, qd_ref[k] - qd
        tau_pid = kp * e + ki * integral + kd * de
        tau_lqr = u_op - K @ np.concatenate([q - q_ref[k], qd - qd_ref[k]])
        tau = a * tau_lqr + (1.0 - a) * tau_pid
        winding = (np.abs(tau) > lim) & (e * tau > 0)
        integral = np.where(winding, integral, integral + e * dt)
        tau = np.clip(tau, -lim, lim)
        Q[k], QD[k], TAU[k] = q, qd, tau
        d.ctrl[ai] = tau * sg
        step(model, d)
    return Q, QD, TAU


def native_rollout(
    model: Any, joints: Any, q0: np.ndarray, qd0: np.ndarray, tau: np.ndarray, nthread: int, repeats: int
) -> tuple[np.ndarray, dict[str, Any]]:
    """``mujoco.rollout`` open loop: every lane from (q0, qd0) under its recorded torques.

    Args:
        model: The ``MjModel`` (:func:`native_model`).
        joints: The plant's joint map.
        q0: Initial angles (6,), rad.
        qd0: Initial angular velocities (6,), rad/s.
        tau: Torques (B, N, 6), N m.
        nthread: Threads of the pool.
        repeats: Timed calls after a warm-up call.

    Returns:
        q after each step (B, N, 6), rad, and ``{first_call_s, times_s, median_s, steps_per_s, rollouts_per_s}``.
    """
    import mujoco
    from mujoco import rollout as mj_rollout

    B, n, _ = tau.shape
    qi, vi, ai, sg = joints.qpos, joints.qvel, joints.actuator, joints.sign
    d = mujoco.MjData(model)
    d.qpos[qi], d.qvel[vi] = q0 * sg, qd0 * sg
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    size = mujoco.mj_stateSize(model, spec)
    s0 = np.empty(size)
    mujoco.mj_getState(model, d, s0, spec)
    init = np.ascontiguousarray(np.tile(s0, (B, 1)))
    ctrl = np.zeros((B, n, model.nu))
    ctrl[:, :, ai] = tau * sg
    ctrl = np.ascontiguousarray(ctrl)
    state = np.empty((B, n, size))
    times = []
    with mj_rollout.Rollout(nthread=nthread) as pool:
        datas = [mujoco.MjData(model) for _ in range(max(nthread, 1))]
        t0 = time.perf_counter()
        pool.rollout(model, datas, init, ctrl, nstep=n, state=state)
        first = time.perf_counter() - t0
        for _ in range(repeats):
            t0 = time.perf_counter()
            pool.rollout(model, datas, init, ctrl, nstep=n, state=state)
            times.append(time.perf_counter() - t0)
    off = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    q_after = state[:, :, off + qi] * sg
    med = statistics.median(times)
    return q_after, {
        "first_call_s": first,
        "times_s": times,
        "median_s": med,
        "steps_per_s": B * n / med,
        "rollouts_per_s": B / med,
    }


def bench_native(
    problem: Problem, cfg: BenchConfig, kept: dict[str, dict[int, Any]], echo: Echo = None
) -> dict[str, Any]:
    """The two native baselines on the detailed and the fused model, each checked against the package.

    Args:
        problem: The problem.
        cfg: Batch sizes, repeats, threads.
        kept: The package's rollouts (numpy), ``{backend: {B: Rollout}}`` from
            :func:`sts_jax.bench.measure.bench_throughput`: the first backend's at every B of the full path,
            every one's at B = 1.
        echo: Progress lines.

    Returns:
        ``{law, models, replayed_backend, nthread, "detailed" | "fused": {"python_loop": {first_call_s, times_s,
        median_s, steps_per_s, max_abs_dq_rad: {backend}, max_abs_dtau_Nm: {backend}}, "mujoco_rollout":
        {function, str(B): {..., max_abs_dq_rad}}}}``.
    """
    # The Python loop runs as long as the package's B = 1 rollout it is checked against (BenchConfig.steps_at).
    one = kept.get(problem.design_backend, {}).get(1)
    n_loop = int(problem.trajectory.q.shape[0]) if one is None else int(one.q.shape[1])
    full = problem.scenario.trajectory
    ref_q, ref_qd = (np.asarray(x, float)[:n_loop] for x in (full.q, full.qd))
    joints = problem.scenario.plant.joints
    gains = _numpy_gains(problem)
    first = problem.design_backend
    out: dict[str, Any] = {
        "law": "numpy Hybrid (PID with conditional-integration anti-windup, LQR u_op - K (x - x_ref), blend, clip)",
        "models": {
            "detailed": "plant.mj_model (the MJCF as written)",
            "fused": "plant.sim_model (welded bodies fused: what the JAX backends integrate)",
        },
        "replayed_backend": first,
        "nthread": cfg.native_threads,
    }
    for which in ("detailed", "fused"):
        m = native_model(problem, which)
        say(echo, f"native: python loop, {which} model")
        times, Q, TAU = [], None, None
        for _ in range(cfg.repeats + 1):  # the first run is the warm-up
            t0 = time.perf_counter()
            Q, _, TAU = native_closed_loop(m, joints, gains, ref_q, ref_qd, problem.dt)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times[1:])
        assert Q is not None and TAU is not None
        loop: dict[str, Any] = {
            "first_call_s": times[0],
            "times_s": times[1:],
            "median_s": med,
            "steps": int(ref_q.shape[0]),
            "steps_per_s": ref_q.shape[0] / med,
            "max_abs_dq_rad": {},
            "max_abs_dtau_Nm": {},
        }
        for backend, ros in kept.items():
            if 1 in ros and ros[1].q.shape[1] == Q.shape[0]:
                loop["max_abs_dq_rad"][backend] = float(np.max(np.abs(ros[1].q[0] - Q)))
                loop["max_abs_dtau_Nm"][backend] = float(np.max(np.abs(ros[1].tau[0] - TAU)))
        roll: dict[str, Any] = {"function": "mujoco.rollout.Rollout(nthread).rollout, mjSTATE_FULLPHYSICS"}
        for B in sorted(kept.get(first, {})):
            say(echo, f"native: mujoco.rollout, {which} model, B={B}")
            ro = kept[first][B]
            n = ro.tau.shape[1]  # this batch's own rollout length (BenchConfig.steps_at)
            q_after, t = native_rollout(
                m, joints, ref_q[0], ref_qd[0], np.asarray(ro.tau, float), cfg.native_threads, cfg.repeats
            )
            # the package records the state before each step: its q[k + 1] is the state after step k
            t["max_abs_dq_rad"] = float(np.max(np.abs(q_after[:, :-1] - ro.q[:, 1:])))
            t["steps"] = n
            roll[str(B)] = t
        out[which] = {"python_loop": loop, "mujoco_rollout": roll}
    return out


def ratios(throughput: dict[str, Any], native: dict[str, Any], batches: Sequence[int]) -> dict[str, Any]:
    """Package steps/s over each native baseline's, per backend and B (> 1: the package is faster).

    Args:
        throughput: :func:`sts_jax.bench.measure.bench_throughput`'s first result.
        native: :func:`bench_native`'s result.
        batches: The batch sizes.

    Returns:
        ``{"note", backend: {str(B): {vs_python_loop_detailed, vs_mujoco_rollout_detailed, ..._fused}}}``
        (dimensionless), for the batches both sides measured.
    """
    out: dict[str, Any] = {
        "note": "package steps/s over the baseline's steps/s at the same B (the Python loop is "
        "serial: its steps/s at any B is its B = 1 figure)"
    }
    for backend, per_b in throughput.items():
        out[backend] = {}
        for B in batches:
            entry = per_b.get(str(B))
            if not measured(entry) or not measured(native):
                continue
            s = entry["steps_per_s"]
            row = {}
            for which in ("detailed", "fused"):
                roll = native[which]["mujoco_rollout"].get(str(B))
                row[f"vs_python_loop_{which}"] = s / native[which]["python_loop"]["steps_per_s"]
                row[f"vs_mujoco_rollout_{which}"] = s / roll["steps_per_s"] if roll else None
            out[backend][str(B)] = row
    return out
