"""Scale-out benchmark: ``python -m sts_jax.bench.scaling``: an ensemble evaluation and an alpha grid over 1, 2,
... devices, weak and strong scaling, in one process with every device and in one process per device.

What runs is the package's own batch path, unchanged: ``tuning.ensemble.evaluate`` (the three paper
controllers' batch path, timed for the Hybrid) and ``tuning.alpha_grid_search`` (one chunk of ``B`` alphas), on
the benchmark's problem (:func:`sts_jax.bench.problem.setup`: the default scenario, the paper's Hybrid, the
reference cut to ``steps``). Each device count is a fresh worker process that sees only those devices, so the
batches are laid out by ``tuning.batch_sharding`` exactly as in a study:

* ``one_process``: one process with ``k`` devices (GPUs: ``CUDA_VISIBLE_DEVICES=0..k-1``; CPUs:
  ``--xla_force_host_platform_device_count=k``, which splits the same cores and so measures the code path,
  not a speed-up);
* ``per_device``: ``k`` processes of one device each on ``jax.distributed`` (coordinator on localhost; CPU
  collectives over gloo, GPUs over NCCL with NVLink multicast left off: ``NCCL_NVLS_ENABLE=0``).

Batches: **weak scaling** ``B = k x per_device_batch``; **strong scaling** ``B = total_batch``. Every batch a
run with ``k > 1`` measures is also run on one device, and its results (every member's RMSE, effort, fall flag;
every alpha's) are compared with that run's: ``equal`` (bit for bit) and the largest relative difference.
Throughput is closed-loop steps/s = ``B x steps / median warm call`` (after one call that compiles), speed-up
the ratio to one device at the batch the scaling type compares with (weak: ``per_device_batch`` on one
device; strong: ``total_batch`` on one device). An ensemble call takes at most
``tuning.population.MEMBERS_PER_CALL`` members, so a larger ensemble is several calls in sequence.

The JSON (``--out``, written atomically after every worker) has ``config``, ``machine`` (platform, device
kind, count), ``runs`` (one per mode, device count and case) and ``scaling`` (the speed-ups); the table is
printed. Speed is reported, never asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

SCHEMA = "sts_jax.bench.scaling/1"
MODES: tuple[str, ...] = ("one_process", "per_device")
SCALINGS: tuple[str, ...] = ("weak", "strong")
WORKLOADS: tuple[str, ...] = ("ensemble", "alpha_grid")
FIELDS = ("rmse_total", "effort", "diverged")
"""The result arrays of both workloads (one per rollout) that are compared across device counts."""
GPU_ENV = {"NCCL_NVLS_ENABLE": "0", "TORCH_SYMM_MEM_DISABLE_MULTICAST": "1", "NVSHMEM_DISABLE_NVLS": "1"}
"""Set in every GPU worker: NVLink multicast stays off (the lent machines require it)."""
DISTRIBUTED_ENV = ("STS_JAX_COORDINATOR", "STS_JAX_NUM_PROCESSES", "STS_JAX_PROCESS_ID", "STS_JAX_DISTRIBUTED")


@dataclasses.dataclass(frozen=True)
class ScalingConfig:
    """What to measure.

    Attributes:
        devices: Device counts, ascending; 1 is added if missing (every comparison needs it).
        per_device_batch: Rollouts per device of the weak-scaling runs.
        total_batch: Rollouts of the strong-scaling runs.
        backends: ``"planar"``, ``"mjx"``.
        workloads: ``"ensemble"``, ``"alpha_grid"``.
        modes: ``"one_process"``, ``"per_device"``.
        scalings: ``"weak"`` (``k x per_device_batch`` rollouts on ``k`` devices), ``"strong"`` (``total_batch``).
        dtype: ``"float32"`` or ``"float64"``.
        steps: Physics steps of every rollout (1 kHz; at most the reference's 4000).
        repeats: Warm calls timed after the compiling one (median reported).
        platform: ``"cpu"``, ``"gpu"`` or ``"auto"`` (GPUs where ``nvidia-smi -L`` lists any).
        timeout_s: Limit of one worker (s).
    """

    devices: tuple[int, ...] = (1, 2)
    per_device_batch: int = 4096
    total_batch: int = 8192
    backends: tuple[str, ...] = ("planar", "mjx")
    workloads: tuple[str, ...] = WORKLOADS
    modes: tuple[str, ...] = MODES
    scalings: tuple[str, ...] = SCALINGS
    dtype: str = "float32"
    steps: int = 1000
    repeats: int = 3
    platform: str = "auto"
    timeout_s: float = 1800.0

    def __post_init__(self) -> None:
        bad = [
            (self.devices and all(isinstance(k, int) and k >= 1 for k in self.devices), "devices: counts >= 1"),
            (self.per_device_batch >= 1, "per_device_batch: >= 1"),
            (self.total_batch >= 1, "total_batch: >= 1"),
            (set(self.backends) <= {"planar", "mjx"} and self.backends, "backends: planar, mjx"),
            (set(self.workloads) <= set(WORKLOADS) and self.workloads, f"workloads: {', '.join(WORKLOADS)}"),
            (set(self.modes) <= set(MODES) and self.modes, f"modes: {', '.join(MODES)}"),
            (set(self.scalings) <= set(SCALINGS) and self.scalings, f"scalings: {', '.join(SCALINGS)}"),
            (self.dtype in ("float32", "float64"), "dtype: float32 or float64"),
            (1 <= self.steps <= 4000, "steps: 1 to 4000"),
            (self.repeats >= 1, "repeats: >= 1"),
            (0 < self.timeout_s < math.inf, "timeout_s: a finite number of seconds > 0"),
            (self.platform in ("auto", "cpu", "gpu"), "platform: auto, cpu or gpu"),
        ]
        for ok, what in bad:
            if not ok:
                raise ValueError(f"scaling config {what}")
        object.__setattr__(self, "devices", tuple(sorted({1, *self.devices})))

    def batches(self, k: int) -> list[tuple[str, int]]:
        """The (scaling type, batch) a run on ``k`` devices measures."""
        both = {"weak": k * self.per_device_batch, "strong": self.total_batch}
        return [(kind, both[kind]) for kind in SCALINGS if kind in self.scalings]

    def all_batches(self) -> list[int]:
        """Every batch any device count measures: the one-device run measures all of them."""
        return sorted({b for k in self.devices for _, b in self.batches(k)})


# ---- the worker: one process of one run --------------------------------------------------------------------


def _problem(backend: str, dtype: str, steps: int) -> Any:
    from sts_jax.bench.problem import BenchConfig, setup

    return setup(BenchConfig(backends=(backend,), dtype=dtype, steps=steps, batches=(1,)))


def _case(problem: Any, workload: str, batch: int) -> Any:
    """A function of no arguments that runs the workload once and returns its result arrays."""
    import numpy as np

    from sts_jax.controllers.pid_lqr import hybrid
    from sts_jax.tuning import ensemble
    from sts_jax.tuning import evaluator as tuning

    backend = problem.design_backend
    scn = dataclasses.replace(problem.scenario, sim=problem.sims[backend], trajectory=problem.trajectory)
    if workload == "ensemble":
        spec = dataclasses.replace(scn.config.ensemble, size=batch)
        ens = ensemble.sample(scn, spec, spec.test_seed)
        ev = tuning.Evaluator(scn, hybrid())

        def run() -> dict[str, Any]:
            c = ensemble.evaluate(ev, ens, problem.base)
            return {f: np.asarray(getattr(c, f)) for f in FIELDS}

        return run
    ev = tuning.Evaluator(scn, hybrid(), chunk=batch)
    alphas = np.linspace(0.0, 1.0, batch)

    def grid() -> dict[str, Any]:
        c = tuning.alpha_grid_search(ev, problem.base, alphas)
        return {f: np.asarray(getattr(c, f)) for f in FIELDS}

    return grid


def worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Run every case of ``spec`` in this process (``jax.distributed`` first where the environment asks for
    it); save each case's arrays (process 0) and return the timings."""
    import jax
    import numpy as np

    from sts_jax import compile_cache
    from sts_jax.tuning import distributed

    multi = distributed.initialize()
    jax.config.update("jax_enable_x64", spec["dtype"] == "float64")
    compile_cache.enable()
    devices = jax.devices()
    out: dict[str, Any] = {
        "processes": jax.process_count(),
        "process": jax.process_index(),
        "multi_process": multi,
        "devices": len(devices),
        "device_kind": devices[0].device_kind,
        "platform": devices[0].platform,
        "cases": [],
    }
    for backend in spec["backends"]:
        problem = _problem(backend, spec["dtype"], spec["steps"])
        for workload in spec["workloads"]:
            for batch in spec["batches"]:
                run = _case(problem, workload, batch)
                t0 = time.perf_counter()
                res = run()
                first = time.perf_counter() - t0
                times = []
                for _ in range(spec["repeats"]):
                    t0 = time.perf_counter()
                    res = run()
                    times.append(time.perf_counter() - t0)
                med = statistics.median(times)
                name = f"{backend}_{workload}_{batch}"
                if distributed.is_primary():
                    np.savez(Path(spec["folder"]) / f"{name}.npz", **res)
                out["cases"].append(
                    {
                        "backend": backend,
                        "workload": workload,
                        "batch": batch,
                        "steps": spec["steps"],
                        "first_call_s": first,
                        "times_s": times,
                        "median_s": med,
                        "steps_per_s": batch * spec["steps"] / med,
                        "fell": int(np.sum(res["diverged"])),
                    }
                )
    return out


# ---- the driver ---------------------------------------------------------------------------------------------


def gpu_count() -> int:
    """GPUs that ``nvidia-smi -L`` lists (0 where there is none or no ``nvidia-smi``)."""
    if shutil.which("nvidia-smi") is None:
        return 0
    try:
        listed = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=30, check=True)
    except (OSError, subprocess.SubprocessError):
        return 0
    return sum(1 for line in listed.stdout.splitlines() if line.startswith("GPU "))


