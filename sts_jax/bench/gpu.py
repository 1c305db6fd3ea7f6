"""The GPU measurement as one command: ``python -m sts_jax.bench.gpu --out DIR [--budget S] [--shrink]``.

Runs, within ``--budget`` seconds of wall time in all, three benchmark processes one after another
(:func:`plan`), each ``python -m sts_jax.bench`` with its own hard time limit and a ``--deadline`` inside it
(no measurement starts after it; the process saves its JSON after every measurement, so one stopped at its
limit keeps what it measured and marks the rest ``"not measured: deadline"``):

1. ``tiny``: the CI configuration (``--tiny``) as a sanity check of the installation on the device;
2. ``float32`` and 3. ``float64``: both backends at B = 1 (full records and reduced), 4096 and 65536 (reduced
   only; 65536 over 1000 steps, the others over the whole 4000), the 64- and the 10^4-member ensembles of
   the three paper controllers, and the all-gains gradient against the forward rollout at B = 1 and 64. The
   float32 process runs the gradients before the ensembles and the float64 one the ensembles first, so each
   is tried early once. No native baselines (they are CPU code) and no drift (measured on the CPU).

Each step's time is the budget left shared among the steps left (:data:`WEIGHTS`), so a step that ends early
leaves its time to the next. Files in ``DIR`` (at most 5): ``runner.json`` (the card from ``nvidia-smi``,
versions, each step's command, limits, exit status and wall time, and a headline of the numbers), ``tiny.json``
and ``bench_<card>_<dtype>.json`` per precision; the caller tees the output to a log beside them.
``--shrink`` (or ``STS_JAX_BENCH_SHRINK=1``) makes every size tiny (planar only, B 1/4/16, 100 steps,
ensembles of 4 and 8) and the default budget 50 s, to check this logic on a CPU in under a minute.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib.metadata
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

SCHEMA = "sts_jax.bench.gpu/1"
"""Identifies the layout of ``runner.json``."""

WEIGHTS = {"tiny": 0.10, "float32": 0.42, "float64": 0.48}
"""Share of the time left that each step gets when it starts (of the steps left)."""

CAPS_S = {"tiny": 45.0}
"""Most seconds a step may take whatever the budget."""

RESERVE = 0.2
"""Fraction of a step's time kept after its deadline for the last measurement to finish and be saved."""

FULL: dict[str, Any] = {
    "backends": "mjx,planar",
    "batches": "1,4096,65536",
    "steps_at": "65536:1000",
    "grad_batch": 64,
    "ensemble": "64,10000",
    "repeats": 2,
    "budget_s": 390.0,
    "min_step_s": 20.0,
}
"""Sizes of the real run."""

SHRUNK: dict[str, Any] = {
    "backends": "planar",
    "batches": "1,4,16",
    "steps_at": "16:50",
    "steps": 100,
    "grad_batch": 2,
    "ensemble": "4,8",
    "repeats": 1,
    "budget_s": 50.0,
    "min_step_s": 3.0,
}
"""Sizes of ``--shrink``: every one tiny, for checking the runner on a CPU."""


class Step(NamedTuple):
    """One benchmark process of the run.

    Attributes:
        name: ``tiny``, ``float32`` or ``float64``.
        argv: Its flags to ``python -m sts_jax.bench`` (``--deadline`` and ``--out`` are added when it starts).
        out: Its JSON file's name in the output folder.
    """

    name: str
    argv: list[str]
    out: str


