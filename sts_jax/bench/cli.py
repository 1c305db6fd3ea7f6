"""Benchmark: ``python -m sts_jax.bench [--tiny] [--batches 1,16,64,256] [--backends mjx,planar] [--dtype D] ...``

The command line over the library: :func:`parser` reads the flags, :func:`config_from_args` turns them into a
:class:`~sts_jax.bench.problem.BenchConfig`, :func:`main` runs :func:`sts_jax.bench.report.run`, prints
:func:`~sts_jax.bench.table.format_table` and writes the JSON. ``--dtype both`` runs float32 in a child
process first (:func:`float32_child_argv`); the hidden ``--drift-worker`` serves
:func:`sts_jax.bench.drift.bench_drift`'s subprocess.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Any

import jax

from sts_jax.bench.drift import drift_worker
from sts_jax.bench.problem import DTYPES, GRAD_MODES, SECTIONS, BenchConfig, tiny_config
from sts_jax.bench.report import run
from sts_jax.bench.table import format_table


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


def _pairs(s: str) -> tuple[tuple[int, int], ...]:
    try:
        return tuple((int(b), int(n)) for b, n in (x.split(":") for x in s.split(",") if x.strip()))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected B:steps pairs, comma-separated (e.g. 65536:1000), got {s!r}") from e


def _words(s: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in s.split(",") if x.strip())


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m sts_jax.bench``."""
    p = argparse.ArgumentParser(prog="python -m sts_jax.bench", description=(__doc__ or "").splitlines()[0])
    p.add_argument(
        "--tiny",
        action="store_true",
        help="the CI configuration (200 steps, B 1,4 by both paths, one repeat, one backend: planar if available, "
        "gradients at B=1, a 4-member ensemble)",
    )
    p.add_argument("--batches", type=_ints, default=None, help="batch sizes (default 1,16,64,256)")
    p.add_argument("--backends", type=_names, default=None, help="simulator backends (default mjx,planar)")
    p.add_argument(
        "--dtype",
        choices=[*DTYPES, "both"],
        default="float64",
        help="precision; 'both' runs float32 in a subprocess first, then float64 here (two files)",
    )
    p.add_argument("--steps", type=int, default=None, help="steps per rollout at 1 kHz (default 4000)")
    p.add_argument("--repeats", type=int, default=None, help="timed calls per measurement (default 3)")
    p.add_argument(
        "--grad-batch", type=int, default=None, help="second batch size for gradients (0: B=1 only; default 16)"
    )
    p.add_argument("--threads", type=int, default=None, help="mujoco.rollout threads (default: the cores)")
    p.add_argument("--alpha", type=float, default=None, help="blend weight (default 0.65)")
    p.add_argument("--no-drift", action="store_true", help="skip the float32-vs-float64 comparison")
    p.add_argument("--no-gradients", action="store_true", help="skip the gradient section")
    p.add_argument("--no-native", action="store_true", help="skip the native MuJoCo baselines")
    p.add_argument(
        "--reduce",
        action="store_true",
        help="also time the reduced path (per-lane J inputs only, no per-step records) at every batch the "
        "full-record path runs",
    )
    p.add_argument(
        "--full-max-batch",
        type=int,
        default=None,
        help="largest batch of the full-record path and the native baselines; larger batches run the reduced "
        "path only (default 4096)",
    )
    p.add_argument(
        "--steps-at",
        type=_pairs,
        default=None,
        help="other rollout lengths at some batch sizes, B:steps comma-separated (e.g. 65536:1000)",
    )
    p.add_argument(
        "--grad-modes",
        type=_words,
        default=None,
        help=f"what the gradient section times, comma-separated (default all: {','.join(GRAD_MODES)})",
    )
    p.add_argument(
        "--ensemble",
        type=_ints,
        default=None,
        help="members of each timed ensemble of the three paper controllers, comma-separated (default 64; "
        "0: none), e.g. 64,10000",
    )
    p.add_argument(
        "--ensemble-backends", type=_names, default=None, help="backends of the ensemble section (default: the first)"
    )
    p.add_argument(
        "--sections",
        type=_words,
        default=None,
        help=f"sections to run, in this order (default {','.join(SECTIONS)})",
    )
    p.add_argument(
        "--deadline",
        type=float,
        default=None,
        help="seconds after which no new measurement starts; the rest is marked 'not measured: deadline'",
    )
    p.add_argument(
        "--keep-going",
        action="store_true",
        help="record a measurement that fails as 'failed: ...' and go on (e.g. out of device memory)",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="JSON file (default results/bench/<device kind or host>_<dtype>.json)"
    )
    p.add_argument("--drift-worker", default=None, help=argparse.SUPPRESS)
    p.add_argument("--drift-gains", default=None, help=argparse.SUPPRESS)
    return p


