"""The JAX measurements of the benchmark; each returns plain data (dicts of numbers, lists and strings).

* :func:`time_compiled`: compile ahead of time, warm up, time ``repeats`` calls; :func:`memory_of` the
  compiled executable's bytes.
* :func:`bench_throughput`: closed-loop rollouts/s and steps/s of the vmapped, jitted rollout per backend and
  batch size (lanes differ: alpha = linspace over ``alpha_range``), returning every step's records (the
  full path); :func:`bench_throughput_reduced`: the same rollouts reduced to per-lane scalars inside the
  compiled function (the reduced path: no records stored, for batches whose records would not fit).
* :func:`bench_gradients`: dJ/dalpha by reverse mode, reverse mode with per-step checkpointing and forward
  mode, and dJ/d(all 37 gains) by reverse mode and a jvp, each over the time of J itself; the modes are
  checked to agree (relative differences). :func:`memory_summary`: bytes per rollout of each.

Each measurement runs through a :class:`~sts_jax.bench.budget.Session` into its slot of the results (see
:mod:`sts_jax.bench.budget`: a deadline, partial results saved as they come).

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

from sts_jax.bench.budget import Deadline, Session, measured, plan
from sts_jax.bench.problem import (
    BenchConfig,
    GainTheta,
    Problem,
    alpha_cost_fn,
    batch_alphas,
    batch_costs_fn,
    batch_rollout_fn,
    gains_cost_fn,
    with_steps,
)

Echo: TypeAlias = Callable[[str], None] | None
"""Where progress lines go (``None``: nowhere)."""


def say(echo: Echo, msg: str) -> None:
    """Pass a progress line ``msg`` to ``echo`` unless it is ``None``."""
    if echo is not None:
        echo(msg)


# ---- timing helpers ---------------------------------------------------------------------------------------


def device_memory() -> dict[str, int] | None:
    """The first device's memory counters (``jax.Device.memory_stats()``: bytes_in_use, peak_bytes_in_use,
    bytes_limit, ... in bytes), or ``None`` where the backend keeps none (the CPU)."""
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


def time_compiled(
    fn: Callable[..., Any], args: Sequence[Any], repeats: int, deadline: Deadline | None = None
) -> tuple[Any, dict[str, Any]]:
    """Compile ``fn`` ahead of time on ``args``, call it once (warm-up), then ``repeats`` timed calls.

    Args:
        fn: The function to ``jax.jit``.
        args: Its positional arguments.
        repeats: Timed calls after the warm-up (past ``deadline``, no more than one).
        deadline: Stops the timed calls after the first once it has passed.

    Returns:
        The last output and ``{"trace_lower_s", "compile_s", "compile_total_s", "first_call_s", "times_s",
        "median_s", "memory": memory_of(...), "device_memory": ...}``; times are wall clock in s with the
        outputs waited for (``jax.block_until_ready``); ``device_memory`` (bytes) only where the device counts.
    """
    before = device_memory()
    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    t3 = time.perf_counter()
    times: list[float] = []
    for _ in range(repeats):
        if times and deadline is not None and deadline.passed():
            break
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
    after = device_memory()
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

LANES_KEPT = 16
"""Up to this batch size a throughput entry lists every lane's J (``J_lanes``), for checks across paths."""


def _outcome(problem: Problem, B: int, t: dict[str, Any], costs: Any, alphas: Any) -> None:
    """Add the rates, memory per rollout and the lanes' outcome (``costs``: a ``tuning.evaluator.Costs``) to
    a timing ``t`` of :func:`time_compiled` (in place)."""
    steps = int(problem.trajectory.q.shape[0])
    mem = t["memory"]
    J = costs.J(problem.w1, problem.w2)
    finite = J[np.isfinite(J)]
    t.update(
        {
            "B": B,
            "steps": steps,
            "rollouts_per_s": B / t["median_s"],
            "steps_per_s": B * steps / t["median_s"],
            "bytes_per_rollout": mem["peak"] / B if mem else None,
            "temp_bytes_per_rollout": mem["temp"] / B if mem else None,
            "diverged_lanes": int(np.sum(costs.diverged)),
            "J": {
                "median": float(np.median(finite)) if finite.size else None,
                "min": float(finite.min()) if finite.size else None,
                "max": float(finite.max()) if finite.size else None,
            },
            "alpha_min": float(alphas.min()),
            "alpha_max": float(alphas.max()),
        }
    )
    dm = t.get("device_memory")
    if dm is not None and dm["call_peak_bytes"] is not None:
        t["device_peak_bytes_per_rollout"] = dm["call_peak_bytes"] / B
    if B <= LANES_KEPT:
        t["J_lanes"] = J.tolist()
        t["diverged"] = np.asarray(costs.diverged).tolist()


