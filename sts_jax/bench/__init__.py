"""The benchmark (``python -m sts_jax.bench``): a measuring library and a thin command line.

One problem everywhere: the ``human_exo`` plant of the default scenario, the Hybrid law at alpha = 0.65 with
the paper's presets, the default reference, ``steps`` steps at 1 kHz (default 4000 = the whole reference).
What is measured (every number goes to one JSON file, see :func:`sts_jax.bench.report.run` for its layout):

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
6. ``ensemble``: the cost of scoring the three paper controllers (PID, LQR, Hybrid) on an N-member ensemble
   of the default scenario's ``[ensemble]``, one vmapped batch per controller, as every study does
   (:mod:`~sts_jax.bench.ensemble_cost`): sampling, compile and warm time.

Throughput has two paths: ``throughput`` (full: the compiled function returns every step's q, q', tau, which
the native baselines replay; batches up to ``full_max_batch``) and ``throughput_reduced`` (each lane reduced
to (rmse_total, effort, diverged) inside the compiled function, no records stored: batches above
``full_max_batch``, and every batch with ``reduce``). Each section's compile and execute time is in
``stage_times_s`` and the printed table.

A run can have a deadline (``deadline_s``) and writes its JSON after every measurement; what did not run is
marked ``"not measured: deadline"`` (:mod:`~sts_jax.bench.budget`). :mod:`sts_jax.bench.gpu` runs the whole
GPU measurement as one command within a time budget.

Speed is reported, never asserted. ``--tiny`` (:func:`tiny_config`) takes about 2 min of CPU time, most of
it the seven gradient compiles.

Modules: :mod:`~sts_jax.bench.problem` (configuration and problem set-up), :mod:`~sts_jax.bench.budget`
(deadline and partial results), :mod:`~sts_jax.bench.measure` (timing helpers, throughput, gradients,
memory), :mod:`~sts_jax.bench.native` (the MuJoCo baselines), :mod:`~sts_jax.bench.drift` (float32 vs
float64), :mod:`~sts_jax.bench.ensemble_cost` (the ensemble evaluation), :mod:`~sts_jax.bench.report` (the
JSON document), :mod:`~sts_jax.bench.table` (the printed table), :mod:`~sts_jax.bench.cli` (the flags;
``__main__`` calls its :func:`main`), :mod:`~sts_jax.bench.gpu` (the one-command GPU runner),
:mod:`~sts_jax.bench.scaling` (``python -m sts_jax.bench.scaling``: the same batches over 1, 2, ... devices and
processes, weak and strong scaling), :mod:`~sts_jax.bench.c_law` (``python -m sts_jax.bench.c_law``: an exported
law's time per control sample in C, through ``ctypes`` and in the NumPy runtime).
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "problem": "",
    "measure": "",
    "native": "",
    "drift": "",
    "report": "",
    "table": "",
    "cli": "",
    "budget": "",
    "ensemble_cost": "",
    "gpu": "",
    "scaling": "",
    "c_law": "",
    "DTYPES": "problem",
    "N_GAINS": "problem",
    "GRAD_MODES": "problem",
    "SECTIONS": "problem",
    "with_steps": "problem",
    "batch_costs_fn": "problem",
    "NOT_MEASURED": "budget",
    "Deadline": "budget",
    "Session": "budget",
    "measured": "budget",
    "plan": "budget",
    "device_memory": "measure",
    "bench_throughput_reduced": "measure",
    "grad_modes": "measure",
    "paper_controllers": "ensemble_cost",
    "measure_ensemble": "ensemble_cost",
    "bench_ensemble": "ensemble_cost",
    "stage_times": "report",
    "marks": "report",
    "usable_cpus": "problem",
    "BenchConfig": "problem",
    "tiny_config": "problem",
    "GainTheta": "problem",
    "Problem": "problem",
    "setup": "problem",
    "rollout": "problem",
    "batch_rollout_fn": "problem",
    "alpha_cost_fn": "problem",
    "gains_cost_fn": "problem",
    "batch_alphas": "problem",
    "Echo": "measure",
    "say": "measure",
    "memory_of": "measure",
    "time_compiled": "measure",
    "bench_throughput": "measure",
    "bench_gradients": "measure",
    "memory_summary": "measure",
    "native_model": "native",
    "native_closed_loop": "native",
    "native_rollout": "native",
    "bench_native": "native",
    "ratios": "native",
    "drift_run": "drift",
    "drift_worker": "drift",
    "bench_drift": "drift",
    "SCHEMA": "report",
    "machine_info": "report",
    "versions": "report",
    "default_out": "report",
    "run": "report",
    "format_table": "table",
    "parser": "cli",
    "config_from_args": "cli",
    "main": "cli",
    "float32_child_argv": "cli",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
