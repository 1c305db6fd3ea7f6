"""The contact-plant population of a study's final controllers, at scale:
``python -m sts_jax.bench.contact_population [--members 10000] [--chunk 2048] [--out FILE]``.

Rebuilds the ``contact_robust`` study's designs from its committed summary (the nominal search's offsets and
each loop's robust design: no search is rerun; the re-plan, the nominal's rollout, the linearisation and the
two LQG designs are recomputed, as the study makes them), draws ``--members`` wearers from the config's
``[ensemble]`` with its test seed (a larger draw than the study's 32), and rolls out every final controller
on all of them in chunks of ``--chunk`` (one compile per loop and chunk shape). Prints and writes (JSON,
atomically) per controller the stand rate over all members and over those whose torque headroom fits, and
the wall time of the rollouts (compilation apart: the first chunk is timed apart from the rest).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from sts_jax import scenario
from sts_jax.config import loader
from sts_jax.fileio import write_text
from sts_jax.studies import contact_design
from sts_jax.studies import contact_robust as study
from sts_jax.studies import contact_robust_report as report
from sts_jax.tuning import ensemble

SCHEMA = "sts_jax.bench.contact_population/1"


def controllers(summary: dict[str, Any], theta_nominal: np.ndarray) -> dict[str, tuple[str, np.ndarray, float]]:
    """The study's final controllers from its summary: per loop the contact LQG and each robust design
    (its PD and, where alpha* is inside (0, 1), its Hybrid), as ``(loop, design vector, alpha)``."""
    out: dict[str, tuple[str, np.ndarray, float]] = {}
    for loop in ("ideal", "realistic"):
        out[f"Contact LQG ({loop})"] = (loop, theta_nominal, 1.0)
        found = summary["robust_search"].get(loop)
        if found is None:
            continue
        theta = vector(found["design"])
        out[f"Robust PD ({loop})"] = (loop, theta, 0.0)
        a = summary["blend_alpha"]["alpha_star"].get(loop)
        if a is not None and 0.0 < a < 1.0:
            out[f"Hybrid alpha* {a:g} ({loop})"] = (loop, theta, float(a))
    return out


def vector(design: dict[str, Any]) -> np.ndarray:
    """The design vector of a summary's design (:func:`sts_jax.studies.contact_robust_report.design_of`)."""
    off = np.stack([design["offsets_deg"][j] for j in ("hip", "knee", "ankle")], axis=1).reshape(-1)
    gains = np.log([design["gain_factor"][j] for j in ("hip", "knee", "ankle")])
    return np.concatenate([off, gains, [design["feedforward_share"]]])


def _part(pop: study.Members, lo: int, chunk: int, n: int) -> study.Members:
    """Members lo ... lo + chunk - 1, the last chunk padded with its last member (one shape for all)."""
    idx = np.arange(lo, min(lo + chunk, n))
    return pop.take(np.pad(idx, (0, chunk - idx.size), mode="edge"))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sts_jax.bench.contact_population", description=__doc__)
    p.add_argument("--members", type=int, default=10000)
    p.add_argument("--chunk", type=int, default=2048)
    p.add_argument("--config", type=Path, default=loader.config_dir() / "contact_robust.toml")
    p.add_argument("--summary", type=Path, default=Path("results/contact_robust/summary.json"))
    p.add_argument("--out", type=Path, default=Path("results/bench/contact_population.json"))
    p.add_argument(
        "--controllers",
        default="",
        help="only the controllers whose name contains one of these comma-separated words (default: all)",
    )
    args = p.parse_args(argv)
    if args.members < 1 or args.chunk < 1:
        p.error(f"--members and --chunk must be >= 1, got {args.members} and {args.chunk}")
    if not args.summary.is_file():
        p.error(f"--summary {args.summary}: not found (run python -m sts_jax.tune --config contact_robust)")
    jax.config.update("jax_enable_x64", True)
    summary = json.loads(args.summary.read_text())
    cfg = loader.load(args.config)
    t0 = time.perf_counter()
    scn = contact_design.horizon(scenario.build(cfg), cfg.contact_design.horizon_s)
    theta_nominal = vector(summary["nominal_search"]["design"])
    k = len(summary["nominal_search"]["knots_s"]) - 3
    got = contact_design.designed(scn, offsets_deg=theta_nominal[: 3 * k])
    design_s = time.perf_counter() - t0
    spec = dataclasses.replace(cfg.ensemble, size=args.members)
    pop = study.Members.of(ensemble.sample(scn, spec, spec.test_seed))
    seat_off = summary["headroom"]["window_from_s"] or 0.0
    parts = [_part(pop, lo, args.chunk, args.members) for lo in range(0, args.members, args.chunk)]
    need = np.concatenate([study.headroom(scn, got, part, seat_off) for part in parts])[: args.members]
    fits = report.feasible(need)
    benches = {s.name: study.Bench(got, s, scn) for s in got.specs}
    rows: dict[str, Any] = {}
    result = {
        "schema": SCHEMA,
        "device": str(jax.devices()[0].device_kind),
        "members": args.members,
        "chunk": args.chunk,
        "feasible_members": int(fits.sum()),
        "design_s": design_s,
        "controllers": rows,
    }
    words = [w.strip() for w in args.controllers.split(",") if w.strip()]
    chosen = {k: v for k, v in controllers(summary, theta_nominal).items() if not words or any(w in k for w in words)}
    for name, (loop, theta, a) in chosen.items():
        stood, times = [], []
        for lo, part in zip(range(0, args.members, args.chunk), parts):
            t1 = time.perf_counter()
            out = benches[loop].members(theta, a, part)
            times.append(time.perf_counter() - t1)
            stood.append(out["stood"][: min(args.chunk, args.members - lo)])
        s = np.concatenate(stood).astype(bool)
        rows[name] = {
            "loop": loop,
            "alpha": a,
            "stand_rate": float(s.mean()),
            "stand_rate_feasible": float(s[fits].mean()) if fits.any() else None,
            "first_chunk_s": times[0],
            "other_chunks_s": float(sum(times[1:])),
            "wall_s": float(sum(times)),
        }
        print(
            f"{name:32s} {100 * s.mean():5.1f} % stand ({100 * rows[name]['stand_rate_feasible']:5.1f} % of those "
            f"that fit), {sum(times):7.1f} s",
            flush=True,
        )
        write_text(args.out, json.dumps(result, indent=2) + "\n")  # after each one: a stopped run keeps them
    write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