BYTES_PER_STEP_STATE = 2 * 18
"""Values a rollout holds per simulated step in the estimate of :func:`batch_bytes`: its records (q, qd, tau:
18 per control sample) and as much again for the loop's working state. Measured against it: 1.0 MB per
4000-step float64 rollout on the CPU (``results/bench/cpu_2core_float64.json``), 1.15 MB estimated."""


def batch_bytes(batch: int, steps: int, dtype: str) -> int:
    """Estimated memory of ``batch`` closed-loop rollouts of ``steps`` steps held at once, bytes."""
    return batch * steps * BYTES_PER_STEP_STATE * (8 if dtype == "float64" else 4)


def device_memory_bytes(platform_: str) -> int | None:
    """Memory of one device: the host's physical memory for the CPU, the smallest GPU's ``memory.total``
    from ``nvidia-smi`` for a GPU; ``None`` where it cannot be read."""
    if platform_ == "cpu":
        try:
            return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
        except (ValueError, OSError, AttributeError):
            return None
    try:
        out = subprocess.run(
            ["nvidia-smi", "--query-gpu=memory.total", "--format=csv,noheader,nounits"],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        )
        mib = [int(x) for x in out.stdout.split()]
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return min(mib) * 2**20 if mib else None


def check_memory(cfg: ScalingConfig, platform_: str) -> None:
    """Raise ``ValueError`` (one line) if the largest batch one device runs cannot fit its memory by
    :func:`batch_bytes`: the one-device run measures every batch, so the largest must fit one device."""
    capacity = device_memory_bytes(platform_)
    batch = max(cfg.all_batches())
    need = batch_bytes(batch, cfg.steps, cfg.dtype)
    if capacity is not None and need > capacity:
        largest = capacity // batch_bytes(1, cfg.steps, cfg.dtype)
        raise ValueError(
            f"batch {batch}: {cfg.steps}-step {cfg.dtype} rollouts need about {need / 2**30:.3g} GiB on one device, "
            f"which has {capacity / 2**30:.3g} GiB (at most about {largest} rollouts at once)"
        )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return int(s.getsockname()[1])