def card() -> dict[str, Any]:
    """The GPU as ``nvidia-smi`` names it (name, memory, driver, max SM clock, power limit) and a file-name slug;
    ``{"name": None, "slug": "cpu-<host>"}`` where there is no ``nvidia-smi``."""
    fields = "name,memory.total,driver_version,clocks.max.sm,power.limit"
    try:
        out = subprocess.run(
            ["nvidia-smi", f"--query-gpu={fields}", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        out = ""
    if not out:
        return {"name": None, "slug": "cpu-" + _slug(socket.gethostname())}
    gpus = [dict(zip(fields.split(","), (x.strip() for x in line.split(",")))) for line in out.splitlines()]
    return {"name": gpus[0]["name"], "count": len(gpus), "gpus": gpus, "slug": _slug(gpus[0]["name"])}


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-") or "host"


def plan(slug: str, shrink: bool = False) -> list[Step]:
    """The run's steps (see the module docstring).

    Args:
        slug: The card's name as it goes into file names.
        shrink: Every size tiny (:data:`SHRUNK`).

    Returns:
        The steps, in order.
    """
    z = SHRUNK if shrink else FULL
    common = [
        *("--backends", z["backends"], "--batches", z["batches"], "--full-max-batch", "1", "--reduce"),
        *("--steps-at", z["steps_at"], "--repeats", str(z["repeats"]), "--no-native", "--no-drift"),
        *("--grad-batch", str(z["grad_batch"]), "--grad-modes", "J_gains,gains_reverse"),
        *("--ensemble", z["ensemble"], "--keep-going"),
        *(("--steps", str(z["steps"])) if "steps" in z else ()),
    ]
    tiny = [
        *("--tiny", "--no-drift", "--grad-modes", "J_gains,gains_reverse", "--keep-going"),
        *("--sections", "throughput,native,ensemble,gradients"),
    ]
    if shrink:
        tiny += ["--steps", "50", "--ensemble", "2"]
    return [
        Step("tiny", tiny, "tiny.json"),
        Step(
            "float32",
            [*common, "--dtype", "float32", "--sections", "throughput,gradients,ensemble"],
            f"bench_{slug}_float32.json",
        ),
        Step(
            "float64",
            [*common, "--dtype", "float64", "--sections", "throughput,ensemble,gradients"],
            f"bench_{slug}_float64.json",
        ),
    ]


def step_time(name: str, left_s: float, names_left: Sequence[str]) -> float:
    """Seconds step ``name`` gets: its weight's share of ``left_s`` among the steps left, at most its cap.

    Args:
        name: The step.
        left_s: Seconds left of the budget.
        names_left: This step and those after it.

    Returns:
        Its wall-time limit, s.
    """
    share = left_s * WEIGHTS[name] / sum(WEIGHTS[n] for n in names_left)
    return min(share, CAPS_S.get(name, share))


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for pkg in ("sts_jax", "jax", "jaxlib", "jax-cuda13-plugin", "jax-cuda12-plugin", "mujoco", "mujoco-mjx", "numpy"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def _run_child(argv: list[str], limit_s: float) -> tuple[int | None, float]:
    """``python -m sts_jax.bench argv`` in its own process group, stopped (SIGTERM, then SIGKILL) at ``limit_s``.

    Returns:
        (exit status, or ``None`` if it was stopped at its limit; wall time in s).
    """
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "sts_jax.bench", *argv], start_new_session=True)
    try:
        return proc.wait(timeout=max(limit_s, 1.0)), time.monotonic() - t0
    except subprocess.TimeoutExpired:
        for sig, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 30.0)):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
            try:
                proc.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
        return None, time.monotonic() - t0


def headline(res: dict[str, Any]) -> dict[str, Any]:
    """The numbers worth reading first from one benchmark JSON: steps/s per backend, path and B; each
    ensemble's warm and cold time; the all-gains reverse gradient over the forward; marks where not measured.

    Args:
        res: A ``python -m sts_jax.bench`` JSON document (finished or not).

    Returns:
        ``{dtype, device, finished, not_measured, throughput: {backend: {path: {B: steps/s or mark}}},
        ensemble: {backend: {N: {evaluation_warm_s, cold_total_s, compile_s, sample_s} or mark}},
        gains_reverse_over_forward: {backend: {B: ratio or mark}}}``.
    """
    from sts_jax.bench.budget import measured

    def rate(t: Any) -> Any:
        return {"steps_per_s": t["steps_per_s"], "steps": t["steps"]} if measured(t) else t

    out: dict[str, Any] = {
        "dtype": res.get("dtype"),
        "device": res.get("machine", {}).get("device_kind"),
        "finished": res.get("finished"),
        "not_measured": res.get("not_measured"),
        "throughput": {},
        "ensemble": {},
        "gains_reverse_over_forward": {},
    }
    for path, key in (("full", "throughput"), ("reduced", "throughput_reduced")):
        for backend, per_b in res.get(key, {}).items():
            out["throughput"].setdefault(backend, {})[path] = {B: rate(t) for B, t in per_b.items()}
    for backend, per_n in res.get("ensemble", {}).items():
        out["ensemble"][backend] = {
            n: {k: e[k] for k in ("evaluation_warm_s", "cold_total_s", "compile_s", "sample_s")} if measured(e) else e
            for n, e in per_n.items()
        }
    for backend, per_b in res.get("gradients", {}).items():
        out["gains_reverse_over_forward"][backend] = {
            B: g.get("ratios_to_forward", {}).get("gains_reverse", g.get("gains_reverse")) if measured(g) else g
            for B, g in per_b.items()
        }
    return out


