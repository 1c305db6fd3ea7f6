"""The JAX measurements of the benchmark; each returns plain data (dicts of numbers, lists and strings).

* :func:`time_compiled`: compile ahead of time, warm up, time ``repeats`` calls; :func:`memory_of` the
  compiled executable's bytes.
* :func:`bench_throughput`: closed-loop rollouts/s and steps/s of the vmapped, jitted rollout per backend and
  batch size (lanes differ: alpha = linspace over ``alpha_range``).
* :func:`bench_gradients`: dJ/dalpha by reverse mode, reverse mode with per-step checkpointing and forward
  mode, and dJ/d(all 37 gains) by reverse mode and a jvp, each over the time of J itself; the modes are
  checked to agree (relative differences). :func:`memory_summary`: bytes per rollout of each.

The native MuJoCo baselines are in :mod:`sts_jax.bench.native`, the float32-vs-float64 drift in
:mod:`sts_jax.bench.drift`.

Times are wall clock in s, memory in bytes. Speed is reported, never asserted.
"""

from __future__ import annotations

import contextlib
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeAlias

import jax
import jax.numpy as jnp
import numpy as np

from sts_jax.bench.problem import (
    BenchConfig,
    GainTheta,
    Problem,
    alpha_cost_fn,
    batch_alphas,
    batch_rollout_fn,
    gains_cost_fn,
)

Echo: TypeAlias = Callable[[str], None] | None
"""Where progress lines go (``None``: nowhere)."""


def say(echo: Echo, msg: str) -> None:
    """Pass a progress line ``msg`` to ``echo`` unless it is ``None``."""
    if echo is not None:
        echo(msg)


# ---- timing helpers ---------------------------------------------------------------------------------------


def _device_memory() -> dict[str, int] | None:
    with contextlib.suppress(Exception):
        stats = jax.devices()[0].memory_stats()
        if stats:
            return {k: int(v) for k, v in stats.items() if isinstance(v, (int, np.integer))}
    return None


def memory_of(compiled: Any) -> dict[str, Any] | None:
    """The compiled executable's memory analysis.

    Args:
        compiled: A ``jax.stages.Compiled``.

    Returns:
        Bytes of temp, argument, output, alias, generated code, and ``peak`` = temp + argument + output - alias
        (``xla_peak_memory``: XLA's own figure, as given); ``None`` where the backend gives no analysis.
    """
    try:
        m = compiled.memory_analysis()
    except Exception:  # noqa: BLE001  (not every backend implements it)
        return None
    if m is None:
        return None
    out: dict[str, Any] = {
        k: int(getattr(m, f"{k}_size_in_bytes", 0) or 0)
        for k in ("temp", "argument", "output", "alias", "generated_code")
    }
    # XLA's own peak_memory_in_bytes is kept as given, but on CPU it can be below the temp allocation itself,
    # so the figure used is the sum of the buffers the executable holds at once at most.
    out["peak"] = out["temp"] + out["argument"] + out["output"] - out["alias"]
    out["xla_peak_memory"] = int(getattr(m, "peak_memory_in_bytes", 0) or 0)
    return out


def time_compiled(fn: Callable[..., Any], args: Sequence[Any], repeats: int) -> tuple[Any, dict[str, Any]]:
    """Compile ``fn`` ahead of time on ``args``, call it once (warm-up), then ``repeats`` timed calls.

    Args:
        fn: The function to ``jax.jit``.
        args: Its positional arguments.
        repeats: Timed calls after the warm-up.

    Returns:
        The last output and ``{"trace_lower_s", "compile_s", "compile_total_s", "first_call_s", "times_s",
        "median_s", "memory": memory_of(...), "device_memory": ...}``; times are wall clock in s with the
        outputs waited for (``jax.block_until_ready``); ``device_memory`` (bytes) only where the device counts.
    """
    before = _device_memory()
    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    t3 = time.perf_counter()
    times = []
    for _ in range(repeats):
        s = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - s)
    res: dict[str, Any] = {
        "trace_lower_s": t1 - t0,
        "compile_s": t2 - t1,
        "compile_total_s": t2 - t0,
        "first_call_s": t3 - t2,
        "times_s": times,
        "median_s": statistics.median(times),
        "memory": memory_of(compiled),
    }
    after = _device_memory()
    if before is not None and after is not None and "peak_bytes_in_use" in after:
        rose = after["peak_bytes_in_use"] > before.get("peak_bytes_in_use", 0)
        res["device_memory"] = {
            "bytes_in_use_before": before.get("bytes_in_use"),
            "peak_bytes_after": after["peak_bytes_in_use"],
            "peak_rose": rose,
            # Only a call that raised the process's peak can be charged with it.
            "call_peak_bytes": after["peak_bytes_in_use"] - before.get("bytes_in_use", 0) if rose else None,
        }
    del compiled
    return out, res


def _rel(a: Any, b: Any, scale: Any = None) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    den = np.maximum(np.abs(a), np.abs(b)) if scale is None else np.asarray(scale, float)
    return float(np.max(np.abs(a - b) / np.maximum(den, np.finfo(float).tiny)))


