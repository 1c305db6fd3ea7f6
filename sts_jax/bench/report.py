"""The benchmark's results: :func:`run` every section into one JSON document (:data:`SCHEMA`), and
:func:`format_table` to print it.

The document records the machine (:func:`machine_info`) and the versions (:func:`versions`) beside the numbers,
and goes by default to ``results/bench/<device kind or host>_<dtype>.json`` (:func:`default_out`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import importlib.metadata
import math
import os
import platform
import re
import socket
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np

from sts_jax.bench.drift import bench_drift
from sts_jax.bench.measure import Echo, bench_gradients, bench_throughput, memory_summary
from sts_jax.bench.native import bench_native, ratios
from sts_jax.bench.problem import BenchConfig, setup, usable_cpus

SCHEMA = "sts_jax.bench/1"
"""Identifies the JSON layout written by :func:`run`."""


# ---- the document ---------------------------------------------------------------------------------------


def _version(pkg: str) -> str | None:
    try:
        return importlib.metadata.version(pkg)
    except importlib.metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str | None:
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or None


def machine_info() -> dict[str, Any]:
    """:func:`sts_jax.studies.alpha_summary.machine` plus host, CPU model, cores, accelerator kind and count."""
    from sts_jax.studies import alpha_summary as summary

    dev = jax.devices()[0]
    return {
        **summary.machine(),
        "hostname": socket.gethostname(),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_affinity": usable_cpus(),
        "device_kind": dev.device_kind,
        "device_platform": dev.platform,
        "device_count": jax.device_count(),
        # a persistent compilation cache would turn compile times into cache reads: say if one is on
        "jax_compilation_cache_dir": getattr(jax.config, "jax_compilation_cache_dir", None) or None,
    }


def versions() -> dict[str, Any]:
    """The versions of Python, sts_jax, jax, jaxlib, mujoco, mujoco-mjx and numpy (``None``: not installed)."""
    import sts_jax

    return {
        "python": platform.python_version(),
        "sts_jax": sts_jax.__version__,
        **{k: _version(k) for k in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy")},
    }


def default_out(dtype: str) -> Path:
    """``results/bench/<device kind, or the host name on CPU>_<dtype>.json``."""
    dev = jax.devices()[0]
    name = socket.gethostname() if dev.platform == "cpu" else dev.device_kind
    return Path("results") / "bench" / f"{re.sub(r'[^a-z0-9]+', '-', name.lower()).strip('-') or 'host'}_{dtype}.json"


def run(cfg: BenchConfig, out: str | os.PathLike | None = None, echo: Echo = None) -> dict[str, Any]:
    """Run every section and write the JSON (atomically, :func:`sts_jax.report.tables.write_json`).

    Args:
        cfg: What to measure; this process's ``jax_enable_x64`` must match ``cfg.dtype``.
        out: The JSON file (``None``: :func:`default_out`; ``""``: no file).
        echo: Progress lines.

    Returns:
        The results (times in s, memory in bytes, rates per s)::

            {"schema", "created", "tiny", "config": {...}, "machine": {...}, "versions": {...}, "dtype", "batches",
             "problem": {model, controller, alpha, steps, dt_s, backends, skipped_backends, lqr_design_backend,
                         pid, lqr_weights, K},
             "throughput": {backend: {B: {rollouts_per_s, steps_per_s, median_s, times_s, first_call_s,
                                          trace_lower_s, compile_s, compile_total_s, memory, bytes_per_rollout,
                                          diverged_lanes, alpha_min, alpha_max}}},
             "gradients": {backend: {"B1" | "B<n>": {J_alpha, alpha_reverse, alpha_reverse_checkpoint,
                           alpha_forward_mode, J_gains, gains_reverse, gains_jvp: <timing as above>,
                           ratios_to_forward, agreement, values, n_params_gains}}},
             "memory": {backend: {"B1": {forward, reverse, reverse_checkpoint, ...: {bytes_per_rollout, ...}}}},
             "native": {"detailed" | "fused": {"python_loop": {steps_per_s, max_abs_dq_rad: {backend}, ...},
                                                "mujoco_rollout": {B: {steps_per_s, max_abs_dq_rad, ...}}}},
             "ratios": {backend: {B: {vs_python_loop_detailed, vs_mujoco_rollout_detailed, ..._fused}}},
             "drift": {backend, how, float64: {J, ...}, float32: {J, ...}, K_max_rel_diff,
                       own_design | same_gains: {max_abs_dq_deg, final_abs_dq_deg, J_float32, J_abs_diff, J_rel_diff},
                       (own_design's keys repeated at the top level)} | null,
             "wall_time_s": {...}}
    """
    from sts_jax.report import tables as report

    t_start = time.perf_counter()
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    problem = setup(cfg)
    wall["setup"] = time.perf_counter() - t0
    b = problem.base
    res: dict[str, Any] = {
        "schema": SCHEMA,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "tiny": cfg.tiny,
        "config": dataclasses.asdict(cfg),
        "machine": machine_info(),
        "versions": versions(),
        "dtype": cfg.dtype,
        "batches": list(cfg.batches),
        "problem": {
            "model": problem.scenario.plant.name,
            "controller": "Hybrid",
            "alpha": cfg.alpha,
            "steps": cfg.steps,
            "dt_s": problem.dt,
            "duration_s": cfg.steps * problem.dt,
            "backends": list(problem.sims),
            "skipped_backends": problem.skipped,
            "lqr_design_backend": problem.design_backend,
            "pid": "presets.paper_pid('hybrid_pid')",
            "lqr_weights": "presets.paper_lqr_weights()",
            "kp": np.asarray(b.pid.kp).tolist(),
            "ki": np.asarray(b.pid.ki).tolist(),
            "kd": np.asarray(b.pid.kd).tolist(),
            "K": np.asarray(b.lqr.K).tolist(),
            "u_op": np.asarray(b.lqr.u_op).tolist(),
            "w1": problem.w1,
            "w2": problem.w2,
        },
    }
    t0 = time.perf_counter()
    grads: dict[str, Any] = {}
    for backend in problem.sims if cfg.gradients else ():  # first: throughput outputs would hold memory
        grads[backend] = {}
        for B in sorted({1, cfg.grad_batch} - {0}):
            grads[backend][f"B{B}"] = bench_gradients(problem, cfg, backend, B, echo)
    res["gradients"] = grads
    res["memory"] = memory_summary(grads)
    wall["gradients"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    res["throughput"], kept = bench_throughput(problem, cfg, echo)
    wall["throughput"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    res["native"] = bench_native(problem, cfg, kept, echo)
    res["ratios"] = ratios(res["throughput"], res["native"], cfg.batches)
    wall["native"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    res["drift"] = bench_drift(problem, cfg, echo) if cfg.drift else None
    wall["drift"] = time.perf_counter() - t0
    wall["total"] = time.perf_counter() - t_start
    res["wall_time_s"] = wall
    if out != "":
        path = Path(out) if out is not None else default_out(cfg.dtype)
        res["out"] = str(report.write_json(path, res))
    return res


# ---- the table ------------------------------------------------------------------------------------------------


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return format(x, spec)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    w = [max(len(str(c)) for c in col) for col in zip(header, *rows)]

    def line(r: Sequence[str]) -> str:
        return "  ".join(str(c).rjust(n) if i else str(c).ljust(n) for i, (c, n) in enumerate(zip(r, w)))

    return [line(header), "  ".join("-" * n for n in w), *(line(r) for r in rows)]


def format_table(res: dict[str, Any]) -> str:
    """The results as aligned text.

    Args:
        res: :func:`run`'s results (or the JSON document read back).

    Returns:
        The five sections' tables and the wall time, newline-separated (rates per s, times in ms or s, MB).
    """
    m, p, nat = res["machine"], res["problem"], res["native"]
    MB = 2.0**20
    lines = [
        f"sts_jax benchmark: {p['model']}, Hybrid alpha={p['alpha']}, {p['steps']} steps at "
        f"{1 / p['dt_s']:.0f} Hz, {res['dtype']}{' (tiny)' if res['tiny'] else ''}",
        f"machine: {m['device_kind']} ({m['device_platform']}), CPU {m['cpu_model']}, {m['cpu_affinity']} cores; "
        f"jax {res['versions']['jax']}, mujoco {res['versions']['mujoco']}, "
        f"mujoco-mjx {res['versions']['mujoco-mjx']}",
        f"backends: {', '.join(p['backends'])}"
        + "".join(f"; skipped {k} ({v})" for k, v in p["skipped_backends"].items()),
    ]
    if m.get("jax_compilation_cache_dir"):
        lines.append(f"NOTE: persistent compilation cache {m['jax_compilation_cache_dir']}: compile times may be reads")
    lines.append("")
    lines.append(
        f"1. Closed-loop rollouts (median of {res['config']['repeats']}, after a warm-up; x = package "
        "steps/s over the native baseline's, detailed / fused model)"
    )
    rows = []
    for backend, per_b in res["throughput"].items():
        for B, t in per_b.items():
            r = res["ratios"][backend][B]
            rows.append(
                [
                    backend,
                    B,
                    _fmt(t["rollouts_per_s"]),
                    _fmt(t["steps_per_s"]),
                    _fmt(t["compile_total_s"]),
                    _fmt(t["bytes_per_rollout"] / MB if t["bytes_per_rollout"] else None),
                    f"{_fmt(r['vs_python_loop_detailed'])} / {_fmt(r['vs_python_loop_fused'])}",
                    f"{_fmt(r['vs_mujoco_rollout_detailed'])} / {_fmt(r['vs_mujoco_rollout_fused'])}",
                ]
            )
    lines += _table(
        ["backend", "B", "rollouts/s", "steps/s", "compile s", "MB/rollout", "x python loop", "x mujoco.rollout"], rows
    )
    lines += [
        "",
        "2./3. Gradients: time over J's at the same B (alpha: J(alpha); gains: J(37 gains), LQR design "
        "inside); memory per rollout (compiled peak)",
    ]
    rows = []
    for backend, per_b in res["gradients"].items():
        for key, g in per_b.items():
            rt = g["ratios_to_forward"]
            for name in (
                "J_alpha",
                "alpha_reverse",
                "alpha_reverse_checkpoint",
                "alpha_forward_mode",
                "J_gains",
                "gains_reverse",
                "gains_jvp",
            ):
                t = g[name]
                rows.append(
                    [
                        backend,
                        key[1:],
                        name,
                        _fmt(t["median_s"] * 1e3),
                        _fmt(rt.get(name, 1.0)),
                        _fmt(t["compile_total_s"]),
                        _fmt(t["bytes_per_rollout"] / MB if t["bytes_per_rollout"] else None),
                    ]
                )
    lines += _table(["backend", "B", "what", "ms", "x forward", "compile s", "MB/rollout"], rows)
    for backend, per_b in res["gradients"].items():
        for key, g in per_b.items():
            a = g["agreement"]
            lines.append(
                f"  agreement {backend} {key}: max rel diff {a['max_rel_diff']:.2e} (reverse vs forward "
                f"mode {a['alpha_reverse_vs_forward_mode']:.1e}, vs checkpoint "
                f"{a['alpha_reverse_vs_checkpoint']:.1e}, gains grad.v vs jvp "
                f"{a['gains_reverse_dot_v_vs_jvp']:.1e}); "
                f"dJ/dalpha = {g['values']['dJ_dalpha_reverse'][0]:.6g}"
            )
    lines += [
        "",
        f"4. Native baselines (mujoco.rollout on {nat['nthread']} threads, replaying the "
        f"{nat['replayed_backend']} torques)",
    ]
    rows = []
    for which in ("detailed", "fused"):
        lp = nat[which]["python_loop"]
        dq = ", ".join(f"{k} {v:.1e}" for k, v in lp["max_abs_dq_rad"].items())
        rows.append([which, "python loop + mj_step", "1", _fmt(lp["steps_per_s"]), dq])
        for B in res["batches"]:
            r = nat[which]["mujoco_rollout"][str(B)]
            rows.append(
                [
                    which,
                    "mujoco.rollout",
                    str(B),
                    _fmt(r["steps_per_s"]),
                    f"{nat['replayed_backend']} {r['max_abs_dq_rad']:.1e}",
                ]
            )
    lines += _table(["model", "baseline", "B", "steps/s", "max |dq| rad vs package"], rows)
    d = res.get("drift")
    lines.append("")
    if d:
        lines.append(
            f"5. float32 vs float64 ({d['backend']}, B=1, J64 = {d['float64']['J']:.8g}; "
            f"K of the float32 design differs by {d['K_max_rel_diff']:.2g} of max |K|)"
        )
        rows = [
            [
                label,
                _fmt(r["max_abs_dq_deg"]),
                _fmt(r["final_abs_dq_deg"]),
                format(r["J_float32"], ".8g"),
                _fmt(r["J_abs_diff"]),
                _fmt(r["J_rel_diff"]),
            ]
            for label, r in (("own design each", d["own_design"]), ("float64 gains", d["same_gains"]))
        ]
        lines += _table(["float32 run", "max |dq| deg", "final |dq| deg", "J32", "|dJ|", "|dJ|/J64"], rows)
    else:
        lines.append("5. float32 vs float64: not run")
    lines.append(f"wall time {res['wall_time_s']['total']:.1f} s" + (f"; wrote {res['out']}" if "out" in res else ""))
    return "\n".join(lines)
