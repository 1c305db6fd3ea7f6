"""Benchmark: ``python -m sts_jax.bench [--tiny] [--batches 1,16,64,256] [--backends mjx,planar] [--dtype D] ...``

One problem everywhere: the ``human_exo`` plant of the default scenario (:func:`sts_jax.scenario.build`), the
Hybrid law at alpha = 0.65 with the paper's presets (PID part ``presets.paper_pid("hybrid_pid")``, LQR from
:func:`~sts_jax.controllers.linearize.design_lqr` of the linearisation at the scenario's operating pose with
``presets.paper_lqr_weights()``), the default reference, ``steps`` steps at 1 kHz (default 4000 = the whole
reference). What is measured (:func:`run`; every number goes to one JSON file, see :func:`run` for its layout):

1. ``throughput``: closed-loop rollouts/s and steps/s of the vmapped, jitted rollout at each batch size on each
   backend (median of ``repeats`` calls after a warm-up call; compile time measured apart, by ahead-of-time
   ``jax.jit(f).lower(x).compile()``). The lanes of a batch differ: alpha = linspace over ``alpha_range``.
2. ``gradients``: time of dJ/dalpha by reverse mode, reverse mode with per-step checkpointing and forward mode,
   and of dJ/d(all 37 gains: PID kp, ki, kd, LQR Q11, Q22, R through the differentiable Riccati solve, alpha)
   by reverse mode, each over the time of J itself (at B = 1 and at ``grad_batch``); the modes are checked to
   agree in the run (relative differences).
3. ``memory``: bytes per rollout of forward, reverse and checkpointed reverse (the compiled executable's
   memory analysis; on GPU also the device's peak-memory counter).
4. ``native``: (a) a Python loop over ``mujoco.mj_step`` with a numpy implementation of the same Hybrid law,
   checked to reproduce the package's trajectory; (b) ``mujoco.rollout`` replaying the package's torques open
   loop at each batch size on as many threads as cores. ``ratios``: package steps/s over each baseline.
5. ``drift``: the B = 1 rollout in float32 and float64 (the other precision in a subprocess, since x64 must be
   chosen before arrays exist): max |q32 - q64| and the difference in J.

Speed is reported, never asserted. ``--tiny`` (:func:`tiny_config`) runs in well under a minute on a small CPU.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import importlib.metadata
import math
import os
import platform
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

SCHEMA = "sts_jax.bench/1"
"""Identifies the JSON layout written by :func:`run`."""

DTYPES: tuple[str, ...] = ("float64", "float32")
N_GAINS = 37
"""Parameters of the all-gains gradient: kp, ki, kd, Q11, Q22, R (6 each) and alpha."""


def _cpu_count() -> int:
    with contextlib.suppress(AttributeError, OSError):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """What to measure.

    Attributes:
        batches: Batch sizes of the throughput section (rollouts per vmapped call).
        backends: Simulator backends, in order; one that cannot be made is skipped (and says why).
        max_backends: Use at most this many of the available ``backends`` (``None``: all).
        dtype: ``"float64"`` or ``"float32"``; the process's ``jax_enable_x64`` must match.
        steps: Physics (= control) steps per rollout, at most the reference's length.
        repeats: Timed calls per measurement (median reported), after one warm-up call.
        grad_batch: A second batch size for the gradient section (0: B = 1 only).
        native_threads: Threads of ``mujoco.rollout`` (default: the cores this process may use).
        drift: Run the float32-vs-float64 comparison (a subprocess for the other precision).
        gradients: Run the gradient section (its compiles are the slowest part of a run).
        alpha: The blend weight of the B = 1 rollouts and the gradients.
        alpha_range: Lanes of a batch take alpha = linspace(*alpha_range, B) (B = 1: ``alpha``).
        tiny: Marks the CI configuration in the output.
    """

    batches: tuple[int, ...] = (1, 16, 64, 256)
    backends: tuple[str, ...] = ("mjx", "planar")
    max_backends: int | None = None
    dtype: str = "float64"
    steps: int = 4000
    repeats: int = 3
    grad_batch: int = 16
    native_threads: int = dataclasses.field(default_factory=_cpu_count)
    drift: bool = True
    gradients: bool = True
    alpha: float = 0.65
    alpha_range: tuple[float, float] = (0.55, 0.75)
    tiny: bool = False

    def __post_init__(self) -> None:
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {', '.join(DTYPES)}, got {self.dtype!r}")
        if not self.batches or any(b < 1 for b in self.batches):
            raise ValueError(f"batch sizes must be >= 1, got {self.batches}")
        if not self.backends:
            raise ValueError("no backend given")
        if self.steps < 2:
            raise ValueError(f"steps must be >= 2, got {self.steps}")
        if self.repeats < 1:
            raise ValueError(f"repeats must be >= 1, got {self.repeats}")
        if self.grad_batch < 0 or self.native_threads < 1:
            raise ValueError("grad_batch must be >= 0 and native_threads >= 1")


def tiny_config(**overrides: Any) -> BenchConfig:
    """The CI configuration: 200 steps, B in {1, 4}, one repeat, gradients at B = 1 only, one backend (the
    closed-form ``planar`` one, whose compiles are seconds; ``mjx`` where planar is unavailable)."""
    base = BenchConfig(batches=(1, 4), backends=("planar", "mjx"), max_backends=1, steps=200, repeats=1,
                       grad_batch=0, tiny=True)
    return dataclasses.replace(base, **overrides)


# ---- the problem ------------------------------------------------------------------------------------


class GainTheta(NamedTuple):
    """Every gain of the Hybrid as one differentiable pytree (37 scalars)."""

    kp: Any
    ki: Any
    kd: Any
    q11: Any
    q22: Any
    r: Any
    alpha: Any


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """The benchmark problem, built once.

    Attributes:
        scenario: The default scenario (human_exo, the configured precision).
        trajectory: Its reference cut to ``steps`` physics steps.
        sims: The simulator of each backend that could be made, in order.
        skipped: Backend -> why it was skipped.
        lin: Linearisation the LQR was designed on (on the first available backend).
        base: Hybrid parameters at ``alpha``: the paper's Hybrid PID part and LQR.
        theta: The same as a :class:`GainTheta`.
        w1, w2: Weights of J.
    """

    scenario: Any
    trajectory: Any
    sims: dict[str, Any]
    skipped: dict[str, str]
    lin: Any
    base: Any
    theta: GainTheta
    w1: float
    w2: float

    @property
    def design_backend(self) -> str:
        return next(iter(self.sims))

    @property
    def dt(self) -> float:
        return float(self.scenario.sim.dt)


def _check_precision(dtype: str) -> None:
    if bool(jax.config.read("jax_enable_x64")) != (dtype == "float64"):
        raise ValueError(f"dtype {dtype} needs jax_enable_x64 = {dtype == 'float64'}: call "
                         f"jax.config.update('jax_enable_x64', {dtype == 'float64'}) before creating any array")


def setup(cfg: BenchConfig) -> Problem:
    """Build the problem: scenario, simulators, linearisation and LQR design, the Hybrid's parameters."""
    from sts_jax import scenario
    from sts_jax.config import loader as config_mod
    from sts_jax.controllers import linearize as L
    from sts_jax.controllers import presets
    from sts_jax.controllers.pid_lqr import HybridParams
    from sts_jax.loop.rollout import Trajectory
    from sts_jax.plant import simulator

    _check_precision(cfg.dtype)
    conf = config_mod.Config()
    conf = dataclasses.replace(conf, scenario=dataclasses.replace(conf.scenario, precision=cfg.dtype))
    scn = scenario.build(conf)
    tr = scn.trajectory
    n = int(tr.q.shape[0])
    if cfg.steps > n:
        raise ValueError(f"steps = {cfg.steps} exceeds the reference's {n} steps")
    traj = Trajectory(tr.t[: cfg.steps], tr.q[: cfg.steps], tr.qd[: cfg.steps], tr.t_motion_end)
    timestep = None if abs(scn.sim.dt - scn.plant.dt) <= 1e-12 else scn.sim.dt
    sims: dict[str, Any] = {}
    skipped: dict[str, str] = {}
    for name in cfg.backends:
        if cfg.max_backends is not None and len(sims) >= cfg.max_backends:
            skipped[name] = f"max_backends = {cfg.max_backends}"
            continue
        try:
            sims[name] = simulator.make(scn.plant, name, timestep)
        except Exception as e:  # noqa: BLE001  (a backend another change broke or lacks: say so, go on)
            skipped[name] = f"{type(e).__name__}: {e}"
    if not sims:
        raise ValueError(f"no backend available: {skipped}")
    lin = L.linearize(next(iter(sims.values())), scn.plant_params, scn.q_op)
    q11, q22, r = presets.paper_lqr_weights()
    lqr = L.design_lqr(lin, q11, q22, r)
    pid = presets.paper_pid("hybrid_pid")
    alpha = jnp.asarray(cfg.alpha, dtype=lqr.K.dtype)
    base = HybridParams(alpha, pid, lqr)
    theta = GainTheta(pid.kp, pid.ki, pid.kd, q11, q22, r, alpha)
    return Problem(scn, traj, sims, skipped, lin, base, theta, float(scn.weights.w1), float(scn.weights.w2))


