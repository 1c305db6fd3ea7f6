"""The benchmark's results as aligned text (:func:`format_table`): one table per section, a measurement not
made showing its mark, and the stage times (compile vs execute per section)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from sts_jax.bench.budget import measured
from sts_jax.bench.report import marks, stage_times


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return format(x, spec)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    w = [max(len(str(c)) for c in col) for col in zip(header, *rows)]

    def line(r: Sequence[str]) -> str:
        return "  ".join(str(c).rjust(n) if i else str(c).ljust(n) for i, (c, n) in enumerate(zip(r, w)))

    return [line(header), "  ".join("-" * n for n in w), *(line(r) for r in rows)]


def _mb(x: Any) -> str:
    return _fmt(x / 2.0**20 if isinstance(x, (int, float)) and x else None)


def _mark(slot: Any) -> str:
    """A slot that holds no result, as text (its mark)."""
    return str(slot) if slot is not None else "not run"


def _memory_cell(t: dict[str, Any]) -> str:
    """MB per rollout: the compiled executable's peak, and the device's counter where it rose."""
    dev = t.get("device_peak_bytes_per_rollout")
    return _mb(t.get("bytes_per_rollout")) + (f" / {_mb(dev)}" if dev is not None else "")


def _throughput_lines(res: dict[str, Any]) -> list[str]:
    rows = []
    for mode, key in (("full", "throughput"), ("reduced", "throughput_reduced")):
        for backend, per_b in res.get(key, {}).items():
            for B, t in per_b.items():
                if not measured(t):
                    rows.append([backend, B, mode, *[""] * 7, _mark(t)])
                    continue
                r = res.get("ratios", {}).get(backend, {}).get(B, {}) if mode == "full" else {}
                rows.append(
                    [
                        backend,
                        B,
                        mode,
                        str(t.get("steps", res["problem"]["steps"])),
                        _fmt(t["rollouts_per_s"]),
                        _fmt(t["steps_per_s"]),
                        _fmt(t["compile_total_s"]),
                        _fmt(t["first_call_s"] + sum(t["times_s"])),
                        _memory_cell(t),
                        f"{_fmt(r.get('vs_python_loop_detailed'))} / {_fmt(r.get('vs_python_loop_fused'))}"
                        if r
                        else "",
                        f"{_fmt(r.get('vs_mujoco_rollout_detailed'))} / {_fmt(r.get('vs_mujoco_rollout_fused'))}"
                        if r
                        else "",
                    ]
                )
    if not rows:
        return ["1. Closed-loop rollouts: not run"]
    return [
        f"1. Closed-loop rollouts (median of {res['config']['repeats']}, after a warm-up; full: every step's "
        "records returned; reduced: per-lane scalars only; MB/rollout: compiled peak [/ device peak]; "
        "x = package steps/s over the native baseline's, detailed / fused model)",
        *_table(
            [
                "backend",
                "B",
                "path",
                "steps",
                "rollouts/s",
                "steps/s",
                "compile s",
                "execute s",
                "MB/rollout",
                "x python loop",
                "x mujoco.rollout",
            ],
            rows,
        ),
    ]


def _gradient_lines(res: dict[str, Any]) -> list[str]:
    rows, notes = [], []
    for backend, per_b in res.get("gradients", {}).items():
        for key, g in per_b.items():
            if not measured(g):
                rows.append([backend, key[1:], "all", *[""] * 4, _mark(g)])
                continue
            rt = g.get("ratios_to_forward", {})
            for name in g.get("modes", ()):
                t = g[name]
                if not measured(t):
                    rows.append([backend, key[1:], name, *[""] * 4, _mark(t)])
                    continue
                rows.append(
                    [
                        backend,
                        key[1:],
                        name,
                        _fmt(t["median_s"] * 1e3),
                        _fmt(rt.get(name, 1.0 if name.startswith("J_") else None)),
                        _fmt(t["compile_total_s"]),
                        _fmt(t["first_call_s"] + sum(t["times_s"])),
                        _mb(t.get("bytes_per_rollout")),
                    ]
                )
            a = g.get("agreement", {})
            if "max_rel_diff" in a:
                parts = [
                    f"{label} {a[k]:.1e}"
                    for label, k in (
                        ("reverse vs forward mode", "alpha_reverse_vs_forward_mode"),
                        ("vs checkpoint", "alpha_reverse_vs_checkpoint"),
                        ("gains reverse vs forward", "gains_reverse_vs_forward"),
                        ("gains grad.v vs jvp", "gains_reverse_dot_v_vs_jvp"),
                    )
                    if k in a
                ]
                dJ = g.get("values", {}).get("dJ_dalpha_reverse")
                notes.append(
                    f"  agreement {backend} {key}: max rel diff {a['max_rel_diff']:.2e} ({', '.join(parts)})"
                    + (f"; dJ/dalpha = {dJ[0]:.6g}" if dJ else "")
                )
    if not rows:
        return ["2./3. Gradients: not run"]
    return [
        "2./3. Gradients: time over J's at the same B (alpha: J(alpha); gains: J(37 gains), LQR design "
        "inside); memory per rollout (compiled peak)",
        *_table(["backend", "B", "what", "ms", "x forward", "compile s", "execute s", "MB/rollout"], rows),
        *notes,
    ]


def _native_lines(res: dict[str, Any]) -> list[str]:
    nat = res.get("native")
    if not measured(nat):
        return [f"4. Native baselines: {_mark(nat)}"]
    rows = []
    for which in ("detailed", "fused"):
        lp = nat[which]["python_loop"]
        dq = ", ".join(f"{k} {v:.1e}" for k, v in lp["max_abs_dq_rad"].items())
        rows.append([which, "python loop + mj_step", "1", _fmt(lp["steps_per_s"]), dq])
        for B, r in nat[which]["mujoco_rollout"].items():
            if B == "function":
                continue
            dq = f"{nat['replayed_backend']} {r['max_abs_dq_rad']:.1e}"
            rows.append([which, "mujoco.rollout", B, _fmt(r["steps_per_s"]), dq])
    return [
        f"4. Native baselines (mujoco.rollout on {nat['nthread']} threads, replaying the "
        f"{nat['replayed_backend']} torques)",
        *_table(["model", "baseline", "B", "steps/s", "max |dq| rad vs package"], rows),
    ]


def _ensemble_lines(res: dict[str, Any]) -> list[str]:
    rows = []
    for backend, per_n in res.get("ensemble", {}).items():
        for key, e in per_n.items():
            if not measured(e):
                rows.append([backend, key[1:], *[""] * 6, _mark(e)])
                continue
            stand = "/".join(f"{100 * e['outcomes'][c]['stand_rate']:.0f}" for c in e["controllers"])
            rows.append(
                [
                    backend,
                    str(e["members"]),
                    str(e["steps"]),
                    _fmt(e["sample_s"]),
                    _fmt(e["compile_s"]),
                    _fmt(e["evaluation_warm_s"]),
                    _fmt(e["cold_total_s"]),
                    _fmt(e["steps_per_s"]),
                    stand,
                ]
            )
    if not rows:
        return ["6. Ensemble cost: not run"]
    return [
        "6. Ensemble cost: PID, LQR and Hybrid on N held-out members ([ensemble], test seed), one vmapped batch "
        "each (tuning.ensemble.evaluate); warm = the three batches, medians summed; cold = sampling + compile + "
        "the three batches",
        *_table(
            ["backend", "N", "steps", "sample s", "compile s", "warm s", "cold s", "steps/s", "stand % PID/LQR/Hyb"],
            rows,
        ),
    ]


def _drift_lines(res: dict[str, Any]) -> list[str]:
    d = res.get("drift")
    if not measured(d):
        return [f"5. float32 vs float64: {_mark(d)}"]
    rows = [
        [
            label,
            _fmt(r["max_abs_dq_deg"]),
            _fmt(r["final_abs_dq_deg"]),
            format(r["J_float32"], ".8g"),
            _fmt(r["J_abs_diff"]),
            _fmt(r["J_rel_diff"]),
        ]
        for label, r in (("own design each", d["own_design"]), ("float64 gains", d["same_gains"]))
    ]
    return [
        f"5. float32 vs float64 ({d['backend']}, B=1, J64 = {d['float64']['J']:.8g}; "
        f"K of the float32 design differs by {d['K_max_rel_diff']:.2g} of max |K|)",
        *_table(["float32 run", "max |dq| deg", "final |dq| deg", "J32", "|dJ|", "|dJ|/J64"], rows),
    ]


def _stage_lines(res: dict[str, Any]) -> list[str]:
    st = res.get("stage_times_s") or stage_times(res)
    rows = [
        [k, _fmt(v["wall_s"]), _fmt(v["compile_s"]), _fmt(v["execute_s"]), _fmt(v["other_s"])] for k, v in st.items()
    ]
    return [
        "Stage times (s; compile: ahead-of-time compiles, the ensemble's first call minus a warm one; execute: "
        "warm-up and timed calls; n/a: not split)",
        *_table(["section", "wall", "compile", "execute", "other"], rows),
    ]


def format_table(res: dict[str, Any]) -> str:
    """The results as aligned text.

    Args:
        res: :func:`run`'s results (or the JSON document read back, finished or not).

    Returns:
        Each section's table (a measurement not made shows its mark), the stage times (compile vs execute per
        section) and the wall time, newline-separated (rates per s, times in ms or s, MB).
    """
    m, p = res["machine"], res["problem"]
    lines = [
        f"sts_jax benchmark: {p['model']}, Hybrid alpha={p['alpha']}, {p['steps']} steps at "
        f"{1 / p['dt_s']:.0f} Hz, {res['dtype']}{' (tiny)' if res['tiny'] else ''}"
        + ("" if res.get("finished", True) else " -- STOPPED before its end")
        + (f"; {n} planned measurements not made (marked)" if (n := len(marks(res))) else ""),
        f"machine: {m['device_kind']} ({m['device_platform']}), CPU {m['cpu_model']}, {m['cpu_affinity']} cores; "
        f"jax {res['versions']['jax']}, mujoco {res['versions']['mujoco']}, "
        f"mujoco-mjx {res['versions']['mujoco-mjx']}",
        f"backends: {', '.join(p['backends'])}"
        + "".join(f"; skipped {k} ({v})" for k, v in p["skipped_backends"].items()),
    ]
    if m.get("jax_compilation_cache_dir"):
        lines.append(f"NOTE: persistent compilation cache {m['jax_compilation_cache_dir']}: compile times may be reads")
    for part in (_throughput_lines, _gradient_lines, _native_lines, _drift_lines, _ensemble_lines, _stage_lines):
        lines += ["", *part(res)]
    lines.append(f"wall time {res['wall_time_s']['total']:.1f} s" + (f"; wrote {res['out']}" if "out" in res else ""))
    return "\n".join(lines)
