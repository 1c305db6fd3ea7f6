"""The float32-vs-float64 drift of the benchmark's B = 1 rollout.

x64 is chosen per process before any array exists, so the other precision runs in a subprocess
(``python -m sts_jax.bench --drift-worker PATH``, :func:`drift_worker`) that writes :func:`drift_run`'s arrays
to an ``.npz``; :func:`bench_drift` compares the two: max |q32 - q64| (deg) and the difference in J.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sts_jax.bench.measure import Echo, say
from sts_jax.bench.problem import BenchConfig, Problem, rollout, setup


def drift_run(problem: Problem, backend: str, gains: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, Any]:
    """The B = 1 rollout at alpha in this process's precision.

    Args:
        problem: The problem (its precision is this process's).
        backend: One of ``problem.sims``.
        gains: (K, u_op) of another design: also run the rollout with those LQR gains instead (suffix
            ``_given``), rounded to this precision.

    Returns:
        numpy arrays: q (rad, per step), J, rmse_total (rad), effort (N^2 m^2 s), diverged, the LQR gain K and
        u_op (N m) of this precision's own design, dtype; with ``gains`` also q_given, J_given, diverged_given.
    """
    from sts_jax.loop.rollout import composite_cost

    def f(params):
        ro = rollout(problem, backend, params)
        return ro.q, composite_cost(ro, problem.w1, problem.w2), ro.rmse_total, ro.effort, ro.diverged

    g = jax.jit(f)
    base = problem.base
    dtype = base.lqr.K.dtype
    q, J, rmse, effort, div = g(base)
    out = {
        "q": np.asarray(q, float),
        "J": np.asarray(J, float),
        "rmse_total": np.asarray(rmse, float),
        "effort": np.asarray(effort, float),
        "diverged": np.asarray(div),
        "K": np.asarray(base.lqr.K, float),
        "u_op": np.asarray(base.lqr.u_op, float),
        "dtype": np.asarray(str(q.dtype)),
    }
    if gains is not None:
        lqr = base.lqr._replace(K=jnp.asarray(gains[0], dtype), u_op=jnp.asarray(gains[1], dtype))
        q, J, rmse, effort, div = g(base._replace(lqr=lqr))
        out.update(q_given=np.asarray(q, float), J_given=np.asarray(J, float), diverged_given=np.asarray(div))
    return out


def drift_worker(path: str, cfg: BenchConfig, gains_path: str | None = None) -> int:
    """The subprocess side of :func:`bench_drift` (``--drift-worker``): :func:`drift_run` saved to ``path``.

    Args:
        path: The ``.npz`` file to write.
        cfg: The configuration in the subprocess's precision (already switched).
        gains_path: An ``.npz`` with K and u_op of the other precision's design, or ``None``.

    Returns:
        The exit status (0).
    """
    problem = setup(cfg)
    gains = None
    if gains_path:
        with np.load(gains_path) as z:
            gains = (z["K"], z["u_op"])
    np.savez(path, **drift_run(problem, problem.design_backend, gains))
    return 0


def _run_drift_worker(cfg: BenchConfig, dtype: str, backend: str, gains: dict[str, Any] | None) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "drift.npz")
        cmd = [
            sys.executable,
            "-m",
            "sts_jax.bench",
            "--drift-worker",
            path,
            "--dtype",
            dtype,
            "--steps",
            str(cfg.steps),
            "--backends",
            backend,
            "--alpha",
            repr(cfg.alpha),
        ]
        if gains is not None:
            gpath = os.path.join(tmp, "gains.npz")
            np.savez(gpath, K=gains["K"], u_op=gains["u_op"])
            cmd += ["--drift-gains", gpath]
        env = dict(os.environ, XLA_PYTHON_CLIENT_PREALLOCATE="false")  # this process may hold the accelerator
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"drift worker failed ({proc.returncode}): {proc.stderr[-2000:]}")
        with np.load(path) as z:
            return {k: z[k] for k in z.files}


def bench_drift(problem: Problem, cfg: BenchConfig, echo: Echo = None) -> dict[str, Any]:
    """float32 vs float64 on the B = 1 rollout: this process's precision here, the other in a subprocess
    (``python -m sts_jax.bench --drift-worker``) that switches x64 before creating any array.

    ``own_design``: each precision runs the whole pipeline (linearisation, Riccati, rollout) in that precision.
    ``same_gains``: the float32 rollout with the float64 design's LQR gains (rounded to float32): the drift of
    the simulation and the law alone.

    Args:
        problem: The problem in this process's precision.
        cfg: Its configuration (steps, alpha, dtype).
        echo: Progress lines.

    Returns:
        ``{backend, alpha, steps, how, float64, float32: {dtype, J, rmse_total_deg, effort_N2m2s, diverged},
        K_max_rel_diff, own_design, same_gains: {max_abs_dq_deg, final_abs_dq_deg, J_float32, J_abs_diff,
        J_rel_diff}, wall_s}`` with own_design's keys repeated at the top level (angles in degrees).
    """
    backend = problem.design_backend
    other = "float32" if cfg.dtype == "float64" else "float64"
    say(echo, f"drift: {backend} {cfg.dtype} here, {other} in a subprocess")
    t0 = time.perf_counter()
    if cfg.dtype == "float64":
        r64 = drift_run(problem, backend)
        r32 = _run_drift_worker(cfg, other, backend, r64)
    else:
        r64 = _run_drift_worker(cfg, other, backend, None)
        r32 = drift_run(problem, backend, (r64["K"], r64["u_op"]))
    q32_same, J32_same, div_same = r32["q_given"], float(r32["J_given"]), bool(r32["diverged_given"])
    wall = time.perf_counter() - t0

    def side(r):
        return {
            "dtype": str(r["dtype"]),
            "J": float(r["J"]),
            "rmse_total_deg": float(np.rad2deg(r["rmse_total"])),
            "effort_N2m2s": float(r["effort"]),
            "diverged": bool(r["diverged"]),
        }

    def diff(q32, J32):
        J64 = float(r64["J"])
        return {
            "max_abs_dq_deg": float(np.rad2deg(np.max(np.abs(q32 - r64["q"])))),
            "final_abs_dq_deg": float(np.rad2deg(np.max(np.abs(q32[-1] - r64["q"][-1])))),
            "J_float32": J32,
            "J_abs_diff": abs(J32 - J64),
            "J_rel_diff": abs(J32 - J64) / abs(J64) if J64 else None,
        }

    own = diff(r32["q"], float(r32["J"]))
    return {
        "backend": backend,
        "alpha": cfg.alpha,
        "steps": cfg.steps,
        "how": f"{cfg.dtype} in this process, {other} in a subprocess (x64 switched before any array)",
        "float64": side(r64),
        "float32": side(r32),
        **own,
        "K_max_rel_diff": float(np.max(np.abs(r32["K"] - r64["K"])) / np.max(np.abs(r64["K"]))),
        "own_design": own,
        "same_gains": {**diff(q32_same, J32_same), "diverged": div_same},
        "wall_s": wall,
    }
