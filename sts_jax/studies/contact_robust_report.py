"""What the ``contact_robust`` study writes: its summary fields, tables, per-member CSV and figure.

Everything here reads what :mod:`sts_jax.studies.contact_robust` computed; nothing is simulated.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from sts_jax.report import tables
from sts_jax.report.write import Renderer
from sts_jax.studies.contract import csv_file, figure_file, text_file
from sts_jax.tuning import contact_robust as robust
from sts_jax.tuning.contact_nominal import Knots

if TYPE_CHECKING:
    from sts_jax.config.loader import Config
    from sts_jax.studies.contact_robust import Members

TARGETS = {"ideal": 0.95, "realistic": 0.90}
"""Issue 31's targets: the share of the held-out members whose torque headroom allows it that stand, per
loop."""

WELDED_ALPHA_STAR = 0.57
"""The paper protocol's alpha* on the welded plant (``results/paper``), for comparison."""


def _f(v: Any) -> float | None:
    x = float(v)
    return x if math.isfinite(x) else None


def _stats(x: np.ndarray) -> dict[str, float | None]:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"median": None, "min": None, "max": None}
    return {"median": float(np.median(x)), "min": float(np.min(x)), "max": float(np.max(x))}


def feasible(need: np.ndarray) -> np.ndarray:
    """The members whose motion fits the torque limits (every joint's peak need <= 1)."""
    return np.max(need, axis=1) <= 1.0


def held_out_row(out: dict[str, np.ndarray], fits: np.ndarray) -> dict[str, Any]:
    """One controller on the test members: stand rates over all and over those that fit, and the outcomes'
    spread over the members that stood (seat-off, CoM margin, tracking) or all (saturation)."""
    stood = out["stood"].astype(bool)
    return {
        "stood": int(stood.sum()),
        "members": int(stood.size),
        "stand_rate": float(stood.mean()),
        "stand_rate_feasible": float(stood[fits].mean()) if fits.any() else None,
        "seat_off_s": _stats(out["seat_off_s"][stood]),
        "min_com_margin_m": _stats(out["min_com_margin_m"][stood]),
        "rmse_vs_target_deg": _stats(out["rmse_vs_target_deg"][stood]),
        "rmse_vs_moco_deg": _stats(out["rmse_vs_moco_deg"][stood]),
        "saturated_share": _stats(out["saturated_share"]),
        "peak_torque_over_limit": _stats(out["peak_torque_over_limit"]),
        "fall_s": _stats(out["fall_s"][~stood]),
    }


def design_of(theta: np.ndarray, knots_free: int) -> dict[str, Any]:
    """A design vector in the units a reader thinks in: offsets per joint type (deg), gain factors, share."""
    k = knots_free * 3
    off = np.asarray(theta[:k]).reshape(knots_free, 3)
    return {
        "offsets_deg": {j: [round(float(v), 4) for v in off[:, i]] for i, j in enumerate(("hip", "knee", "ankle"))},
        "gain_factor": {j: float(np.exp(theta[k + i])) for i, j in enumerate(("hip", "knee", "ankle"))},
        "feedforward_share": float(np.clip(theta[k + robust.GAIN_TYPES], 0.0, 1.0)),
    }