def _rollout(problem: Problem, backend: str, params: Any, checkpoint: bool = False) -> Any:
    from sts_jax.controllers.pid_lqr import hybrid
    from sts_jax.loop.rollout import rollout_closed_loop

    sc = problem.scenario
    return rollout_closed_loop(problem.sims[backend], hybrid(), params, sc.plant_params, problem.trajectory,
                               loop=sc.loop, loop_params=sc.loop_params, key=sc.key, checkpoint=checkpoint)


def batch_rollout_fn(problem: Problem, backend: str) -> Callable[[Any], Any]:
    """``alphas (B,) -> Rollout`` (batched): the vmapped closed loop of the Hybrid at each alpha."""
    return jax.vmap(lambda a: _rollout(problem, backend, problem.base._replace(alpha=a)))


def alpha_cost_fn(problem: Problem, backend: str, checkpoint: bool = False) -> Callable[[Any], Any]:
    """``alpha -> J`` (scalar) of the Hybrid."""
    from sts_jax.loop.rollout import composite_cost

    def J(alpha):
        return composite_cost(_rollout(problem, backend, problem.base._replace(alpha=alpha), checkpoint),
                              problem.w1, problem.w2)

    return J


def gains_cost_fn(problem: Problem, backend: str, checkpoint: bool = False) -> Callable[[GainTheta], Any]:
    """``GainTheta -> J``: the LQR designed inside (differentiable Riccati solve) from Q11, Q22, R."""
    from sts_jax.controllers import linearize as L
    from sts_jax.controllers.pid_lqr import HybridParams, PIDParams
    from sts_jax.loop.rollout import composite_cost

    def J(th: GainTheta):
        params = HybridParams(th.alpha, PIDParams(th.kp, th.ki, th.kd), L.design_lqr(problem.lin, th.q11, th.q22,
                                                                                     th.r))
        return composite_cost(_rollout(problem, backend, params, checkpoint), problem.w1, problem.w2)

    return J


