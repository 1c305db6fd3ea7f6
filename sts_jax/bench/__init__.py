"""The benchmark (``python -m sts_jax.bench``): a measuring library and a thin command line.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "measure": "",
    "SCHEMA": "measure", "DTYPES": "measure", "N_GAINS": "measure", "BenchConfig": "measure",
    "tiny_config": "measure", "GainTheta": "measure", "Problem": "measure", "setup": "measure",
    "batch_rollout_fn": "measure", "alpha_cost_fn": "measure", "gains_cost_fn": "measure",
    "batch_alphas": "measure", "memory_of": "measure", "bench_throughput": "measure", "bench_gradients": "measure",
    "memory_summary": "measure", "native_model": "measure", "native_closed_loop": "measure",
    "native_rollout": "measure", "bench_native": "measure", "ratios": "measure", "drift_run": "measure",
    "bench_drift": "measure", "machine_info": "measure", "versions": "measure", "default_out": "measure",
    "run": "measure", "format_table": "measure", "config_from_args": "measure", "float32_child_argv": "measure",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