def summary_fields(
    cfg: Config,
    knots: Knots,
    theta_nominal: np.ndarray,
    test: Members,
    need: np.ndarray,
    seat_off_s: float,
    controllers: dict[str, tuple[str, np.ndarray, float]],
    outcomes: dict[str, dict[str, np.ndarray]],
    nominal_rows: dict[str, dict[str, Any]],
    welded: dict[str, np.ndarray],
    found: dict[str, robust.Found],
    alpha_rows: dict[str, list[dict[str, Any]]],
    alpha_star: dict[str, float],
    gradients: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    """The study's summary (beside :func:`sts_jax.studies.common.header`)."""
    fits = feasible(need)
    knots_free = knots.free
    held = {}
    for label, (loop, _, a) in controllers.items():
        held[label] = {"loop": loop, "alpha": a, **held_out_row(outcomes[label], fits)}
    for label, stood in welded.items():
        s = np.asarray(stood, bool)
        held[label] = {
            "loop": "ideal",
            "alpha": None,
            "stood": int(s.sum()),
            "members": int(s.size),
            "stand_rate": float(s.mean()),
            "stand_rate_feasible": float(s[fits].mean()) if fits.any() else None,
        }
    targets = {}
    for loop, goal in TARGETS.items():
        rows = {k: v for k, v in held.items() if v["loop"] == loop and v.get("stand_rate_feasible") is not None}
        if not rows:
            continue
        best = max(rows, key=lambda k: rows[k]["stand_rate_feasible"])
        got = rows[best]["stand_rate_feasible"]
        targets[loop] = {
            "goal_stand_rate_feasible": goal,
            "best_controller": best,
            "stand_rate_feasible": got,
            "reached": bool(got >= goal),
            "missed_by": max(0.0, goal - got),
        }
    return {
        "test_members": {
            "seed": cfg.ensemble.test_seed,
            "size": test.size,
            "body_mass_kg": [float(test.mass.min()), float(test.mass.max())],
            "height_m": [float(test.height.min()), float(test.height.max())],
            "note": "[ensemble]'s held-out wearers (mass, stature, segment masses, lengths and CoM offsets, side "
            "asymmetry); each in the study's ideal and realistic loop with its own noise seed. The members' own "
            "loop perturbations and effort are not applied: the wearer is passive",
        },
        "headroom": {
            "window_from_s": _f(seat_off_s),
            "note": "welded-plant inverse dynamics of the re-planned motion for each body, from the nominal's "
            "seat-off to the end of the motion, over the torque limits (peak per joint); above 1 no controller "
            "can follow the motion within the limits",
            "feasible_members": int(fits.sum()),
            "peak_need_over_limit": _stats(np.max(need, axis=1)),
        },
        "nominal_search": {
            "note": "contact_design's nominal: the PD (no gain factors, no feed-forward) with the shooting "
            "search's offsets; the knots are where every design's offsets sit",
            "knots_s": [float(k) for k in knots.times],
            "design": design_of(theta_nominal, knots_free),
        },
        "robust_search": {
            name: {
                "design": design_of(f.theta, knots_free),
                "objective": f.objective,
                "training_stand_rate": f.stand_rate,
                "training_members": cfg.contact_robust.train_members,
                "history": [float(h) for h in f.history],
                "wall_s": f.wall_s,
            }
            for name, f in found.items()
        },
        "blend_alpha": {
            "note": "tau = alpha c_LQG + (1 - alpha) PD (the robust PD of that loop); alpha* the most training "
            "members standing, then the lowest objective",
            "welded_alpha_star": WELDED_ALPHA_STAR,
            "grid": alpha_rows,
            "alpha_star": alpha_star,
            "gradient_check": gradients,
            "gradient_note": "the nominal wearer's J(alpha) = joint RMSE against Moco (deg) + 10 if fallen, at "
            "alpha* (held inside [0.05, 0.95]): forward-mode autodiff against central differences; where it is "
            "flagged unreliable the grid's alpha* is the answer",
        },
        "held_out": held,
        "nominal_wearer": {
            k: {kk: _f(vv) if isinstance(vv, float) else vv for kk, vv in v.items()} for k, v in nominal_rows.items()
        },
        "targets": targets,
        "headline": headline(held, targets),
        "failures": [
            f"{loop} loop: {100 * t['stand_rate_feasible']:.0f} % of the held-out members that fit stand "
            f"(best: {t['best_controller']}), short of the {100 * t['goal_stand_rate_feasible']:.0f} % target"
            for loop, t in targets.items()
            if not t["reached"]
        ],
    }


def headline(held: dict[str, dict[str, Any]], targets: dict[str, dict[str, Any]]) -> list[str]:
    """The lines the CLI prints: every controller's held-out stand rate, then each loop's target."""
    lines = [
        f"{k}: {r['stood']}/{r['members']} held-out members stand ({100 * (r['stand_rate_feasible'] or 0):.0f} % "
        "of those that fit)"
        for k, r in held.items()
    ]
    for loop, t in targets.items():
        state = "reached" if t["reached"] else f"missed by {100 * t['missed_by']:.0f} points"
        lines.append(f"target, {loop} loop ({100 * t['goal_stand_rate_feasible']:.0f} % of those that fit): {state}")
    return lines


def markdown(summary: dict[str, Any]) -> str:
    """``tables.md``: the held-out table, the alpha grid and the searches."""
    tm, hr = summary["test_members"], summary["headroom"]
    rows = []
    for label, r in summary["held_out"].items():
        rows.append(
            {
                "controller": label,
                "loop": r["loop"],
                "stood": f"{r['stood']} / {r['members']}",
                "stand rate": r["stand_rate"],
                "over feasible": r["stand_rate_feasible"],
                "seat-off median (s)": (r.get("seat_off_s") or {}).get("median"),
                "min CoM margin, smallest (m)": (r.get("min_com_margin_m") or {}).get("min"),
                "RMSE vs Moco median (deg)": (r.get("rmse_vs_moco_deg") or {}).get("median"),
                "share at a limit, median": (r.get("saturated_share") or {}).get("median"),
            }
        )
    lines = [
        "# One law for the population on the contact plant",
        "",
        f"{tm['size']} held-out members (seed {tm['seed']}; "
        f"{tm['body_mass_kg'][0]:.0f}-{tm['body_mass_kg'][1]:.0f} kg, "
        f"{tm['height_m'][0]:.2f}-{tm['height_m'][1]:.2f} m). {tm['note']}. Torque headroom: {hr['note']}; "
        f"{hr['feasible_members']} of {tm['size']} fit.",
        "",
        tables.markdown_table(rows, float_fmt=".3g"),
        "",
        "## The paper's question on the contact plant",
        "",
        f"{summary['blend_alpha']['note']}; the welded plant's alpha* is "
        f"{summary['blend_alpha']['welded_alpha_star']}.",
        "",
    ]
    for loop, grid in summary["blend_alpha"]["grid"].items():
        lines += [
            f"**{loop} loop** (alpha* {summary['blend_alpha']['alpha_star'][loop]:g})",
            "",
            tables.markdown_table(grid, float_fmt=".3g"),
            "",
        ]
    for loop, g in summary["blend_alpha"]["gradient_check"].items():
        lines.append(
            f"- {loop} loop, dJ/dalpha at {g['alpha']:g}: autodiff {g['dJ_dalpha_autodiff']:.4g}, central differences "
            f"{g['dJ_dalpha_central']:.4g}: {'reliable' if g['reliable'] else g['reason']}."
        )
    lines += ["", f"({summary['blend_alpha']['gradient_note']}.)", "", "## Targets", ""]
    for loop, t in summary["targets"].items():
        state = "reached" if t["reached"] else f"missed by {100 * t['missed_by']:.0f} points"
        lines.append(
            f"- {loop} loop: {100 * t['stand_rate_feasible']:.0f} % of the members that fit stand "
            f"({t['best_controller']}); goal {100 * t['goal_stand_rate_feasible']:.0f} %: {state}."
        )
    return "\n".join(lines) + "\n"


def member_rows(
    test: Members, need: np.ndarray, outcomes: dict[str, dict[str, np.ndarray]], welded: dict[str, np.ndarray]
) -> list[dict[str, Any]]:
    """``members.csv``: one row per test member: body, peak torque need per joint type, who stood."""
    rows = []
    for i in range(test.size):
        r: dict[str, Any] = {
            "member": i,
            "body_mass_kg": round(float(test.mass[i]), 3),
            "height_m": round(float(test.height[i]), 4),
            "peak_need_over_limit": round(float(np.max(need[i])), 4),
            "fits_limits": bool(np.max(need[i]) <= 1.0),
        }
        for label, out in outcomes.items():
            r[f"stood: {label}"] = bool(out["stood"][i])
        for label, s in welded.items():
            r[f"stood: {label}"] = bool(np.asarray(s)[i])
        rows.append(r)
    return rows


def figure(
    summary: dict[str, Any], test: Members, need: np.ndarray, outcomes: dict[str, dict[str, np.ndarray]]
) -> Figure:
    """Stand rates per controller (over all members and over those that fit), and per loop who stood under
    its best controller, by body mass and stature (a cross: the motion needs more than the limits)."""
    loops = [loop for loop, t in summary["targets"].items() if t["best_controller"] in outcomes]
    fig = Figure(figsize=(5.5 + 3.6 * len(loops), 4.2), constrained_layout=True)
    axes = fig.subplots(1, 1 + len(loops), gridspec_kw={"width_ratios": [1.6] + [1.0] * len(loops)}, squeeze=False)[0]
    ax = axes[0]
    held = summary["held_out"]
    labels = list(held)
    y = np.arange(len(labels))
    ax.barh(y - 0.2, [100 * held[k]["stand_rate"] for k in labels], 0.4, label="all members")
    ax.barh(y + 0.2, [100 * (held[k]["stand_rate_feasible"] or 0.0) for k in labels], 0.4, label="members that fit")
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("held-out members standing (%)")
    ax.set_xlim(0, 100)
    ax.legend(fontsize=7, loc="lower right")
    fits = feasible(need)
    for ax2, loop in zip(axes[1:], loops):
        name = summary["targets"][loop]["best_controller"]
        s = outcomes[name]["stood"].astype(bool)
        ax2.scatter(test.mass[s], test.height[s], facecolors="none", edgecolors="C2", label="stood")
        ax2.scatter(test.mass[~s], test.height[~s], color="C3", alpha=0.7, label="fell")
        ax2.scatter(
            test.mass[~fits], test.height[~fits], marker="x", color="k", s=60, label="needs more than the limits"
        )
        ax2.set_xlabel("body mass (kg)")
        ax2.set_ylabel("stature (m)")
        ax2.legend(fontsize=6, loc="upper left")
        ax2.set_title(f"{loop} loop: {name}", fontsize=8)
    return fig


def files(
    summary: dict[str, Any],
    test: Members,
    need: np.ndarray,
    outcomes: dict[str, dict[str, np.ndarray]],
    welded: dict[str, np.ndarray],
) -> dict[str, Renderer]:
    """Every file of the run but ``summary.json``."""
    return {
        "tables.md": text_file(markdown(summary)),
        "members.csv": csv_file(member_rows(test, need, outcomes, welded)),
        "contact_robust.png": figure_file(figure(summary, test, need, outcomes)),
    }