def config_from_args(args: argparse.Namespace, dtype: str) -> BenchConfig:
    """The configuration the parsed flags ask for, in precision ``dtype``.

    Args:
        args: :func:`parser`'s result.
        dtype: ``"float64"`` or ``"float32"``.

    Returns:
        :func:`~sts_jax.bench.problem.tiny_config` (``--tiny``) or the default configuration, with the given
        flags set.

    Raises:
        ValueError: A flag's value is out of range (:class:`~sts_jax.bench.problem.BenchConfig`).
    """
    cfg = tiny_config() if args.tiny else BenchConfig()
    given = {
        "batches": args.batches,
        "backends": args.backends,
        "steps": args.steps,
        "repeats": args.repeats,
        "grad_batch": args.grad_batch,
        "native_threads": args.threads,
        "alpha": args.alpha,
        "full_max_batch": args.full_max_batch,
        "steps_at": args.steps_at,
        "grad_modes": args.grad_modes,
        "ensemble_sizes": None if args.ensemble is None else tuple(n for n in args.ensemble if n),
        "ensemble_backends": args.ensemble_backends,
        "sections": args.sections,
        "deadline_s": args.deadline,
    }
    over: dict[str, Any] = {k: v for k, v in given.items() if v is not None}
    if args.backends is not None:
        over["max_backends"] = None
    for flag, field, value in (
        (args.no_drift, "drift", False),
        (args.no_gradients, "gradients", False),
        (args.no_native, "native", False),
        (args.reduce, "reduce", True),
        (args.keep_going, "keep_going", True),
    ):
        if flag:
            over[field] = value
    return dataclasses.replace(cfg, dtype=dtype, **over)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark as the flags say, print the table, write the JSON.

    Args:
        argv: The flags (``None``: ``sys.argv[1:]``).

    Returns:
        The exit status.
    """
    p = parser()
    args = p.parse_args(argv)
    dtypes = list(DTYPES[::-1]) if args.dtype == "both" else [args.dtype]
    try:
        cfgs = {d: config_from_args(args, d) for d in dtypes}
    except ValueError as e:
        p.error(str(e))
    if args.out is not None and args.drift_worker is None:
        from sts_jax.report.write import OutputError, check_file_writable

        try:  # before any work: a path under a file, or a folder that cannot be written
            check_file_writable(args.out)
        except OutputError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    if args.drift_worker is not None:
        jax.config.update("jax_enable_x64", args.dtype == "float64")
        return drift_worker(args.drift_worker, cfgs[args.dtype], args.drift_gains)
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
    jax.config.update("jax_default_matmul_precision", "highest")  # no TF32 on a GPU (as python -m sts_jax.tune)
    res = run(cfgs[dtype], args.out, echo=lambda s: print(f"[bench] {s}", file=sys.stderr, flush=True))
    print(format_table(res))
    return 0


def float32_child_argv(argv: list[str], out: Path | None) -> list[str]:
    """The arguments of ``--dtype both``'s float32 run.

    Args:
        argv: The parent's flags.
        out: The child's JSON file, or ``None`` (the default for float32).

    Returns:
        ``argv`` with ``--dtype float32 --no-drift`` (the float64 run compares the precisions) and, if given,
        ``--out`` replaced by ``out``.
    """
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