def bench_throughput(
    problem: Problem,
    cfg: BenchConfig,
    echo: Echo = None,
    session: Session | None = None,
    into: dict[str, Any] | None = None,
) -> tuple[dict[str, Any], dict[str, dict[int, Any]]]:
    """Rollouts/s and steps/s per backend and batch size of the full path: the compiled function returns every
    step's records (q, q', tau), as the native baselines need them. Batches ``cfg.full_batches()``.

    Args:
        problem: The problem.
        cfg: Batch sizes, steps per batch size, repeats, alphas.
        echo: Progress lines.
        session: Deadline and partial saves (default: none).
        into: The results dict to fill (and return), so a saved document shows each entry as it comes.

    Returns:
        ``{backend: {str(B): timing of :func:`time_compiled` + B, steps, rollouts_per_s, steps_per_s,
        bytes_per_rollout, temp_bytes_per_rollout[, device_peak_bytes_per_rollout], diverged_lanes,
        J: {median, min, max}[, J_lanes, diverged], alpha_min, alpha_max}}`` (an entry not measured: its mark)
        and the rollouts (numpy) of the first backend at every B and of every backend at B = 1,
        ``{backend: {B: Rollout}}`` (for the native checks).
    """
    from sts_jax.tuning.evaluator import Costs, rollout_costs

    session = Session() if session is None else session
    out = {} if into is None else into
    dtype = problem.base.lqr.K.dtype
    kept: dict[str, dict[int, Any]] = {}
    first = problem.design_backend
    batches = cfg.full_batches()
    for backend in problem.sims:
        plan(out.setdefault(backend, {}), [str(B) for B in batches])
    for backend in problem.sims:
        kept[backend] = {}
        for B in batches:
            prob = with_steps(problem, cfg.steps_for(B))
            alphas = batch_alphas(cfg, B, dtype)

            def measure(prob=prob, alphas=alphas, B=B, backend=backend) -> dict[str, Any]:
                say(echo, f"throughput (full records): {backend} B={B} steps={cfg.steps_for(B)}")
                ro, t = time_compiled(batch_rollout_fn(prob, backend), (alphas,), cfg.repeats, session.deadline)
                _outcome(prob, B, t, Costs(*(np.asarray(x) for x in rollout_costs(ro))), alphas)
                if backend == first or B == 1:
                    kept[backend][B] = jax.tree.map(np.asarray, ro)
                return t

            session.attempt(out[backend], str(B), measure)
    return out, kept