# ---- 1. throughput ---------------------------------------------------------------------------------------


def bench_throughput(
    problem: Problem, cfg: BenchConfig, echo: Echo = None
) -> tuple[dict[str, Any], dict[str, dict[int, Any]]]:
    """Rollouts/s and steps/s per backend and batch size.

    Args:
        problem: The problem.
        cfg: Batch sizes, repeats, alphas.
        echo: Progress lines.

    Returns:
        ``{backend: {str(B): timing of :func:`time_compiled` + rollouts_per_s, steps_per_s, bytes_per_rollout,
        diverged_lanes, alpha_min, alpha_max}}`` and the rollouts (numpy) of the first backend at every B and of
        every backend at B = 1, ``{backend: {B: Rollout}}`` (for the native checks).
    """
    dtype = problem.base.lqr.K.dtype
    out: dict[str, Any] = {}
    kept: dict[str, dict[int, Any]] = {}
    first = problem.design_backend
    for backend in problem.sims:
        out[backend], kept[backend] = {}, {}
        f = batch_rollout_fn(problem, backend)
        for B in cfg.batches:
            say(echo, f"throughput: {backend} B={B}")
            alphas = batch_alphas(cfg, B, dtype)
            ro, t = time_compiled(f, (alphas,), cfg.repeats)
            mem = t["memory"]
            t.update(
                {
                    "rollouts_per_s": B / t["median_s"],
                    "steps_per_s": B * cfg.steps / t["median_s"],
                    "bytes_per_rollout": mem["peak"] / B if mem else None,
                    "diverged_lanes": int(np.sum(ro.diverged)),
                    "alpha_min": float(alphas.min()),
                    "alpha_max": float(alphas.max()),
                }
            )
            out[backend][str(B)] = t
            if backend == first or B == 1:
                kept[backend][B] = jax.tree.map(np.asarray, ro)
            del ro
    return out, kept


# ---- 2./3. gradients and memory ------------------------------------------------------------------------


def _direction(theta: GainTheta) -> GainTheta:
    """A fixed direction that perturbs every gain in proportion to its size (random signs)."""
    rng = np.random.default_rng(0)
    return jax.tree.map(lambda x: x * jnp.asarray(rng.choice([-1.0, 1.0], size=np.shape(x)), dtype=x.dtype), theta)


def _dot(a: Any, b: Any) -> tuple[float, float]:
    """sum a_i b_i and sum |a_i b_i| over two pytrees (numpy)."""
    prods = [np.asarray(x, float) * np.asarray(y, float) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b))]
    return float(sum(p.sum() for p in prods)), float(sum(np.abs(p).sum() for p in prods))