def _env(platform_: str, visible: str, processes: int, process: int, port: int) -> dict[str, str]:
    """A worker's environment: its devices (``visible``: GPU ids, or the CPU device count) and its run."""
    env = {k: v for k, v in os.environ.items() if k not in DISTRIBUTED_ENV}
    if platform_ == "gpu":
        env.update(GPU_ENV, CUDA_VISIBLE_DEVICES=visible, JAX_PLATFORMS="cuda")
    else:
        flags = [f for f in env.get("XLA_FLAGS", "").split() if "xla_force_host_platform_device_count" not in f]
        env.update(
            JAX_PLATFORMS="cpu", XLA_FLAGS=" ".join([*flags, f"--xla_force_host_platform_device_count={visible}"])
        )
    if processes > 1:
        env.update(
            STS_JAX_COORDINATOR=f"localhost:{port}",
            STS_JAX_NUM_PROCESSES=str(processes),
            STS_JAX_PROCESS_ID=str(process),
        )
    return env


def exit_with_parent(poll_s: float = 0.5) -> None:
    """In a worker: exit as soon as the process that started it is gone (a daemon thread polls the parent pid),
    so a killed benchmark leaves no orphan running. A thread, not ``preexec_fn``: that would make every launch a
    ``fork`` of a process JAX runs threads in."""
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