def batch_alphas(cfg: BenchConfig, B: int, dtype: Any) -> jax.Array:
    """The alphas of a batch of ``B`` lanes."""
    if B == 1:
        return jnp.full((1,), cfg.alpha, dtype=dtype)
    return jnp.linspace(cfg.alpha_range[0], cfg.alpha_range[1], B, dtype=dtype)


# ---- measuring ----------------------------------------------------------------------------------------


def _device_memory() -> dict[str, int] | None:
    with contextlib.suppress(Exception):
        stats = jax.devices()[0].memory_stats()
        if stats:
            return {k: int(v) for k, v in stats.items() if isinstance(v, (int, np.integer))}
    return None


def memory_of(compiled: Any) -> dict[str, Any] | None:
    """The compiled executable's memory analysis (bytes): temp, argument, output, alias, generated code, and
    ``peak`` = temp + argument + output - alias (``xla_peak_memory``: XLA's own figure, as given)."""
    try:
        m = compiled.memory_analysis()
    except Exception:  # noqa: BLE001  (not every backend implements it)
        return None
    if m is None:
        return None
    out: dict[str, Any] = {k: int(getattr(m, f"{k}_size_in_bytes", 0) or 0)
                           for k in ("temp", "argument", "output", "alias", "generated_code")}
    # XLA's own peak_memory_in_bytes is kept as given, but on CPU it can be below the temp allocation itself,
    # so the figure used is the sum of the buffers the executable holds at once at most.
    out["peak"] = out["temp"] + out["argument"] + out["output"] - out["alias"]
    out["xla_peak_memory"] = int(getattr(m, "peak_memory_in_bytes", 0) or 0)
    return out


def measure(fn: Callable[..., Any], args: Sequence[Any], repeats: int) -> tuple[Any, dict[str, Any]]:
    """Compile ``fn`` ahead of time on ``args``, call it once (warm-up), then ``repeats`` timed calls.

    Returns the last output and ``{"trace_lower_s", "compile_s", "compile_total_s", "first_call_s",
    "times_s", "median_s", "memory": memory_of(...), "device_memory": ...}``; times are wall clock with the
    outputs waited for (``jax.block_until_ready``).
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
    res: dict[str, Any] = {"trace_lower_s": t1 - t0, "compile_s": t2 - t1, "compile_total_s": t2 - t0,
                           "first_call_s": t3 - t2, "times_s": times, "median_s": statistics.median(times),
                           "memory": memory_of(compiled)}
    after = _device_memory()
    if before is not None and after is not None and "peak_bytes_in_use" in after:
        rose = after["peak_bytes_in_use"] > before.get("peak_bytes_in_use", 0)
        res["device_memory"] = {
            "bytes_in_use_before": before.get("bytes_in_use"), "peak_bytes_after": after["peak_bytes_in_use"],
            "peak_rose": rose,
            # Only a call that raised the process's peak can be charged with it.
            "call_peak_bytes": after["peak_bytes_in_use"] - before.get("bytes_in_use", 0) if rose else None}
    del compiled
    return out, res


def _rel(a: Any, b: Any, scale: Any = None) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    den = np.maximum(np.abs(a), np.abs(b)) if scale is None else np.asarray(scale, float)
    return float(np.max(np.abs(a - b) / np.maximum(den, np.finfo(float).tiny)))


def _say(echo: Callable[[str], None] | None, msg: str) -> None:
    if echo is not None:
        echo(msg)


# ---- 1. throughput ---------------------------------------------------------------------------------------


def bench_throughput(problem: Problem, cfg: BenchConfig, echo: Callable[[str], None] | None = None
                     ) -> tuple[dict[str, Any], dict[str, dict[int, Any]]]:
    """Rollouts/s and steps/s per backend and batch size. Also returns the rollouts (numpy) of the first
    backend at every B and of every backend at B = 1 (for the native checks)."""
    dtype = problem.base.lqr.K.dtype
    out: dict[str, Any] = {}
    kept: dict[str, dict[int, Any]] = {}
    first = problem.design_backend
    for backend in problem.sims:
        out[backend], kept[backend] = {}, {}
        f = batch_rollout_fn(problem, backend)
        for B in cfg.batches:
            _say(echo, f"throughput: {backend} B={B}")
            alphas = batch_alphas(cfg, B, dtype)
            ro, t = measure(f, (alphas,), cfg.repeats)
            mem = t["memory"]
            t.update({
                "rollouts_per_s": B / t["median_s"], "steps_per_s": B * cfg.steps / t["median_s"],
                "bytes_per_rollout": mem["peak"] / B if mem else None, "diverged_lanes": int(np.sum(ro.diverged)),
                "alpha_min": float(alphas.min()), "alpha_max": float(alphas.max())})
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


def bench_gradients(problem: Problem, cfg: BenchConfig, backend: str, B: int,
                    echo: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Gradient and forward timings at batch ``B`` on one backend, the ratios, and the modes' agreement."""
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
    res: dict[str, Any] = {"B": B, "n_params_alpha": 1, "n_params_gains": sum(int(np.size(x))
                                                                             for x in jax.tree.leaves(th0))}
    outs: dict[str, Any] = {}
    for name, f in fns.items():
        _say(echo, f"gradients: {backend} B={B} {name}")
        o, t = measure(jax.vmap(f), args[name], cfg.repeats)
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
    gv = [_dot(jax.tree.map(lambda x, i=i: x[i], gG), jax.tree.map(lambda x, i=i: np.asarray(x)[i], vs))
          for i in range(B)]
    dot, absdot = np.array([g[0] for g in gv]), np.array([g[1] for g in gv])
    # The modes: one function, differentiated three ways (and the all-gains reverse gradient against a
    # forward-mode directional derivative of the same function).
    agree: dict[str, Any] = {
        "alpha_reverse_vs_forward_mode": _rel(g_rev, g_fw),
        "alpha_reverse_vs_checkpoint": _rel(g_rev, g_ck),
        "gains_reverse_dot_v_vs_jvp": _rel(dot, jvp_val, scale=absdot),
        "J_values_across_modes": max(_rel(Jv, outs[k][0])
                                     for k in ("alpha_reverse", "alpha_reverse_checkpoint", "alpha_forward_mode")),
    }
    agree["max_rel_diff"] = max(agree.values())
    # Two functions: J(theta) designs the LQR inside the compiled graph, J(alpha) takes the gains designed
    # beforehand, so they differ by the rounding of K (not a difference of differentiation modes).
    agree["gains_path_alpha_component_vs_alpha_reverse"] = _rel(gG.alpha, g_rev)
    agree["gains_path_J_vs_alpha_path_J"] = _rel(Jv, outs["J_gains"])
    agree["note"] = ("relative differences |a - b| / max(|a|, |b|); max_rel_diff is over the modes (the first four); "
                     "the jvp check: v = each gain times a random sign, |grad . v - jvp(v)| / sum |grad_i v_i|")
    res["agreement"] = agree
    res["values"] = {"J": Jv.tolist(), "dJ_dalpha_reverse": g_rev.tolist(), "dJ_dalpha_forward_mode": g_fw.tolist(),
                     "dJ_dalpha_checkpoint": g_ck.tolist(),
                     "dJ_dgains_lane0": {k: np.asarray(v)[0].tolist() for k, v in gG._asdict().items()}}
    return res