def bench_throughput_reduced(
    problem: Problem,
    cfg: BenchConfig,
    echo: Echo = None,
    session: Session | None = None,
    into: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Rollouts/s and steps/s per backend and batch size of the reduced path: the same lanes as
    :func:`bench_throughput`, the compiled function returning only each lane's (rmse_total, effort,
    diverged) (:func:`~sts_jax.bench.problem.batch_costs_fn`); J per lane as the evaluator computes it
    (``Costs.J``). Batches ``cfg.reduced_batches()``.

    Args:
        problem: The problem.
        cfg: Batch sizes, steps per batch size, repeats, alphas.
        echo: Progress lines.
        session: Deadline and partial saves (default: none).
        into: The results dict to fill (and return).

    Returns:
        ``{backend: {str(B): the same keys as :func:`bench_throughput`'s entries}}``; memory per rollout is
        the compiled executable's (and the device's counter where it rose), with no records in it.
    """
    from sts_jax.tuning.evaluator import Costs

    session = Session() if session is None else session
    out = {} if into is None else into
    dtype = problem.base.lqr.K.dtype
    batches = cfg.reduced_batches()
    for backend in problem.sims:
        plan(out.setdefault(backend, {}), [str(B) for B in batches])
    for backend in problem.sims:
        for B in batches:
            prob = with_steps(problem, cfg.steps_for(B))
            alphas = batch_alphas(cfg, B, dtype)

            def measure(prob=prob, alphas=alphas, B=B, backend=backend) -> dict[str, Any]:
                say(echo, f"throughput (reduced): {backend} B={B} steps={cfg.steps_for(B)}")
                c, t = time_compiled(batch_costs_fn(prob, backend), (alphas,), cfg.repeats, session.deadline)
                _outcome(prob, B, t, Costs(*(np.asarray(x) for x in c)), alphas)
                return t

            session.attempt(out[backend], str(B), measure)
    return out


# ---- 2./3. gradients and memory ------------------------------------------------------------------------


def _direction(theta: GainTheta) -> GainTheta:
    """A fixed direction that perturbs every gain in proportion to its size (random signs)."""
    rng = np.random.default_rng(0)
    return jax.tree.map(lambda x: x * jnp.asarray(rng.choice([-1.0, 1.0], size=np.shape(x)), dtype=x.dtype), theta)


def _dot(a: Any, b: Any) -> tuple[float, float]:
    """sum a_i b_i and sum |a_i b_i| over two pytrees (numpy)."""
    prods = [np.asarray(x, float) * np.asarray(y, float) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b))]
    return float(sum(p.sum() for p in prods)), float(sum(np.abs(p).sum() for p in prods))


def grad_modes(cfg: BenchConfig) -> tuple[str, ...]:
    """``cfg.grad_modes`` in :data:`~sts_jax.bench.problem.GRAD_MODES` order, with the J each ratio divides by
    (``J_alpha`` for the alpha ones, ``J_gains`` for the gains ones) added where missing."""
    from sts_jax.bench.problem import GRAD_MODES

    want = set(cfg.grad_modes)
    if want & {"alpha_reverse", "alpha_reverse_checkpoint", "alpha_forward_mode"}:
        want.add("J_alpha")
    if want & {"gains_reverse", "gains_forward", "gains_jvp"}:
        want.add("J_gains")
    return tuple(m for m in GRAD_MODES if m in want)


def bench_gradients(
    problem: Problem,
    cfg: BenchConfig,
    backend: str,
    B: int,
    echo: Echo = None,
    session: Session | None = None,
    into: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Gradient and forward timings at batch ``B`` on one backend, the ratios, and the modes' agreement.

    Args:
        problem: The problem.
        cfg: Alpha, alphas of a batch, repeats, which modes (:func:`grad_modes`).
        backend: One of ``problem.sims``.
        B: Lanes per call.
        echo: Progress lines.
        session: Deadline and partial saves (default: none).
        into: The results dict to fill (and return).

    Returns:
        ``{B, n_params_alpha, n_params_gains, <mode>: timing of :func:`time_compiled` + bytes_per_rollout for
        each of :func:`grad_modes` (J_alpha, alpha_reverse, alpha_reverse_checkpoint, alpha_forward_mode,
        J_gains, gains_reverse, gains_forward, gains_jvp; one not measured: its mark), ratios_to_forward
        (dimensionless), agreement (relative differences), values}``; ratios and agreements of the measured modes only.
    """
    from sts_jax.tuning.descent import value_and_grad_fn

    session = Session() if session is None else session
    dtype = problem.base.lqr.K.dtype
    J = alpha_cost_fn(problem, backend)
    J_ckpt = alpha_cost_fn(problem, backend, checkpoint=True)
    JG = gains_cost_fn(problem, backend)
    a0 = jnp.asarray(cfg.alpha, dtype)
    th0 = problem.theta
    v0 = _direction(th0)

    def jvp_of(f):
        return lambda th, v: jax.jvp(f, (th,), (v,))

    makers: dict[str, Callable[[], Callable[..., Any]]] = {
        "J_alpha": lambda: J,
        "alpha_reverse": lambda: value_and_grad_fn(J, a0, "reverse"),
        "alpha_reverse_checkpoint": lambda: value_and_grad_fn(J_ckpt, a0, "reverse"),
        "alpha_forward_mode": lambda: value_and_grad_fn(J, a0, "forward"),
        "J_gains": lambda: JG,
        "gains_reverse": lambda: value_and_grad_fn(JG, th0, "reverse"),
        "gains_forward": lambda: value_and_grad_fn(JG, th0, "forward"),
        "gains_jvp": lambda: jvp_of(JG),
    }
    modes = grad_modes(cfg)
    alphas = batch_alphas(cfg, B, dtype)
    thetas = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + jnp.shape(x)), th0)._replace(alpha=alphas)
    vs = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + jnp.shape(x)), v0)
    args: dict[str, tuple[Any, ...]] = {k: (alphas,) for k in makers}
    args.update(J_gains=(thetas,), gains_reverse=(thetas,), gains_forward=(thetas,), gains_jvp=(thetas, vs))
    res: dict[str, Any] = {} if into is None else into
    res.update(
        {
            "B": B,
            "n_params_alpha": 1,
            "n_params_gains": sum(int(np.size(x)) for x in jax.tree.leaves(th0)),
            "modes": list(modes),
        }
    )
    plan(res, modes)
    outs: dict[str, Any] = {}
    for name in modes:

        def measure(name=name) -> dict[str, Any]:
            say(echo, f"gradients: {backend} B={B} {name}")
            o, t = time_compiled(jax.vmap(makers[name]()), args[name], cfg.repeats, session.deadline)
            outs[name] = jax.tree.map(np.asarray, o)
            mem = t["memory"]
            t["bytes_per_rollout"] = mem["peak"] / B if mem else None
            return t

        session.attempt(res, name, measure)

    def med(name: str) -> float | None:
        return res[name]["median_s"] if measured(res.get(name)) else None

    tJ, tG = med("J_alpha"), med("J_gains")
    ratios: dict[str, Any] = {
        "note": "median time over that of J itself at the same B (alpha ones: J(alpha); gains ones: J(theta), "
        "which includes the LQR design)",
    }
    for name, base in (
        ("alpha_reverse", tJ),
        ("alpha_reverse_checkpoint", tJ),
        ("alpha_forward_mode", tJ),
        ("gains_reverse", tG),
        ("gains_forward", tG),
        ("gains_jvp", tG),
    ):
        t = med(name)
        if t is not None and base is not None:
            ratios[name] = t / base
    if tJ is not None and tG is not None:
        ratios["J_gains_over_J_alpha"] = tG / tJ
    res["ratios_to_forward"] = ratios
    res["agreement"], res["values"] = _agreement(outs, vs, B)
    return res


