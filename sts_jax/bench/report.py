"""The benchmark's results: :func:`run` every section into one JSON document (:data:`SCHEMA`), with its
per-section compile and execute times (:func:`stage_times`) and the measurements it did not make
(:func:`marks`); :func:`sts_jax.bench.table.format_table` prints it.

The document records the machine (:func:`machine_info`) and the versions (:func:`versions`) beside the numbers,
and goes by default to ``results/bench/<device kind or host>_<dtype>.json`` (:func:`default_out`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import importlib.metadata
import os
import platform
import re
import socket
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from sts_jax.bench.budget import FAILED, NOT_MEASURED, Deadline, Session, plan
from sts_jax.bench.drift import bench_drift
from sts_jax.bench.ensemble_cost import bench_ensemble, ensemble_backends
from sts_jax.bench.measure import (
    Echo,
    bench_gradients,
    bench_throughput,
    bench_throughput_reduced,
    device_memory,
    memory_summary,
)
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
    """Run the sections ``cfg`` asks for, in its order, writing the JSON after every measurement (atomically,
    :func:`sts_jax.report.tables.write_json`), so a run stopped by its deadline or from outside leaves what it
    measured; what it did not is marked (:mod:`sts_jax.bench.budget`).

    Args:
        cfg: What to measure; this process's ``jax_enable_x64`` must match ``cfg.dtype``.
        out: The JSON file (``None``: :func:`default_out`; ``""``: no file).
        echo: Progress lines.

    Returns:
        The results (times in s, memory in bytes, rates per s; a measurement not made: its mark, a string)::

            {"schema", "created", "tiny", "config": {...}, "machine": {...}, "versions": {...}, "dtype", "batches",
             "problem": {model, controller, alpha, steps, dt_s, backends, skipped_backends, lqr_design_backend,
                         pid, lqr_weights, K},
             "throughput": {backend: {B: {rollouts_per_s, steps_per_s, steps, median_s, times_s, first_call_s,
                                          trace_lower_s, compile_s, compile_total_s, memory, bytes_per_rollout,
                                          temp_bytes_per_rollout, diverged_lanes, J, alpha_min, alpha_max}}},
             "throughput_reduced": {backend: {B: {the same keys}}},
             "gradients": {backend: {"B1" | "B<n>": {J_alpha, alpha_reverse, alpha_reverse_checkpoint,
                           alpha_forward_mode, J_gains, gains_reverse, gains_forward, gains_jvp: <timing as above>,
                           ratios_to_forward, agreement, values, n_params_gains}}},
             "memory": {backend: {"B1": {forward, reverse, reverse_checkpoint, ...: {bytes_per_rollout, ...}}}},
             "native": {"detailed" | "fused": {"python_loop": {steps_per_s, max_abs_dq_rad: {backend}, ...},
                                                "mujoco_rollout": {B: {steps_per_s, max_abs_dq_rad, ...}}}},
             "ratios": {backend: {B: {vs_python_loop_detailed, vs_mujoco_rollout_detailed, ..._fused}}},
             "ensemble": {backend: {"N<members>": {sample_s, first_call_s, compile_s, warm_s, evaluation_warm_s,
                                                   cold_total_s, outcomes, ...}}},
             "drift": {backend, how, float64: {J, ...}, float32: {J, ...}, K_max_rel_diff,
                       own_design | same_gains: {max_abs_dq_deg, final_abs_dq_deg, J_float32, J_abs_diff, J_rel_diff},
                       (own_design's keys repeated at the top level)} | null,
             "device_memory": {section: jax.Device.memory_stats() after it} (accelerators only),
             "stage_times_s": {section: {wall_s, compile_s, execute_s}}, "wall_time_s": {...},
             "finished": the run reached its end (False in a file of a run stopped from outside),
             "not_measured": how many planned measurements hold a mark instead of a result}
    """
    from sts_jax.report import tables as report

    deadline = Deadline(cfg.deadline_s)
    path = None if out == "" else (Path(out) if out is not None else default_out(cfg.dtype))
    res: dict[str, Any] = {}

    def save() -> None:
        if path is not None:
            res["wall_time_s"]["total"] = deadline.elapsed
            res["not_measured"] = len(marks(res))
            res["out"] = str(report.write_json(path, res))

    session = Session(deadline, save, cfg.keep_going)
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    problem = setup(cfg)
    wall["setup"] = time.perf_counter() - t0
    b = problem.base
    res.update(
        {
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
                "steps_at": {str(k): v for k, v in cfg.steps_at},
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
            "gradients": {},
            "memory": {},
            "throughput": {},
            "throughput_reduced": {},
            "native": None,
            "ratios": {},
            "ensemble": {},
            "drift": None,
            "wall_time_s": wall,
            "finished": False,
        }
    )
    _plan_document(res, problem, cfg)  # what will run, marked up front: a stopped run leaves the marks
    kept: dict[str, dict[int, Any]] = {}
    mem_after: dict[str, Any] = {}
    save()
    for section in cfg.sections:
        if not cfg.runs(section):
            continue
        t0 = time.perf_counter()
        if section == "gradients":
            grads = res["gradients"]
            for backend in problem.sims:
                for key in _grad_keys(cfg):
                    grads[backend][key] = {}
                    bench_gradients(problem, cfg, backend, int(key[1:]), echo, session, grads[backend][key])
            res["memory"] = memory_summary(grads)
        elif section == "throughput":
            _, kept = bench_throughput(problem, cfg, echo, session, res["throughput"])
            bench_throughput_reduced(problem, cfg, echo, session, res["throughput_reduced"])
        elif section == "native":
            if kept:

                def native(kept: dict[str, dict[int, Any]] = kept) -> dict[str, Any]:
                    return bench_native(problem, cfg, kept, echo)

                session.attempt(res, "native", native)
                res["ratios"] = ratios(res["throughput"], res["native"], cfg.full_batches())
            else:
                res["native"] = "not measured: needs the throughput section's full records (none kept)"
        elif section == "ensemble":
            bench_ensemble(problem, cfg, echo, session, res["ensemble"])
        elif section == "drift":
            session.attempt(res, "drift", lambda: bench_drift(problem, cfg, echo))
        wall[section] = time.perf_counter() - t0
        stats = device_memory()
        if stats is not None:
            mem_after[section] = stats
            res["device_memory"] = mem_after
        res["stage_times_s"] = stage_times(res)
        save()
    wall["total"] = deadline.elapsed
    res["stage_times_s"] = stage_times(res)
    res["finished"] = True
    save()
    return res


def marks(res: dict[str, Any]) -> list[tuple[str, str]]:
    """Every planned measurement of a results document that holds a mark instead of a result.

    Args:
        res: :func:`run`'s results (or the JSON document read back).

    Returns:
        ``[(where, mark)]``, ``where`` a slash-separated path into the document (e.g. ``"throughput/mjx/1"``).
    """
    found: list[tuple[str, str]] = []

    def walk(node: Any, where: str) -> None:
        if isinstance(node, str) and node.startswith(("not measured", FAILED)):
            found.append((where, node))
        elif isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{where}/{k}")

    for section in ("throughput", "throughput_reduced", "gradients", "native", "ensemble", "drift"):
        walk(res.get(section), section)
    return found


def _grad_keys(cfg: BenchConfig) -> list[str]:
    return [f"B{B}" for B in sorted({1, cfg.grad_batch} - {0})]


def _plan_document(res: dict[str, Any], problem: Any, cfg: BenchConfig) -> None:
    """Mark every measurement the run will try :data:`~sts_jax.bench.budget.NOT_MEASURED` (in place)."""
    if cfg.runs("gradients"):
        for backend in problem.sims:
            plan(res["gradients"].setdefault(backend, {}), _grad_keys(cfg))
    if cfg.runs("throughput"):
        for key, batches in (("throughput", cfg.full_batches()), ("throughput_reduced", cfg.reduced_batches())):
            for backend in problem.sims:
                plan(res[key].setdefault(backend, {}), [str(B) for B in batches])
    if cfg.runs("ensemble"):
        for backend in ensemble_backends(problem, cfg):
            plan(res["ensemble"].setdefault(backend, {}), [f"N{n}" for n in cfg.ensemble_sizes])
    for section in ("native", "drift"):
        if cfg.runs(section):
            res[section] = NOT_MEASURED


def _timings(section: Any) -> list[dict[str, Any]]:
    """Every timing of :func:`~sts_jax.bench.measure.time_compiled` (a dict with ``compile_total_s``) or of the
    ensemble section (``sample_s``) nested in ``section``."""
    if not isinstance(section, dict):
        return []
    if "compile_total_s" in section or "sample_s" in section:
        return [section]
    return [t for v in section.values() for t in _timings(v)]


def stage_times(res: dict[str, Any]) -> dict[str, dict[str, float | None]]:
    """Compile and execute time of each section that has run, from its measurements.

    Compile: ``trace_lower_s + compile_s`` of each ahead-of-time compile (the ensemble: ``compile_s`` =
    first call - warm call, and the members' sampling, its compile included, counted as execute). Execute:
    the warm-up and timed calls. The rest of a section's wall time (building functions, host transfers,
    checks) is ``other_s``. Setup, native and drift are not split (``compile_s`` None).

    Args:
        res: :func:`run`'s results, as far as they go.

    Returns:
        ``{section: {wall_s, compile_s, execute_s, other_s}}`` in s.
    """
    wall = res.get("wall_time_s", {})
    parts = {
        "gradients": [res.get("gradients")],
        "throughput": [res.get("throughput"), res.get("throughput_reduced")],
        "ensemble": [res.get("ensemble")],
    }
    out: dict[str, dict[str, float | None]] = {}
    for section, w in wall.items():
        if section == "total":
            continue
        if section not in parts:
            out[section] = {"wall_s": w, "compile_s": None, "execute_s": None, "other_s": None}
            continue
        comp = ex = 0.0
        for t in (t for part in parts[section] for t in _timings(part)):
            if "sample_s" in t:
                comp += t["compile_s"]
                warm = sum(sum(v) for v in t["warm_times_s"].values())
                ex += t["sample_s"] + t["first_call_s"] - t["compile_s"] + warm
            else:
                comp += t["compile_total_s"]
                ex += t["first_call_s"] + sum(t["times_s"])
        out[section] = {"wall_s": w, "compile_s": comp, "execute_s": ex, "other_s": max(w - comp - ex, 0.0)}
    return out