def memory_summary(grads: dict[str, Any]) -> dict[str, Any]:
    """Bytes per rollout of forward (J), reverse and checkpointed reverse, from the gradient section."""
    out: dict[str, Any] = {"source": "compiled.memory_analysis() peak (or temp+argument+output-alias) / B; "
                                     "device: the accelerator's peak_bytes_in_use counter where it rose in the call"}
    for backend, per_b in grads.items():
        out[backend] = {}
        for key, r in per_b.items():
            B = r["B"]
            row: dict[str, Any] = {}
            for label, name in (("forward", "J_alpha"), ("reverse", "alpha_reverse"),
                                ("reverse_checkpoint", "alpha_reverse_checkpoint"),
                                ("forward_mode", "alpha_forward_mode"), ("gains_reverse", "gains_reverse")):
                m = r[name]["memory"]
                row[label] = {"bytes_per_rollout": m["peak"] / B if m else None,
                              "temp_bytes_per_rollout": m["temp"] / B if m else None}
                dm = r[name].get("device_memory")
                if dm is not None and dm["call_peak_bytes"] is not None:
                    row[label]["device_peak_bytes_per_rollout"] = dm["call_peak_bytes"] / B
            out[backend][key] = row
    return out


# ---- 4. native baselines -----------------------------------------------------------------------------------


def native_model(problem: Problem, which: str = "detailed") -> Any:
    """A native ``MjModel`` with the scenario's plant parameters: ``"detailed"`` the MJCF as written
    (``plant.mj_model``), ``"fused"`` with welded bodies merged (``plant.sim_model``, what the backends integrate).

    Joint damping, armature and torque limits are written in; the wearer must be the MJCF's own (the body
    masses and inertias are then the model's).
    """
    import copy

    plant, p = problem.scenario.plant, problem.scenario.plant_params
    if not (np.isclose(float(p.body_mass), plant.nominal_mass) and np.isclose(float(p.height_scale), 1.0)
            and np.allclose(np.asarray(p.segment_mass_scale), 1.0)):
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
    return {"alpha": np.asarray(b.alpha, float), "kp": np.asarray(b.pid.kp, float), "ki": np.asarray(b.pid.ki, float),
            "kd": np.asarray(b.pid.kd, float), "K": np.asarray(b.lqr.K, float), "u_op": np.asarray(b.lqr.u_op, float),
            "lim": np.asarray(problem.scenario.plant_params.torque_limit, float)}