def _agreement(outs: dict[str, Any], vs: Any, B: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The modes' agreement (relative differences) and the values, over the modes in ``outs``."""
    agree: dict[str, Any] = {}
    values: dict[str, Any] = {}
    g = {k: outs[k][1] for k in ("alpha_reverse", "alpha_reverse_checkpoint", "alpha_forward_mode") if k in outs}
    Jv = outs.get("J_alpha")
    # The modes: one function, differentiated three ways (and the all-gains reverse gradient against a
    # forward-mode directional derivative of the same function).
    if "alpha_reverse" in g and "alpha_forward_mode" in g:
        agree["alpha_reverse_vs_forward_mode"] = _rel(g["alpha_reverse"], g["alpha_forward_mode"])
    if "alpha_reverse" in g and "alpha_reverse_checkpoint" in g:
        agree["alpha_reverse_vs_checkpoint"] = _rel(g["alpha_reverse"], g["alpha_reverse_checkpoint"])
    if "gains_reverse" in outs and "gains_jvp" in outs:
        gG = outs["gains_reverse"][1]
        gv = [
            _dot(jax.tree.map(lambda x, i=i: x[i], gG), jax.tree.map(lambda x, i=i: np.asarray(x)[i], vs))
            for i in range(B)
        ]
        dot, absdot = np.array([x[0] for x in gv]), np.array([x[1] for x in gv])
        agree["gains_reverse_dot_v_vs_jvp"] = _rel(dot, outs["gains_jvp"][1], scale=absdot)
    if "gains_reverse" in outs and "gains_forward" in outs:
        # Per lane, the largest component difference over the gradient's largest component (a component near
        # zero would make an elementwise ratio meaningless).
        rev, fwd = (
            np.concatenate([np.reshape(np.asarray(x, float), (B, -1)) for x in jax.tree.leaves(outs[k][1])], axis=1)
            for k in ("gains_reverse", "gains_forward")
        )
        agree["gains_reverse_vs_forward"] = _rel(rev, fwd, scale=np.max(np.abs(rev), axis=1, keepdims=True))
    if Jv is not None and g:
        agree["J_values_across_modes"] = max(_rel(Jv, outs[k][0]) for k in g)
    if agree:
        agree["max_rel_diff"] = max(agree.values())
    # Two functions: J(theta) designs the LQR inside the compiled graph, J(alpha) takes the gains designed
    # beforehand, so they differ by the rounding of K (not a difference of differentiation modes).
    if "gains_reverse" in outs and "alpha_reverse" in g:
        agree["gains_path_alpha_component_vs_alpha_reverse"] = _rel(outs["gains_reverse"][1].alpha, g["alpha_reverse"])
    if Jv is not None and "J_gains" in outs:
        agree["gains_path_J_vs_alpha_path_J"] = _rel(Jv, outs["J_gains"])
    agree["note"] = (
        "relative differences |a - b| / max(|a|, |b|); max_rel_diff is over the modes (the first four, those "
        "measured); gains reverse vs forward: per lane max |a_i - b_i| / max |a_i|; the jvp check: v = each gain "
        "times a random sign, |grad . v - jvp(v)| / sum |grad_i v_i|"
    )
    if Jv is not None:
        values["J"] = Jv.tolist()
    elif "J_gains" in outs:
        values["J_gains"] = outs["J_gains"].tolist()
    for key, name in (
        ("dJ_dalpha_reverse", "alpha_reverse"),
        ("dJ_dalpha_forward_mode", "alpha_forward_mode"),
        ("dJ_dalpha_checkpoint", "alpha_reverse_checkpoint"),
    ):
        if name in g:
            values[key] = g[name].tolist()
    if "gains_reverse" in outs:
        lane0 = outs["gains_reverse"][1]._asdict().items()
        values["dJ_dgains_lane0"] = {k: np.asarray(v)[0].tolist() for k, v in lane0}
    return agree, values


def memory_summary(grads: dict[str, Any]) -> dict[str, Any]:
    """Bytes per rollout of forward (J), reverse and checkpointed reverse, from the gradient section.

    Args:
        grads: ``{backend: {"B<n>": bench_gradients(...)}}``.

    Returns:
        ``{"source", backend: {"B<n>": {forward, reverse, reverse_checkpoint, forward_mode, gains_forward,
        gains_reverse: {bytes_per_rollout, temp_bytes_per_rollout[, device_peak_bytes_per_rollout]}}}}`` (the
        modes measured).
    """
    out: dict[str, Any] = {
        "source": "compiled.memory_analysis() peak (or temp+argument+output-alias) / B; "
        "device: the accelerator's peak_bytes_in_use counter where it rose in the call"
    }
    for backend, per_b in grads.items():
        out[backend] = {}
        for key, r in per_b.items():
            if not measured(r):
                continue
            B = r["B"]
            row: dict[str, Any] = {}
            for label, name in (
                ("forward", "J_alpha"),
                ("reverse", "alpha_reverse"),
                ("reverse_checkpoint", "alpha_reverse_checkpoint"),
                ("forward_mode", "alpha_forward_mode"),
                ("gains_forward", "J_gains"),
                ("gains_reverse", "gains_reverse"),
            ):
                if not measured(r.get(name)):
                    continue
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