def bench_gradients(problem: Problem, cfg: BenchConfig, backend: str, B: int, echo: Echo = None) -> dict[str, Any]:
    """Gradient and forward timings at batch ``B`` on one backend, the ratios, and the modes' agreement.

    Args:
        problem: The problem.
        cfg: Alpha, alphas of a batch, repeats.
        backend: One of ``problem.sims``.
        B: Lanes per call.
        echo: Progress lines.

    Returns:
        ``{B, n_params_alpha, n_params_gains, J_alpha, alpha_reverse, alpha_reverse_checkpoint,
        alpha_forward_mode, J_gains, gains_reverse, gains_jvp: timing of :func:`time_compiled` +
        bytes_per_rollout, ratios_to_forward (dimensionless), agreement (relative differences), values}``.
    """
    from sts_jax.tuning.evaluator import value_and_grad_fn

    dtype = problem.base.lqr.K.dtype
    J = alpha_cost_fn(problem, backend)
    J_ckpt = alpha_cost_fn(problem, backend, checkpoint=True)
    JG = gains_cost_fn(problem, backend)
    a0 = jnp.asarray(cfg.alpha, dtype)
    th0 = problem.theta
    v0 = _direction(th0)

    def jvp_of(f):
        return lambda th, v: jax.jvp(f, (th,), (v,))

    fns: dict[str, Callable[..., Any]] = {
        "J_alpha": J,
        "alpha_reverse": value_and_grad_fn(J, a0, "reverse"),
        "alpha_reverse_checkpoint": value_and_grad_fn(J_ckpt, a0, "reverse"),
        "alpha_forward_mode": value_and_grad_fn(J, a0, "forward"),
        "J_gains": JG,
        "gains_reverse": value_and_grad_fn(JG, th0, "reverse"),
        "gains_jvp": jvp_of(JG),
    }
    alphas = batch_alphas(cfg, B, dtype)
    thetas = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + jnp.shape(x)), th0)._replace(alpha=alphas)
    vs = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + jnp.shape(x)), v0)
    args: dict[str, tuple[Any, ...]] = {k: (alphas,) for k in fns}
    args.update(J_gains=(thetas,), gains_reverse=(thetas,), gains_jvp=(thetas, vs))
    res: dict[str, Any] = {
        "B": B,
        "n_params_alpha": 1,
        "n_params_gains": sum(int(np.size(x)) for x in jax.tree.leaves(th0)),
    }
    outs: dict[str, Any] = {}
    for name, f in fns.items():
        say(echo, f"gradients: {backend} B={B} {name}")
        o, t = time_compiled(jax.vmap(f), args[name], cfg.repeats)
        outs[name] = jax.tree.map(np.asarray, o)
        mem = t["memory"]
        t["bytes_per_rollout"] = mem["peak"] / B if mem else None
        res[name] = t
    tJ, tG = res["J_alpha"]["median_s"], res["J_gains"]["median_s"]
    res["ratios_to_forward"] = {
        "note": "median time over that of J itself at the same B (alpha ones: J(alpha); gains ones: J(theta), "
        "which includes the LQR design)",
        "alpha_reverse": res["alpha_reverse"]["median_s"] / tJ,
        "alpha_reverse_checkpoint": res["alpha_reverse_checkpoint"]["median_s"] / tJ,
        "alpha_forward_mode": res["alpha_forward_mode"]["median_s"] / tJ,
        "gains_reverse": res["gains_reverse"]["median_s"] / tG,
        "gains_jvp": res["gains_jvp"]["median_s"] / tG,
        "J_gains_over_J_alpha": tG / tJ,
    }
    g_rev, g_ck, g_fw = (outs[k][1] for k in ("alpha_reverse", "alpha_reverse_checkpoint", "alpha_forward_mode"))
    Jv = outs["J_alpha"]
    gG = outs["gains_reverse"][1]
    jvp_val = outs["gains_jvp"][1]
    gv = [
        _dot(jax.tree.map(lambda x, i=i: x[i], gG), jax.tree.map(lambda x, i=i: np.asarray(x)[i], vs)) for i in range(B)
    ]
    dot, absdot = np.array([g[0] for g in gv]), np.array([g[1] for g in gv])
    # The modes: one function, differentiated three ways (and the all-gains reverse gradient against a
    # forward-mode directional derivative of the same function).
    agree: dict[str, Any] = {
        "alpha_reverse_vs_forward_mode": _rel(g_rev, g_fw),
        "alpha_reverse_vs_checkpoint": _rel(g_rev, g_ck),
        "gains_reverse_dot_v_vs_jvp": _rel(dot, jvp_val, scale=absdot),
        "J_values_across_modes": max(
            _rel(Jv, outs[k][0]) for k in ("alpha_reverse", "alpha_reverse_checkpoint", "alpha_forward_mode")
        ),
    }
    agree["max_rel_diff"] = max(agree.values())
    # Two functions: J(theta) designs the LQR inside the compiled graph, J(alpha) takes the gains designed
    # beforehand, so they differ by the rounding of K (not a difference of differentiation modes).
    agree["gains_path_alpha_component_vs_alpha_reverse"] = _rel(gG.alpha, g_rev)
    agree["gains_path_J_vs_alpha_path_J"] = _rel(Jv, outs["J_gains"])
    agree["note"] = (
        "relative differences |a - b| / max(|a|, |b|); max_rel_diff is over the modes (the first four); "
        "the jvp check: v = each gain times a random sign, |grad . v - jvp(v)| / sum |grad_i v_i|"
    )
    res["agreement"] = agree
    res["values"] = {
        "J": Jv.tolist(),
        "dJ_dalpha_reverse": g_rev.tolist(),
        "dJ_dalpha_forward_mode": g_fw.tolist(),
        "dJ_dalpha_checkpoint": g_ck.tolist(),
        "dJ_dgains_lane0": {k: np.asarray(v)[0].tolist() for k, v in gG._asdict().items()},
    }
    return res


def memory_summary(grads: dict[str, Any]) -> dict[str, Any]:
    """Bytes per rollout of forward (J), reverse and checkpointed reverse, from the gradient section.

    Args:
        grads: ``{backend: {"B<n>": bench_gradients(...)}}``.

    Returns:
        ``{"source", backend: {"B<n>": {forward, reverse, reverse_checkpoint, forward_mode, gains_reverse:
        {bytes_per_rollout, temp_bytes_per_rollout[, device_peak_bytes_per_rollout]}}}}``.
    """
    out: dict[str, Any] = {
        "source": "compiled.memory_analysis() peak (or temp+argument+output-alias) / B; "
        "device: the accelerator's peak_bytes_in_use counter where it rose in the call"
    }
    for backend, per_b in grads.items():
        out[backend] = {}
        for key, r in per_b.items():
            B = r["B"]
            row: dict[str, Any] = {}
            for label, name in (
                ("forward", "J_alpha"),
                ("reverse", "alpha_reverse"),
                ("reverse_checkpoint", "alpha_reverse_checkpoint"),
                ("forward_mode", "alpha_forward_mode"),
                ("gains_reverse", "gains_reverse"),
            ):
                m = r[name]["memory"]
                row[label] = {
                    "bytes_per_rollout": m["peak"] / B if m else None,
                    "temp_bytes_per_rollout": m["temp"] / B if m else None,
                }
                dm = r[name].get("device_memory")
                if dm is not None and dm["call_peak_bytes"] is not None:
                    row[label]["device_peak_bytes_per_rollout"] = dm["call_peak_bytes"] / B
            out[backend][key] = row
    return out