_TMP_PREFIX = "sts_jax_scaling_"
"""Prefix of a run's temporary folder, ``<prefix><pid>_<random>``: a later run removes those of dead pids."""


def _remove_stale_folders() -> None:
    from sts_jax.report.write import pid_alive

    """Remove the temporary folders of benchmark runs whose process is gone (killed before it could clean up)."""
    for path in Path(tempfile.gettempdir()).glob(f"{_TMP_PREFIX}*_*"):
        pid = path.name[len(_TMP_PREFIX) :].split("_", 1)[0]
        if pid.isdigit() and not pid_alive(int(pid)):
            shutil.rmtree(path, ignore_errors=True)


def _launch(cfg: ScalingConfig, platform_: str, mode: str, k: int, folder: Path) -> dict[str, Any]:
    """Start one run (1 or ``k`` worker processes), wait for all, return process 0's report."""
    batches = cfg.all_batches() if k == 1 else sorted({b for _, b in cfg.batches(k)})
    spec = {
        "backends": list(cfg.backends),
        "workloads": list(cfg.workloads),
        "batches": batches,
        "dtype": cfg.dtype,
        "steps": cfg.steps,
        "repeats": cfg.repeats,
        "folder": str(folder),
    }
    processes = k if mode == "per_device" else 1
    port = _free_port()
    procs = []
    for i in range(processes):
        if platform_ == "gpu":
            visible = str(i) if mode == "per_device" else ",".join(str(d) for d in range(k))
        else:
            visible = "1" if mode == "per_device" else str(k)
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "sts_jax.bench.scaling", "--worker", json.dumps(spec)],
                env=_env(platform_, visible, processes, i, port),
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                start_new_session=True,
            )
        )
    deadline = time.monotonic() + cfg.timeout_s
    reports = []
    try:
        for p in procs:
            try:
                stdout, stderr = p.communicate(timeout=max(deadline - time.monotonic(), 1.0))
            except subprocess.TimeoutExpired:
                raise RuntimeError(f"{mode} on {k} device(s): a worker still ran after {cfg.timeout_s:g} s") from None
            if p.returncode != 0:
                tail = stderr.strip().splitlines()[-1:] or ["no output"]
                raise RuntimeError(f"{mode} on {k} device(s): a worker exited {p.returncode}: {tail[0]}")
            reports.append(json.loads(stdout.strip().splitlines()[-1]))
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, 9)
                p.wait()
    first = reports[0]
    if first["devices"] != k:
        raise RuntimeError(f"{mode} on {k} device(s): the run saw {first['devices']} device(s)")
    return first