def run(out_dir: Path, budget_s: float | None = None, shrink: bool = False) -> dict[str, Any]:
    """Run every step of :func:`plan` within ``budget_s`` s, writing ``runner.json`` after each change.

    Args:
        out_dir: Where the files go (created).
        budget_s: Wall time for everything, s (default :data:`FULL`'s or :data:`SHRUNK`'s).
        shrink: Every size tiny (checking the runner on a CPU).

    Returns:
        ``runner.json``'s content.
    """
    from sts_jax.report.tables import write_json

    t0 = time.monotonic()
    z = SHRUNK if shrink else FULL
    budget = float(z["budget_s"] if budget_s is None else budget_s)
    out_dir.mkdir(parents=True, exist_ok=True)
    gpu = card()
    steps = plan(gpu["slug"], shrink)
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "budget_s": budget,
        "shrink": shrink,
        "card": gpu,
        "host": socket.gethostname(),
        "cpu_count": os.cpu_count(),
        "versions": _versions(),
        "steps": [{"name": s.name, "out": s.out, "status": "not run yet"} for s in steps],
        "headline": {},
    }

    def save() -> None:
        doc["wall_s"] = time.monotonic() - t0
        write_json(out_dir / "runner.json", doc)

    def say(msg: str) -> None:
        print(f"[gpu {time.monotonic() - t0:6.1f} s] {msg}", flush=True)

    say(f"card {gpu['name'] or 'none (CPU)'}; budget {budget:.0f} s{' (shrunk sizes)' if shrink else ''}")
    save()
    for i, (step, rec) in enumerate(zip(steps, doc["steps"])):
        left = budget - (time.monotonic() - t0)
        limit = step_time(step.name, left, [s.name for s in steps[i:]])
        if limit < z["min_step_s"]:
            rec["status"] = f"not run: budget ({left:.0f} s left)"
            say(f"{step.name}: {rec['status']}")
            save()
            continue
        deadline = max(limit * (1.0 - RESERVE), 1.0)
        path = out_dir / step.out
        argv = [*step.argv, "--deadline", f"{deadline:.0f}", "--out", str(path)]
        rec.update(
            {
                "argv": argv,
                "limit_s": limit,
                "deadline_s": deadline,
                "started_s": time.monotonic() - t0,
                "status": "running",
            }
        )
        say(f"{step.name}: limit {limit:.0f} s, deadline {deadline:.0f} s: python -m sts_jax.bench {' '.join(argv)}")
        save()
        rc, wall = _run_child(argv, limit)
        rec.update({"rc": rc, "wall_s": wall})
        rec["status"] = "ok" if rc == 0 else ("stopped at its limit" if rc is None else f"failed (exit status {rc})")
        res = _read(path)
        rec["file_written"] = res is not None
        if res is not None:
            doc["headline"][step.name] = headline(res)
            if rc != 0:  # the child printed no table: print what it saved
                with contextlib.suppress(Exception):
                    from sts_jax.bench.table import format_table

                    print(format_table(res), flush=True)
        say(f"{step.name}: {rec['status']} after {wall:.0f} s")
        save()
    say(f"done; {out_dir / 'runner.json'}")
    return doc


def _read(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring).

    Args:
        argv: The flags (``None``: ``sys.argv[1:]``).

    Returns:
        The exit status (0 once ``runner.json`` is written, whatever each step's outcome).
    """
    p = argparse.ArgumentParser(prog="python -m sts_jax.bench.gpu", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="folder for the JSON files (e.g. $OUT)")
    p.add_argument("--budget", type=float, default=None, help="seconds for everything (default 390; --shrink 50)")
    p.add_argument("--shrink", action="store_true", help="every size tiny, to check the runner on a CPU")
    args = p.parse_args(argv)
    shrink = args.shrink or os.environ.get("STS_JAX_BENCH_SHRINK", "") not in ("", "0")
    run(args.out, args.budget, shrink)
    return 0


if __name__ == "__main__":
    sys.exit(main())