def native_closed_loop(model: Any, joints: Any, gains: dict[str, np.ndarray], q_ref: np.ndarray, qd_ref: np.ndarray,
                       dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Hybrid law in numpy around ``mujoco.mj_step``: returns (q, qd, tau), (N, 6), recorded as the
    package does (the state before each step and the torque applied over it).

    The law is :func:`sts_jax.controllers.pid_lqr.hybrid`'s: tau = alpha (u_op - K (x - x_ref)) + (1 - alpha) (Kp e +
    Ki int e + Kd e'), the integrator held while the command is beyond its limit with the error of the same
    sign (conditional integration), then clipped to the torque limits.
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


def native_rollout(model: Any, joints: Any, q0: np.ndarray, qd0: np.ndarray, tau: np.ndarray, nthread: int,
                   repeats: int) -> tuple[np.ndarray, dict[str, Any]]:
    """``mujoco.rollout`` open loop: every lane from (q0, qd0) under its recorded torques ``tau`` (B, N, 6) on
    a pool of ``nthread`` threads. Returns q after each step (B, N, 6) and the timings (warm-up call first)."""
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
    return q_after, {"first_call_s": first, "times_s": times, "median_s": med, "steps_per_s": B * n / med,
                     "rollouts_per_s": B / med}


def bench_native(problem: Problem, cfg: BenchConfig, kept: dict[str, dict[int, Any]],
                 echo: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The two native baselines on the detailed and the fused model, each checked against the package."""
    ref_q = np.asarray(problem.trajectory.q, float)
    ref_qd = np.asarray(problem.trajectory.qd, float)
    joints = problem.scenario.plant.joints
    gains = _numpy_gains(problem)
    first = problem.design_backend
    out: dict[str, Any] = {
        "law": "numpy Hybrid (PID with conditional-integration anti-windup, LQR u_op - K (x - x_ref), blend, clip)",
        "models": {"detailed": "plant.mj_model (the MJCF as written)",
                   "fused": "plant.sim_model (welded bodies fused: what the JAX backends integrate)"},
        "replayed_backend": first, "nthread": cfg.native_threads}
    for which in ("detailed", "fused"):
        m = native_model(problem, which)
        _say(echo, f"native: python loop, {which} model")
        times, Q, TAU = [], None, None
        for _ in range(cfg.repeats + 1):  # the first run is the warm-up
            t0 = time.perf_counter()
            Q, _, TAU = native_closed_loop(m, joints, gains, ref_q, ref_qd, problem.dt)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times[1:])
        loop: dict[str, Any] = {"first_call_s": times[0], "times_s": times[1:], "median_s": med,
                                "steps_per_s": cfg.steps / med, "max_abs_dq_rad": {}, "max_abs_dtau_Nm": {}}
        for backend, ros in kept.items():
            if 1 in ros:
                loop["max_abs_dq_rad"][backend] = float(np.max(np.abs(ros[1].q[0] - Q)))
                loop["max_abs_dtau_Nm"][backend] = float(np.max(np.abs(ros[1].tau[0] - TAU)))
        roll: dict[str, Any] = {"function": "mujoco.rollout.Rollout(nthread).rollout, mjSTATE_FULLPHYSICS"}
        for B in cfg.batches:
            _say(echo, f"native: mujoco.rollout, {which} model, B={B}")
            ro = kept[first][B]
            q_after, t = native_rollout(m, joints, ref_q[0], ref_qd[0], np.asarray(ro.tau, float),
                                        cfg.native_threads, cfg.repeats)
            # the package records the state before each step: its q[k + 1] is the state after step k
            t["max_abs_dq_rad"] = float(np.max(np.abs(q_after[:, :-1] - ro.q[:, 1:])))
            roll[str(B)] = t
        out[which] = {"python_loop": loop, "mujoco_rollout": roll}
    return out


def ratios(throughput: dict[str, Any], native: dict[str, Any], batches: Sequence[int]) -> dict[str, Any]:
    """Package steps/s over each native baseline's, per backend and B (> 1: the package is faster)."""
    out: dict[str, Any] = {"note": "package steps/s over the baseline's steps/s at the same B (the Python loop is "
                                   "serial: its steps/s at any B is its B = 1 figure)"}
    for backend, per_b in throughput.items():
        out[backend] = {}
        for B in batches:
            s = per_b[str(B)]["steps_per_s"]
            row = {}
            for which in ("detailed", "fused"):
                row[f"vs_python_loop_{which}"] = s / native[which]["python_loop"]["steps_per_s"]
                row[f"vs_mujoco_rollout_{which}"] = s / native[which]["mujoco_rollout"][str(B)]["steps_per_s"]
            out[backend][str(B)] = row
    return out


# ---- 5. precision drift --------------------------------------------------------------------------------------


def drift_run(problem: Problem, backend: str, gains: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, Any]:
    """The B = 1 rollout at alpha in this process's precision: q (rad), J, RMSE, effort and the LQR gain of
    this precision's own design; with ``gains`` = (K, u_op) also the rollout with those LQR gains instead
    (suffix ``_given``), rounded to this precision."""
    from sts_jax.loop.rollout import composite_cost

    def f(params):
        ro = _rollout(problem, backend, params)
        return ro.q, composite_cost(ro, problem.w1, problem.w2), ro.rmse_total, ro.effort, ro.diverged

    g = jax.jit(f)
    base = problem.base
    dtype = base.lqr.K.dtype
    q, J, rmse, effort, div = g(base)
    out = {"q": np.asarray(q, float), "J": np.asarray(J, float), "rmse_total": np.asarray(rmse, float),
           "effort": np.asarray(effort, float), "diverged": np.asarray(div), "K": np.asarray(base.lqr.K, float),
           "u_op": np.asarray(base.lqr.u_op, float), "dtype": np.asarray(str(q.dtype))}
    if gains is not None:
        lqr = base.lqr._replace(K=jnp.asarray(gains[0], dtype), u_op=jnp.asarray(gains[1], dtype))
        q, J, rmse, effort, div = g(base._replace(lqr=lqr))
        out.update(q_given=np.asarray(q, float), J_given=np.asarray(J, float), diverged_given=np.asarray(div))
    return out


def _drift_worker(path: str, cfg: BenchConfig, gains_path: str | None = None) -> int:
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
        cmd = [sys.executable, "-m", "sts_jax.bench", "--drift-worker", path, "--dtype", dtype, "--steps",
               str(cfg.steps), "--backends", backend, "--alpha", repr(cfg.alpha)]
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


def bench_drift(problem: Problem, cfg: BenchConfig, echo: Callable[[str], None] | None = None) -> dict[str, Any]:
    """float32 vs float64 on the B = 1 rollout: this process's precision here, the other in a subprocess
    (``python -m sts_jax.bench --drift-worker``) that switches x64 before creating any array.

    ``own_design``: each precision runs the whole pipeline (linearisation, Riccati, rollout) in that precision.
    ``same_gains``: the float32 rollout with the float64 design's LQR gains (rounded to float32): the drift of
    the simulation and the law alone."""
    backend = problem.design_backend
    other = "float32" if cfg.dtype == "float64" else "float64"
    _say(echo, f"drift: {backend} {cfg.dtype} here, {other} in a subprocess")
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
        return {"dtype": str(r["dtype"]), "J": float(r["J"]), "rmse_total_deg": float(np.rad2deg(r["rmse_total"])),
                "effort_N2m2s": float(r["effort"]), "diverged": bool(r["diverged"])}

    def diff(q32, J32):
        J64 = float(r64["J"])
        return {"max_abs_dq_deg": float(np.rad2deg(np.max(np.abs(q32 - r64["q"])))),
                "final_abs_dq_deg": float(np.rad2deg(np.max(np.abs(q32[-1] - r64["q"][-1])))),
                "J_float32": J32, "J_abs_diff": abs(J32 - J64),
                "J_rel_diff": abs(J32 - J64) / abs(J64) if J64 else None}

    own = diff(r32["q"], float(r32["J"]))
    return {"backend": backend, "alpha": cfg.alpha, "steps": cfg.steps,
            "how": f"{cfg.dtype} in this process, {other} in a subprocess (x64 switched before any array)",
            "float64": side(r64), "float32": side(r32), **own,
            "K_max_rel_diff": float(np.max(np.abs(r32["K"] - r64["K"])) / np.max(np.abs(r64["K"]))),
            "own_design": own, "same_gains": {**diff(q32_same, J32_same), "diverged": div_same},
            "wall_s": wall}


# ---- the run -------------------------------------------------------------------------------------------------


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
    return {**summary.machine(), "hostname": socket.gethostname(), "cpu_model": _cpu_model(),
            "cpu_count": os.cpu_count(), "cpu_affinity": _cpu_count(), "device_kind": dev.device_kind,
            "device_platform": dev.platform, "device_count": jax.device_count(),
            # a persistent compilation cache would turn compile times into cache reads: say if one is on
            "jax_compilation_cache_dir": getattr(jax.config, "jax_compilation_cache_dir", None) or None}


def versions() -> dict[str, Any]:
    import sts_jax

    return {"python": platform.python_version(), "sts_jax": sts_jax.__version__,
            **{k: _version(k) for k in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy")}}


def default_out(dtype: str) -> Path:
    """``results/bench/<device kind, or the host name on CPU>_<dtype>.json``."""
    dev = jax.devices()[0]
    name = socket.gethostname() if dev.platform == "cpu" else dev.device_kind
    return Path("results") / "bench" / f"{re.sub(r'[^a-z0-9]+', '-', name.lower()).strip('-') or 'host'}_{dtype}.json"


def run(cfg: BenchConfig, out: str | os.PathLike | None = None,
        echo: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run every section and write the JSON (atomically, :func:`sts_jax.report.tables.write_json`) to ``out``
    (``None``: :func:`default_out`; ``""``: no file). Returns the results::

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
        "schema": SCHEMA, "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "tiny": cfg.tiny, "config": dataclasses.asdict(cfg), "machine": machine_info(), "versions": versions(),
        "dtype": cfg.dtype, "batches": list(cfg.batches),
        "problem": {
            "model": problem.scenario.plant.name, "controller": "Hybrid", "alpha": cfg.alpha, "steps": cfg.steps,
            "dt_s": problem.dt, "duration_s": cfg.steps * problem.dt, "backends": list(problem.sims),
            "skipped_backends": problem.skipped, "lqr_design_backend": problem.design_backend,
            "pid": "presets.paper_pid('hybrid_pid')", "lqr_weights": "presets.paper_lqr_weights()",
            "kp": np.asarray(b.pid.kp).tolist(), "ki": np.asarray(b.pid.ki).tolist(),
            "kd": np.asarray(b.pid.kd).tolist(), "K": np.asarray(b.lqr.K).tolist(),
            "u_op": np.asarray(b.lqr.u_op).tolist(), "w1": problem.w1, "w2": problem.w2},
    }
    t0 = time.perf_counter()
    grads: dict[str, Any] = {}
    for backend in (problem.sims if cfg.gradients else ()):  # first: throughput outputs would hold memory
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
    """The results as aligned text."""
    m, p, nat = res["machine"], res["problem"], res["native"]
    MB = 2.0**20
    lines = [f"sts_jax benchmark: {p['model']}, Hybrid alpha={p['alpha']}, {p['steps']} steps at "
             f"{1 / p['dt_s']:.0f} Hz, {res['dtype']}{' (tiny)' if res['tiny'] else ''}",
             f"machine: {m['device_kind']} ({m['device_platform']}), CPU {m['cpu_model']}, {m['cpu_affinity']} cores; "
             f"jax {res['versions']['jax']}, mujoco {res['versions']['mujoco']}, "
             f"mujoco-mjx {res['versions']['mujoco-mjx']}",
             f"backends: {', '.join(p['backends'])}" + "".join(f"; skipped {k} ({v})"
                                                               for k, v in p["skipped_backends"].items())]
    if m.get("jax_compilation_cache_dir"):
        lines.append(f"NOTE: persistent compilation cache {m['jax_compilation_cache_dir']}: compile times may be reads")
    lines.append("")
    lines.append(f"1. Closed-loop rollouts (median of {res['config']['repeats']}, after a warm-up; x = package "
                 "steps/s over the native baseline's, detailed / fused model)")
    rows = []
    for backend, per_b in res["throughput"].items():
        for B, t in per_b.items():
            r = res["ratios"][backend][B]
            rows.append([backend, B, _fmt(t["rollouts_per_s"]), _fmt(t["steps_per_s"]), _fmt(t["compile_total_s"]),
                         _fmt(t["bytes_per_rollout"] / MB if t["bytes_per_rollout"] else None),
                         f"{_fmt(r['vs_python_loop_detailed'])} / {_fmt(r['vs_python_loop_fused'])}",
                         f"{_fmt(r['vs_mujoco_rollout_detailed'])} / {_fmt(r['vs_mujoco_rollout_fused'])}"])
    lines += _table(["backend", "B", "rollouts/s", "steps/s", "compile s", "MB/rollout", "x python loop",
                     "x mujoco.rollout"], rows)
    lines += ["", "2./3. Gradients: time over J's at the same B (alpha: J(alpha); gains: J(37 gains), LQR design "
                  "inside); memory per rollout (compiled peak)"]
    rows = []
    for backend, per_b in res["gradients"].items():
        for key, g in per_b.items():
            rt = g["ratios_to_forward"]
            for name in ("J_alpha", "alpha_reverse", "alpha_reverse_checkpoint", "alpha_forward_mode", "J_gains",
                         "gains_reverse", "gains_jvp"):
                t = g[name]
                rows.append([backend, key[1:], name, _fmt(t["median_s"] * 1e3), _fmt(rt.get(name, 1.0)),
                             _fmt(t["compile_total_s"]),
                             _fmt(t["bytes_per_rollout"] / MB if t["bytes_per_rollout"] else None)])
    lines += _table(["backend", "B", "what", "ms", "x forward", "compile s", "MB/rollout"], rows)
    for backend, per_b in res["gradients"].items():
        for key, g in per_b.items():
            a = g["agreement"]
            lines.append(f"  agreement {backend} {key}: max rel diff {a['max_rel_diff']:.2e} (reverse vs forward "
                         f"mode {a['alpha_reverse_vs_forward_mode']:.1e}, vs checkpoint "
                         f"{a['alpha_reverse_vs_checkpoint']:.1e}, gains grad.v vs jvp "
                         f"{a['gains_reverse_dot_v_vs_jvp']:.1e}); "
                         f"dJ/dalpha = {g['values']['dJ_dalpha_reverse'][0]:.6g}")
    lines += ["", f"4. Native baselines (mujoco.rollout on {nat['nthread']} threads, replaying the "
                  f"{nat['replayed_backend']} torques)"]
    rows = []
    for which in ("detailed", "fused"):
        lp = nat[which]["python_loop"]
        dq = ", ".join(f"{k} {v:.1e}" for k, v in lp["max_abs_dq_rad"].items())
        rows.append([which, "python loop + mj_step", "1", _fmt(lp["steps_per_s"]), dq])
        for B in res["batches"]:
            r = nat[which]["mujoco_rollout"][str(B)]
            rows.append([which, "mujoco.rollout", str(B), _fmt(r["steps_per_s"]),
                         f"{nat['replayed_backend']} {r['max_abs_dq_rad']:.1e}"])
    lines += _table(["model", "baseline", "B", "steps/s", "max |dq| rad vs package"], rows)
    d = res.get("drift")
    lines.append("")
    if d:
        lines.append(f"5. float32 vs float64 ({d['backend']}, B=1, J64 = {d['float64']['J']:.8g}; "
                     f"K of the float32 design differs by {d['K_max_rel_diff']:.2g} of max |K|)")
        rows = [[label, _fmt(r["max_abs_dq_deg"]), _fmt(r["final_abs_dq_deg"]), format(r["J_float32"], ".8g"),
                 _fmt(r["J_abs_diff"]), _fmt(r["J_rel_diff"])]
                for label, r in (("own design each", d["own_design"]), ("float64 gains", d["same_gains"]))]
        lines += _table(["float32 run", "max |dq| deg", "final |dq| deg", "J32", "|dJ|", "|dJ|/J64"], rows)
    else:
        lines.append("5. float32 vs float64: not run")
    lines.append(f"wall time {res['wall_time_s']['total']:.1f} s" + (f"; wrote {res['out']}" if "out" in res else ""))
    return "\n".join(lines)


# ---- the CLI -----------------------------------------------------------------------------------------------


def _ints(s: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in s.split(",") if x.strip())
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {s!r}") from e


def _names(s: str) -> tuple[str, ...]:
    from sts_jax.plant.simulator import BACKENDS

    names = tuple(x.strip() for x in s.split(",") if x.strip())
    bad = [n for n in names if n not in BACKENDS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown backend(s) {bad}; backends are {', '.join(BACKENDS)}")
    return names


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sts_jax.bench", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="the CI configuration (200 steps, B 1,4, one repeat, one "
                                                       "backend: planar if available, gradients at B=1)")
    p.add_argument("--batches", type=_ints, default=None, help="batch sizes (default 1,16,64,256)")
    p.add_argument("--backends", type=_names, default=None, help="simulator backends (default mjx,planar)")
    p.add_argument("--dtype", choices=[*DTYPES, "both"], default="float64",
                   help="precision; 'both' runs float32 in a subprocess first, then float64 here (two files)")
    p.add_argument("--steps", type=int, default=None, help="steps per rollout at 1 kHz (default 4000)")
    p.add_argument("--repeats", type=int, default=None, help="timed calls per measurement (default 3)")
    p.add_argument("--grad-batch", type=int, default=None, help="second batch size for gradients (0: B=1 only; "
                                                                "default 16)")
    p.add_argument("--threads", type=int, default=None, help="mujoco.rollout threads (default: the cores)")
    p.add_argument("--alpha", type=float, default=None, help="blend weight (default 0.65)")
    p.add_argument("--no-drift", action="store_true", help="skip the float32-vs-float64 comparison")
    p.add_argument("--no-gradients", action="store_true", help="skip the gradient section")
    p.add_argument("--out", type=Path, default=None,
                   help="JSON file (default results/bench/<device kind or host>_<dtype>.json)")
    p.add_argument("--drift-worker", default=None, help=argparse.SUPPRESS)
    p.add_argument("--drift-gains", default=None, help=argparse.SUPPRESS)
    return p


def config_from_args(args: argparse.Namespace, dtype: str) -> BenchConfig:
    cfg = tiny_config() if args.tiny else BenchConfig()
    given = {"batches": args.batches, "backends": args.backends, "steps": args.steps, "repeats": args.repeats,
             "grad_batch": args.grad_batch, "native_threads": args.threads, "alpha": args.alpha}
    over: dict[str, Any] = {k: v for k, v in given.items() if v is not None}
    if args.backends is not None:
        over["max_backends"] = None
    if args.no_drift:
        over["drift"] = False
    if args.no_gradients:
        over["gradients"] = False
    return dataclasses.replace(cfg, dtype=dtype, **over)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    dtypes = list(DTYPES[::-1]) if args.dtype == "both" else [args.dtype]
    try:
        cfgs = {d: config_from_args(args, d) for d in dtypes}
    except ValueError as e:
        parser.error(str(e))
    if args.drift_worker is not None:
        jax.config.update("jax_enable_x64", args.dtype == "float64")
        return _drift_worker(args.drift_worker, cfgs[args.dtype], args.drift_gains)
    if args.dtype == "both":
        # float32 first, in a fresh process (x64 is per process), before this one touches the accelerator
        out32 = None if args.out is None else args.out.with_name(f"{args.out.stem}_float32{args.out.suffix}")
        child = float32_child_argv(list(sys.argv[1:] if argv is None else argv), out32)
        rc = subprocess.run([sys.executable, "-m", "sts_jax.bench", *child], check=False).returncode
        if rc:
            return rc
        if args.out is not None:
            args.out = args.out.with_name(f"{args.out.stem}_float64{args.out.suffix}")
    dtype = "float64" if args.dtype == "both" else args.dtype
    jax.config.update("jax_enable_x64", dtype == "float64")
    res = run(cfgs[dtype], args.out, echo=lambda s: print(f"[bench] {s}", file=sys.stderr, flush=True))
    print(format_table(res))
    return 0


def float32_child_argv(argv: list[str], out: Path | None) -> list[str]:
    """The arguments of ``--dtype both``'s float32 run: ``argv`` with ``--dtype float32 --no-drift`` (the float64
    run compares the precisions) and, if given, ``--out`` replaced by ``out``."""
    drop = {"--dtype"} | ({"--out"} if out is not None else set())
    kept, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in drop:
            skip = True
        elif not any(a.startswith(f"{d}=") for d in drop):
            kept.append(a)
    return kept + (["--out", str(out)] if out is not None else []) + ["--dtype", "float32", "--no-drift"]


if __name__ == "__main__":
    sys.exit(main())