def _compare(a: Path, b: Path) -> dict[str, Any]:
    """Whether two saved results are equal bit for bit (``equal_to_one_device``), and their largest relative
    difference (``max_rel_diff``)."""
    import numpy as np

    with np.load(a) as x, np.load(b) as y:
        equal = all(np.array_equal(x[f], y[f]) for f in x.files)
        rel = 0.0
        for f in x.files:
            u, v = x[f].astype(float), y[f].astype(float)
            finite = np.isfinite(u) & np.isfinite(v)
            if np.any(finite):
                scale = np.maximum(np.abs(v[finite]), np.finfo(float).tiny)
                rel = max(rel, float(np.max(np.abs(u[finite] - v[finite]) / scale)))
    return {"equal_to_one_device": bool(equal), "max_rel_diff": rel}


def speedups(cfg: ScalingConfig, runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each (mode, k, backend, workload, scaling type): throughput over one device's at the compared batch."""
    one = {
        (c["backend"], c["workload"], c["batch"]): c["steps_per_s"]
        for r in runs
        if r["mode"] == "one_process" and r["devices"] == 1
        for c in r["cases"]
    }
    rows = []
    for r in runs:
        for c in r["cases"]:
            k, b = r["devices"], c["batch"]
            for kind, batch in cfg.batches(k):
                if batch != b:
                    continue
                base_batch = cfg.per_device_batch if kind == "weak" else cfg.total_batch
                base = one.get((c["backend"], c["workload"], base_batch))
                rows.append(
                    {
                        "mode": r["mode"],
                        "devices": k,
                        "backend": c["backend"],
                        "workload": c["workload"],
                        "scaling": kind,
                        "batch": b,
                        "steps_per_s": c["steps_per_s"],
                        "speedup": c["steps_per_s"] / base if base else None,
                        "equal_to_one_device": c.get("equal_to_one_device"),
                        "max_rel_diff": c.get("max_rel_diff"),
                    }
                )
    return rows


def table(doc: dict[str, Any]) -> str:
    """The printed table: one row per (mode, devices, backend, workload, scaling)."""
    m = doc["machine"]
    lines = [
        f"scale-out on {m['devices_available']} x {m['device_kind']} ({m['platform']}), {doc['config']['dtype']}, "
        f"{doc['config']['steps']} steps",
        f"{'mode':<12} {'dev':>3} {'backend':<7} {'workload':<10} {'scaling':<7} {'B':>7} {'steps/s':>10} "
        f"{'speed-up':>8} {'equal':>6}",
    ]
    for r in doc["scaling"]:
        sp = "" if r["speedup"] is None else f"{r['speedup']:.2f}x"
        eq = "" if r["equal_to_one_device"] is None else ("yes" if r["equal_to_one_device"] else "no")
        lines.append(
            f"{r['mode']:<12} {r['devices']:>3} {r['backend']:<7} {r['workload']:<10} {r['scaling']:<7} "
            f"{r['batch']:>7} {r['steps_per_s']:>10.3g} {sp:>8} {eq:>6}"
        )
    return "\n".join(lines)


def run(cfg: ScalingConfig, out: Path | None = None, echo: Any = print) -> dict[str, Any]:
    """Run every mode and device count of ``cfg``; write the JSON to ``out`` (atomically, after every run).

    Raises:
        ValueError: More devices asked for than the machine has (GPUs), or a batch too large for one device's
            memory (:func:`check_memory`), before any worker starts.
    """
    from sts_jax import fileio

    available = gpu_count()
    platform_ = cfg.platform if cfg.platform != "auto" else ("gpu" if available else "cpu")
    if platform_ == "gpu" and max(cfg.devices) > available:
        raise ValueError(f"devices: {max(cfg.devices)} asked for, {available} GPU(s) here")
    check_memory(cfg, platform_)
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "config": dataclasses.asdict(cfg),
        "machine": {
            "platform": platform_,
            "devices_available": available if platform_ == "gpu" else os.cpu_count(),
            "device_kind": None,
            "host": platform.node(),
            "note": ""
            if platform_ == "gpu"
            else "CPU devices forced on one host share its cores: the code path, not a speed-up",
        },
        "runs": [],
        "scaling": [],
        "finished": False,
    }

    def save() -> None:
        doc["scaling"] = speedups(cfg, doc["runs"])
        if out is not None:
            fileio.write_text(out, json.dumps(doc, indent=1) + "\n")

    _remove_stale_folders()
    with tempfile.TemporaryDirectory(prefix=f"{_TMP_PREFIX}{os.getpid()}_") as tmp:
        saved: dict[tuple[str, int], Path] = {}
        for mode in cfg.modes:
            for k in cfg.devices:
                if mode == "per_device" and k == 1:
                    continue  # one process of one device is the one_process run
                folder = Path(tmp) / f"{mode}_{k}"
                folder.mkdir()
                t0 = time.perf_counter()
                rep = _launch(cfg, platform_, mode, k, folder)
                doc["machine"]["device_kind"] = rep["device_kind"]
                for c in rep["cases"]:
                    name = f"{c['backend']}_{c['workload']}_{c['batch']}.npz"
                    if k == 1:
                        saved[(name, 1)] = folder / name
                    elif (name, 1) in saved:
                        c.update(_compare(folder / name, saved[(name, 1)]))
                doc["runs"].append(
                    {
                        "mode": mode,
                        "devices": k,
                        "processes": rep["processes"],
                        "wall_s": time.perf_counter() - t0,
                        "cases": rep["cases"],
                    }
                )
                save()
                echo(f"{mode}: {k} device(s) done in {time.perf_counter() - t0:.0f} s")
    doc["finished"] = True
    save()
    echo(table(doc))
    return doc


