"""What an ensemble evaluation costs: the three paper controllers scored on N members, as every study scores
its controllers on its held-out test ensemble.

The members are the default scenario's ``[ensemble]`` (:func:`sts_jax.tuning.ensemble.sample`, the test seed,
``size`` = N) over the benchmark's reference (``steps`` steps); the controllers are the paper's PID (the Hybrid
at alpha = 0 with the PID presets), LQR (alpha = 1) and the benchmark's Hybrid (``alpha``, the Hybrid's PID
part), all with the benchmark's LQR design. Each controller is one vmapped batch of N rollouts reduced to
per-member scalars inside the compiled function (:func:`sts_jax.tuning.ensemble.evaluate`); the three share
one compile. Times are wall clock in s, memory in bytes.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from typing import Any

import jax

from sts_jax.bench.budget import Deadline, Session, plan
from sts_jax.bench.measure import Echo, device_memory, say
from sts_jax.bench.problem import BenchConfig, Problem


def paper_controllers(problem: Problem) -> dict[str, Any]:
    """PID, LQR and Hybrid as Hybrid-law parameters (one compiled law for the three, as the studies run them).

    Args:
        problem: The problem (its LQR design and its Hybrid at ``alpha``).

    Returns:
        ``{"PID", "LQR", "Hybrid": HybridParams}``: the paper's PID gains at alpha = 0 and 1, the benchmark's
        Hybrid as it is.
    """
    from sts_jax.controllers import presets
    from sts_jax.tuning.evaluator import as_hybrid

    lqr = problem.base.lqr
    pid = presets.paper_pid("pid")
    return {"PID": as_hybrid(0.0, pid, lqr), "LQR": as_hybrid(1.0, pid, lqr), "Hybrid": problem.base}


def ensemble_backends(problem: Problem, cfg: BenchConfig) -> list[str]:
    """The backends the ensemble section runs on: ``cfg.ensemble_backends`` that exist, else the first one."""
    if cfg.ensemble_backends is None:
        return [problem.design_backend]
    return [b for b in cfg.ensemble_backends if b in problem.sims]


def measure_ensemble(
    problem: Problem, cfg: BenchConfig, backend: str, members: int, deadline: Deadline | None = None
) -> dict[str, Any]:
    """Sample ``members`` members, then score the three controllers: a first call (the compile and one batch),
    then ``cfg.repeats`` rounds of one warm batch per controller (after the first round, only while
    ``deadline`` has not passed).

    Args:
        problem: The problem.
        cfg: Repeats, alpha.
        backend: One of ``problem.sims``.
        members: N.
        deadline: Stops further rounds.

    Returns:
        ``{backend, members, steps, seed, sample_s, first_call_s, compile_s, warm_s: {controller: median},
        warm_times_s: {controller: [...]}, evaluation_warm_s, cold_total_s, rollouts_per_s, steps_per_s,
        outcomes: {controller: tuning.ensemble.summary(...)}, device_memory, note}``.
    """
    from sts_jax.controllers.pid_lqr import hybrid
    from sts_jax.tuning import ensemble
    from sts_jax.tuning.evaluator import Evaluator

    scn = dataclasses.replace(problem.scenario, sim=problem.sims[backend], trajectory=problem.trajectory)
    spec = dataclasses.replace(scn.config.ensemble, size=members)
    steps = int(problem.trajectory.q.shape[0])
    before = device_memory()
    t0 = time.perf_counter()
    ens = jax.block_until_ready(ensemble.sample(scn, spec, spec.test_seed))
    sample_s = time.perf_counter() - t0
    ev = Evaluator(scn, hybrid())
    ctrls = paper_controllers(problem)
    t0 = time.perf_counter()
    costs = {"PID": ensemble.evaluate(ev, ens, ctrls["PID"])}
    first = time.perf_counter() - t0
    warm: dict[str, list[float]] = {name: [] for name in ctrls}
    for r in range(cfg.repeats):
        if r and deadline is not None and deadline.passed():
            break
        for name, params in ctrls.items():
            t0 = time.perf_counter()
            costs[name] = ensemble.evaluate(ev, ens, params)
            warm[name].append(time.perf_counter() - t0)
    med = {name: statistics.median(ts) for name, ts in warm.items()}
    evaluation = sum(med.values())
    res: dict[str, Any] = {
        "backend": backend,
        "members": members,
        "steps": steps,
        "seed": spec.test_seed,
        "controllers": list(ctrls),
        "sample_s": sample_s,
        "first_call_s": first,
        "compile_s": max(first - med["PID"], 0.0),
        "warm_s": med,
        "warm_times_s": warm,
        "evaluation_warm_s": evaluation,
        "cold_total_s": sample_s + first + warm["LQR"][0] + warm["Hybrid"][0],
        "rollouts_per_s": len(ctrls) * members / evaluation,
        "steps_per_s": len(ctrls) * members * steps / evaluation,
        "outcomes": {name: ensemble.summary(c, problem.w1, problem.w2, spec.cvar_level) for name, c in costs.items()},
        "note": "sample_s: drawing the members and their wearer torques (its compile included); first_call_s: "
        "the PID batch with the compile; compile_s = first_call_s - the PID's warm median; evaluation_warm_s: "
        "one warm batch of each of the three controllers (medians summed); cold_total_s: sample_s + "
        "first_call_s + the first warm LQR and Hybrid batches = one evaluation from a fresh process",
    }
    after = device_memory()
    if before is not None and after is not None and "peak_bytes_in_use" in after:
        rose = after["peak_bytes_in_use"] > before.get("peak_bytes_in_use", 0)
        res["device_memory"] = {
            "bytes_in_use_before": before.get("bytes_in_use"),
            "peak_bytes_after": after["peak_bytes_in_use"],
            "peak_rose": rose,
            "peak_bytes_per_member": (after["peak_bytes_in_use"] - before.get("bytes_in_use", 0)) / members
            if rose
            else None,
        }
    return res


def bench_ensemble(
    problem: Problem,
    cfg: BenchConfig,
    echo: Echo = None,
    session: Session | None = None,
    into: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """:func:`measure_ensemble` for every ensemble size on every ensemble backend.

    Args:
        problem: The problem.
        cfg: Ensemble sizes and backends, repeats.
        echo: Progress lines.
        session: Deadline and partial saves (default: none).
        into: The results dict to fill (and return).

    Returns:
        ``{backend: {"N<members>": measure_ensemble(...) or its mark}}``.
    """
    session = Session() if session is None else session
    out = {} if into is None else into
    backends = ensemble_backends(problem, cfg)
    for backend in backends:
        plan(out.setdefault(backend, {}), [f"N{n}" for n in cfg.ensemble_sizes])
    for backend in backends:
        for n in cfg.ensemble_sizes:

            def measure(backend=backend, n=n) -> dict[str, Any]:
                say(echo, f"ensemble: {backend} {n} members x 3 controllers, {problem.trajectory.q.shape[0]} steps")
                return measure_ensemble(problem, cfg, backend, n, session.deadline)

            session.attempt(out[backend], f"N{n}", measure)
    return out
