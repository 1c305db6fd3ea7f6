"""The exported laws' time per control sample in C and in the NumPy runtime:
``python -m sts_jax.bench.c_law [--controller FILE ...] [--repeats 21] [--out FILE]``.

For each export (default: the paper study's PID, LQR and Hybrid and the TVLQR study's TVLQR_paper, given the
``[hardware]`` defaults' safety and start blocks where they have none, so the safety layer's checks are timed
too) it writes the C law (:mod:`sts_jax.export.c_source`), compiles it with the system compiler at -O2 and
times (a) the C law over all the reference's samples in one call (``run``: the law's own cost, no Python),
``repeats`` times, median; (b) one ``ctypes`` call per sample (what a Python loop around the C law pays);
(c) the NumPy runtime's ``torque`` per sample. The contact study's LQG laws (format ``sts_jax.contact_lqg/1``,
estimator included) are timed the same way in C (tables cut to their first 500 samples) and in NumPy. The
readings are the reference with a fixed, seeded offset
per joint (about 0.2 deg, 0.6 deg/s rms): no fault fires. Prints a table and writes a JSON file (atomically).

Speed is reported, never asserted; the machine's CPU is named in the file.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from sts_jax.export import c_runtime, limits, runtime
from sts_jax.fileio import write_text

SCHEMA = "sts_jax.bench.c_law/1"
ROOT = Path(__file__).resolve().parents[2]
DEFAULT = (
    ROOT / "results" / "paper" / "controllers" / "PID.json",
    ROOT / "results" / "paper" / "controllers" / "LQR.json",
    ROOT / "results" / "paper" / "controllers" / "Hybrid.json",
    ROOT / "results" / "tvlqr" / "controllers" / "TVLQR_paper.json",
)
LQG_DEFAULT = (
    ROOT / "results" / "contact_design" / "controllers" / "contact_lqg_ideal.json",
    ROOT / "results" / "contact_design" / "controllers" / "contact_lqg_realistic.json",
)
LQG_SAMPLES = 500
"""Samples the contact LQG's C tables are cut to for the benchmark (the whole law is a 70 MB source)."""


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def with_hardware(ctrl: runtime.ExportedController, doc: dict[str, Any]) -> runtime.ExportedController:
    """``ctrl`` with the ``[hardware]`` defaults' safety and start blocks where its export has none."""
    if "max_torque_rate_Nm_per_s" in ctrl.safety:
        return ctrl
    hard = limits.harden(doc, ctrl.q_ref)
    ctrl.safety = {
        **hard["safety"],
        "joint_range_rad": np.asarray(hard["safety"]["joint_range_rad"], dtype=float),
    }
    ctrl.start_info = hard["start"]
    return ctrl


def _us(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def measure(path: Path, repeats: int, folder: Path) -> dict[str, Any]:
    """One export's times per sample, us (see the module docstring)."""
    ctrl = with_hardware(runtime.load(path), json.loads(path.read_text()))
    law = c_runtime.build_law(ctrl, folder, path.stem)
    n = ctrl.samples
    rng = np.random.default_rng(0)
    q = ctrl.q_ref + rng.normal(0.0, 0.003, ctrl.tau_limit.size)  # one offset per joint: smooth readings
    qd = ctrl.qd_ref + rng.normal(0.0, 0.01, ctrl.tau_limit.size)
    k = np.arange(n)
    runs = []
    for _ in range(repeats):
        law.reset()
        t0 = time.perf_counter()
        _, codes = law.run(k, q, qd)
        runs.append((time.perf_counter() - t0) / n * 1e6)
    law.reset()
    t0 = time.perf_counter()
    for i in range(n):
        law.torque(i, q[i], qd[i])
    per_call = (time.perf_counter() - t0) / n * 1e6
    ctrl.reset()
    t0 = time.perf_counter()
    for i in range(n):
        ctrl.torque(i, q[i], qd[i])
    numpy_us = (time.perf_counter() - t0) / n * 1e6
    return {
        "kind": ctrl.kind,
        "samples": n,
        "faults": int(np.count_nonzero(codes)),
        "c_run_us_per_sample_median": statistics.median(runs),
        "c_run_us_per_sample_min": min(runs),
        "c_ctypes_call_us_per_sample": per_call,
        "numpy_runtime_us_per_sample": numpy_us,
    }


def measure_lqg(path: Path, repeats: int, folder: Path) -> dict[str, Any]:
    """The contact LQG law's times per sample, us: the C law (tables cut to :data:`LQG_SAMPLES`) over them in
    one call, median of ``repeats``, and the NumPy runtime's ``command``; the measurements are the nominal's
    (C X[k]) with a seeded offset."""
    from sts_jax.export import lqg_c, lqg_runtime

    law = lqg_runtime.load(path)
    n = min(LQG_SAMPLES, law.samples)
    c_law = lqg_c.build(path, folder, samples=n)
    y = law.X[:n] @ law.C.T + np.random.default_rng(0).normal(0.0, 1e-3, law.C.shape[0])
    k = np.arange(n)
    runs = []
    for _ in range(repeats):
        c_law.reset()
        t0 = time.perf_counter()
        c_law.run(k, y)
        runs.append((time.perf_counter() - t0) / n * 1e6)
    law.reset()
    t0 = time.perf_counter()
    for i in range(n):
        law.command(i, y[i])
    numpy_us = (time.perf_counter() - t0) / n * 1e6
    return {
        "kind": "contact_lqg",
        "samples": n,
        "faults": 0,
        "c_run_us_per_sample_median": statistics.median(runs),
        "c_run_us_per_sample_min": min(runs),
        "c_ctypes_call_us_per_sample": None,
        "numpy_runtime_us_per_sample": numpy_us,
    }


def main(argv: list[str] | None = None) -> int:
    """Time the laws the flags name, print the table, write the JSON; the exit status."""
    p = argparse.ArgumentParser(prog="python -m sts_jax.bench.c_law", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--controller", type=Path, action="append", default=None, help="an export's JSON (repeatable)")
    p.add_argument("--repeats", type=int, default=21, help="timed C runs over the whole reference (median)")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "c_law.json", help="JSON file")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    if c_runtime.compiler() is None:
        print("error: no C compiler (set $CC or put cc on the PATH)", file=sys.stderr)
        return 2
    res: dict[str, Any] = {"schema": SCHEMA, "cpu": _cpu(), "compiler": c_runtime.compiler(), "laws": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.controller or [*DEFAULT, *(p for p in LQG_DEFAULT if p.exists())]:
            try:
                lqg = json.loads(path.read_text()).get("format") == "sts_jax.contact_lqg/1"
                res["laws"][path.stem] = (measure_lqg if lqg else measure)(path, args.repeats, Path(tmp))
            except (ValueError, RuntimeError, OSError) as e:
                print(f"error: {e}", file=sys.stderr)
                return 2
    write_text(args.out, json.dumps(res, indent=1) + "\n")
    print(f"{'law':<22} {'C run us':>9} {'C ctypes us':>12} {'NumPy us':>9}   ({res['cpu']})")
    for name, r in res["laws"].items():
        print(
            f"{name:<22} {r['c_run_us_per_sample_median']:>9.3f} {_us(r['c_ctypes_call_us_per_sample']):>12} "
            f"{r['numpy_runtime_us_per_sample']:>9.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