def _ints(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: comma-separated whole numbers") from None


def _names(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def parser() -> argparse.ArgumentParser:
    """The command line (every option is a field of :class:`ScalingConfig`)."""
    d = ScalingConfig()
    p = argparse.ArgumentParser(prog="python -m sts_jax.bench.scaling", description=__doc__.split("\n\n")[0])
    p.add_argument("--devices", type=_ints, default=d.devices, help="device counts, e.g. 1,2,4,8")
    p.add_argument("--per-device-batch", type=int, default=d.per_device_batch, help="weak scaling: rollouts per device")
    p.add_argument("--total-batch", type=int, default=d.total_batch, help="strong scaling: rollouts in all")
    p.add_argument("--backends", type=_names, default=d.backends, help="planar,mjx")
    p.add_argument("--workloads", type=_names, default=d.workloads, help="ensemble,alpha_grid")
    p.add_argument("--modes", type=_names, default=d.modes, help="one_process,per_device")
    p.add_argument("--scalings", type=_names, default=d.scalings, help="weak,strong")
    p.add_argument("--dtype", default=d.dtype, help="float32 or float64")
    p.add_argument("--steps", type=int, default=d.steps, help="physics steps per rollout (1 kHz)")
    p.add_argument("--repeats", type=int, default=d.repeats, help="warm calls timed")
    p.add_argument("--platform", default=d.platform, help="auto, cpu or gpu")
    p.add_argument("--timeout", dest="timeout_s", type=float, default=d.timeout_s, help="limit of one worker run (s)")
    p.add_argument("--out", type=Path, default=None, help="the JSON file to write")
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2: a bad option, before any worker starts)."""
    args = parser().parse_args(argv)
    if args.worker is not None:
        exit_with_parent()
        print(json.dumps(worker(json.loads(args.worker))))
        return 0
    try:
        cfg = ScalingConfig(**{f.name: getattr(args, f.name) for f in dataclasses.fields(ScalingConfig)})
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    # SIGTERM unwinds like Ctrl-C: the workers are killed and the temporary folder removed on the way out.
    previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        run(cfg, args.out)
    except (ValueError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2 if isinstance(e, ValueError) else 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


def _exit_on_sigterm(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)


if __name__ == "__main__":
    sys.exit(main())
