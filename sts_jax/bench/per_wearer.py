"""Per-wearer design against one law for all, on the contact plant's held-out wearers:
``python -m sts_jax.bench.per_wearer [--members 8] [--out FILE]``.

Rebuilds the ``contact_robust`` study's nominal design and its robust PD for the ideal loop from the committed
summary (no search is rerun), then for each of the first ``--members`` held-out wearers (``[ensemble]``'s test
seed, the study's members in the study's order) re-makes the design from that wearer's body mass and stature
alone (:func:`sts_jax.studies.contact_robust.per_wearer`: the package's segment proportions, the reference
re-planned for that body, the robust PD's rollout about it as the nominal, both LQG laws redesigned along it)
and rolls out, on the wearer's actual body (its segment masses, lengths, CoM offsets and side asymmetry, which
mass and stature do not give):

* ``Per-wearer PD (ideal)``: the robust PD about the wearer's own re-plan;
* ``Per-wearer LQG (ideal)`` and ``(realistic)``: the redesigned LQG in each loop;

and the same three on the body the design was made for (``known body``: what the design could do if the
segment parameters were known), beside the one-for-all ``Robust PD (ideal)`` and ``Contact LQG (realistic)``
on the same wearers. Prints one line per wearer and writes (JSON, atomically, after every wearer: a stopped
run keeps those done) each wearer's outcomes and the stand rates.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from sts_jax import scenario
from sts_jax.bench.contact_population import vector
from sts_jax.config import loader
from sts_jax.fileio import write_text
from sts_jax.studies import common, contact_design
from sts_jax.studies import contact_robust as study
from sts_jax.studies import contact_robust_report as report
from sts_jax.tuning import evaluator as tuning

SCHEMA = "sts_jax.bench.per_wearer/1"

FIELDS = ("stood", "fall_s", "seat_off_s", "min_com_margin_m", "saturated_share", "rmse_vs_moco_deg")
"""The outcome fields kept per wearer and controller (:class:`sts_jax.tuning.contact_robust.Outcome`)."""


def _row(out: dict[str, np.ndarray], i: int = 0) -> dict[str, Any]:
    return {k: (bool(out[k][i]) if k == "stood" else float(out[k][i])) for k in FIELDS}


def rates(rows: list[dict[str, Any]], fits: np.ndarray) -> dict[str, dict[str, float | None]]:
    """Per controller: the share of wearers that stood, over all and over those whose headroom fits."""
    out: dict[str, dict[str, float | None]] = {}
    for name in rows[0]["outcomes"]:
        s = np.array([r["outcomes"][name]["stood"] for r in rows], bool)
        f = fits[: len(rows)]
        out[name] = {"stand_rate": float(s.mean()), "stand_rate_feasible": float(s[f].mean()) if f.any() else None}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sts_jax.bench.per_wearer", description=__doc__)
    p.add_argument("--members", type=int, default=8)
    p.add_argument("--config", type=Path, default=loader.config_dir() / "contact_robust.toml")
    p.add_argument("--summary", type=Path, default=Path("results/contact_robust/summary.json"))
    p.add_argument("--out", type=Path, default=Path("results/bench/per_wearer.json"))
    args = p.parse_args(argv)
    if args.members < 1:
        p.error(f"--members must be >= 1, got {args.members}")
    if not args.summary.is_file():
        p.error(f"--summary {args.summary}: not found (run python -m sts_jax.tune --config contact_robust)")
    summary = json.loads(args.summary.read_text())
    if "ideal" not in summary.get("robust_search", {}):
        p.error(f"--summary {args.summary}: no robust design for the ideal loop (robust_search.ideal)")
    jax.config.update("jax_enable_x64", True)
    cfg = loader.load(args.config)
    t0 = time.perf_counter()
    scn = contact_design.horizon(scenario.build(cfg), cfg.contact_design.horizon_s)
    theta_nominal = vector(summary["nominal_search"]["design"])
    theta = vector(summary["robust_search"]["ideal"]["design"])
    k = len(summary["nominal_search"]["knots_s"]) - 3
    got = contact_design.designed(scn, offsets_deg=theta_nominal[: 3 * k])
    test = study.Members.of(common.held_out(scn))
    n = min(args.members, test.size)
    seat_off = summary["headroom"]["window_from_s"] or 0.0
    fits = report.feasible(study.headroom(scn, got, test, seat_off))
    benches = {s.name: study.Bench(got, s, scn) for s in got.specs}
    print(f"nominal design rebuilt in {time.perf_counter() - t0:.0f} s; {n} wearers", flush=True)
    rows: list[dict[str, Any]] = []
    result: dict[str, Any] = {"schema": SCHEMA, "members": n, "wearers": rows}
    for i in range(n):
        t1 = time.perf_counter()
        member = test.take([i])
        mass, height = float(test.mass[i]), float(test.height[i])
        design = study.per_wearer(scn, got.knots, theta, mass, height)
        t_design = time.perf_counter() - t1
        known = study.Members(
            tuning.broadcast(study.wearer_scenario(scn, mass, height).plant_params, 1),
            member.mass,
            member.height,
            member.keys,
        )
        outcomes: dict[str, dict[str, Any]] = {
            "Robust PD (ideal)": _row(benches["ideal"].members(theta, 0.0, member)),
            "Contact LQG (realistic)": _row(benches["realistic"].members(theta_nominal, 1.0, member)),
        }
        for body, who in (("", member), (", known body", known)):
            for loop, a, label in (("ideal", 0.0, "PD"), ("ideal", 1.0, "LQG"), ("realistic", 1.0, "LQG")):
                th = theta if label == "PD" else theta_nominal
                out = benches[loop].designed_members(design, (mass, height), th, a, who)
                outcomes[f"Per-wearer {label} ({loop}){body}"] = _row(out)
        rows.append(
            {
                "member": i,
                "body_mass_kg": mass,
                "height_m": height,
                "fits_limits": bool(fits[i]),
                "design_s": t_design,
                "wall_s": time.perf_counter() - t1,
                "outcomes": outcomes,
            }
        )
        result["stand_rates"] = rates(rows, fits)
        stood = ", ".join(f"{name}: {'stood' if o['stood'] else 'fell'}" for name, o in outcomes.items())
        print(f"wearer {i} ({mass:.0f} kg, {height:.2f} m, {time.perf_counter() - t1:.0f} s): {stood}", flush=True)
        write_text(args.out, json.dumps(result, indent=2) + "\n")
    for name, r in result["stand_rates"].items():
        print(f"{name:40s} {100 * r['stand_rate']:5.1f} % of {n}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
