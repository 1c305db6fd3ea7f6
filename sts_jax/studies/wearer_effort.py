"""Experiment ``wearer_effort``: alpha* and the metrics against the wearer's share of the torque.

For each fraction f of ``wearer_effort.fractions`` the config's whole alpha study (:func:`sts_jax.studies.alpha.run`)
runs with ``wearer.effort_fraction = f``: the wearer supplies f x the inverse-dynamics torque along the
reference (:mod:`sts_jax.loop.wearer`), the exoskeleton the rest (its LQR feed-forward holds (1 - f) of the
operating pose's gravity torque); f = 0 is the passive wearer of every other study, exactly. Reported per f:
alpha* (grid and gradient), each controller's J, RMSE and effort, whether it falls, and the Hybrid's
sit-to-stand outcomes.

Beside the nominal numbers, each level's controllers (PID, LQR, the Hybrid at the nominal alpha* and at the
alpha study's ensemble alpha*) on the held-out test ensemble drawn around that level (``[ensemble]``: the
controller assumes f, each member supplies f +- ``effort_error`` and differs in body, segments and loop too),
with the members who supply less and more than assumed apart (``"ensemble"``), and the alpha study's
sampled-loop margins at each level (``"margins"``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from sts_jax import scenario
from sts_jax.config.loader import Config
from sts_jax.controllers.registry import CONTROLLER_NAMES
from sts_jax.loop import margins as margins_mod
from sts_jax.paper import PAPER_ALPHA
from sts_jax.report import tables as report
from sts_jax.report.clock import Clock
from sts_jax.studies import alpha as study
from sts_jax.studies import alpha_summary as summary
from sts_jax.studies import common
from sts_jax.studies.contract import Output, output
from sts_jax.tuning import ensemble
from sts_jax.tuning import evaluator as tuning


def plot(
    fractions: np.ndarray,
    alpha_grid: np.ndarray,
    alpha_gd: np.ndarray,
    rmse: dict[str, np.ndarray],
    diverged: dict[str, np.ndarray],
) -> Figure:
    """alpha* against the wearer's fraction (left) and each controller's RMSE_total (right; x: it falls)."""
    fig = Figure(figsize=(9.0, 3.8), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(fractions, alpha_grid, "o-", label="alpha* (grid)")
    ax1.plot(fractions, alpha_gd, "x", ms=8, label="alpha* (gradient, best start)")
    ax1.axhline(PAPER_ALPHA, color="0.5", ls="--", lw=0.8, label=f"paper {PAPER_ALPHA}")
    ax1.set_xlabel("wearer's fraction of the inverse-dynamics torque f")
    ax1.set_ylabel("alpha*")
    ax1.set_ylim(-0.02, 1.02)
    ax1.legend(fontsize=8)
    for i, (name, r) in enumerate(rmse.items()):
        ok = ~diverged[name]
        ax2.plot(fractions[ok], r[ok], "o-", color=f"C{i}", label=name)
        ax2.plot(fractions[~ok], r[~ok], "x", color=f"C{i}", ms=9)
    ax2.set_yscale("log")
    ax2.set_xlabel("wearer's fraction f")
    ax2.set_ylabel("RMSE_total (deg)")
    ax2.set_title("x: the wearer falls", fontsize=9)
    ax2.legend(fontsize=8)
    return fig


ENSEMBLE_NOTE = (
    "each level's controllers, designed and tuned for the effort fraction f (PID, LQR, the Hybrid at the nominal "
    "alpha*, and the Hybrid at the alpha study's ensemble alpha*, tuned on training members around f), on a test "
    "ensemble drawn around f: the controller assumes f, each member supplies f + U(-effort_error, effort_error) "
    "(clipped to [0, 1]), and its body mass, stature, segment masses, asymmetry and loop differ too, so a change "
    "here is not the effort error's alone (effort_error_split: members supplying less or more than assumed)"
)


def effort_split(res: study.StudyResult) -> dict[str, Any]:
    """Each controller's stand rate and median J on the test members who supply less, and more, than the
    effort the controller assumes (None where there is no such member)."""
    ens = res.ensemble
    assert ens is not None
    w1, w2 = res.scenario.weights
    err = np.asarray(ens.test.wearers.effort_fraction) - ens.test.assumed_effort
    groups = {"less_than_assumed": err < -1e-12, "more_than_assumed": err > 1e-12}
    out: dict[str, Any] = {k: int(m.sum()) for k, m in groups.items()}
    for name, c in ens.test_costs.items():
        J = c.J(w1, w2)
        scored = {k: m & ~c.invalid for k, m in groups.items()}  # an invalid member is neither a stand nor a fall
        out[name] = {
            k: None
            if not m.any()
            else {
                "stand_rate": float(np.mean(~c.diverged[m])),
                "J_median": float(np.quantile(J[m], 0.5, method="inverted_cdf")),
            }
            for k, m in scored.items()
        }
    return out


def ensemble_level(res: study.StudyResult, f: float) -> dict[str, Any]:
    """One effort level's controllers on its own test ensemble (the alpha study's, drawn around f)."""
    ens, cfg = res.ensemble, res.scenario.config
    assert ens is not None
    part = common.ensemble_part(ens.test, ens.test_costs, *res.scenario.weights, cfg.ensemble)
    return {
        "effort_fraction": f,
        "alpha_star_nominal": res.alpha_grid,
        "alpha_star_ensemble": ens.alpha_star,
        "train": ensemble.describe(ens.train),
        **part,
        "effort_error_split": effort_split(res),
    }


def ensemble_markdown(ens: dict[str, Any]) -> list[str]:
    """One table per effort level: its controllers on the test ensemble drawn around it."""
    lines = [
        "## On the held-out test ensembles (one per effort level)",
        "",
        f"{ens['note'][0].upper()}{ens['note'][1:]}.",
        "",
    ]
    for lv in ens["levels"]:
        t, split = lv["test"], lv["effort_error_split"]
        cells = []
        for name in lv["test_results"]:
            per = split[name]
            cells.append(
                f"{name} "
                + ", ".join(
                    f"{k.replace('_', ' ')}: "
                    + (
                        "none"
                        if v is None
                        else f"{v['stand_rate']:.0%} stand, median J {report.format_value(v['J_median'], '.4g')}"
                    )
                    for k, v in per.items()
                )
            )
        lines += [
            f"### f = {lv['effort_fraction']:g} (alpha* nominal {lv['alpha_star_nominal']:.2f}, ensemble "
            f"{lv['alpha_star_ensemble']:.2f})",
            "",
            common.ensemble_intro(ens, t),
            "",
            common.ensemble_table(lv, ens["cvar_level"]),
            f"By effort error ({split['less_than_assumed']} members supply less than assumed, "
            f"{split['more_than_assumed']} more): " + "; ".join(cells) + ".",
            "",
        ]
    return lines


def _nearest(values: list[float], target: float) -> float:
    """The value closest to ``target`` (the gradient start that agrees best with the grid); NaN if none."""
    finite = [v for v in values if np.isfinite(v)]
    return min(finite, key=lambda v: abs(v - target)) if finite else float("nan")


def run(
    cfg: Config,
    config_path: Path,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
    plan: Any = None,
) -> Output:
    """Run the study (see the module docstring); returns its summary and files (``plan`` is not used: one
    config)."""
    clock = Clock()
    fractions = np.asarray(cfg.wearer_effort.fractions, float)
    rows, levels, ens_levels = [], [], []
    margins: dict[str, Any] = {}
    for f in fractions:
        c = dataclasses.replace(cfg, wearer=dataclasses.replace(cfg.wearer, effort_fraction=float(f)))
        res = study.compute(scenario.build(c), progress)
        s = summary.build(res, quick=quick)
        clock.mark(f"f_{f:g}_s")
        if res.ensemble is not None:
            ens_levels.append(ensemble_level(res, float(f)))
        margins.update({f"{pose}, f = {f:g}": per for pose, per in s["margins"].items() if pose != "note"})
        margins.setdefault(
            "note", common.margins_note("the alpha study's margins at each effort level", margins_mod.D_MAX)
        )
        hyb = s["controllers"]["Hybrid"]
        out = {k: v for k, v in s["outcomes"]["Hybrid"].items() if k != "com_path_m"}
        levels.append(
            {
                "effort_fraction": float(f),
                "alpha_star_grid": res.alpha_grid,
                "alpha_star_gd": res.alpha_gd,
                "u_op_Nm": s["scenario"]["u_op_Nm"],
                "controllers": {
                    n: {k: s["controllers"][n][k] for k in ("J", "rmse_total_deg", "effort_N2m2s", "diverged")}
                    for n in CONTROLLER_NAMES
                },
                "paper_presets": {
                    n: {k: v[k] for k in ("J", "rmse_total_deg", "diverged")}
                    for n, v in s["paper_presets"][cfg.scenario.model]["controllers"].items()
                }
                if cfg.scenario.model in s["paper_presets"]
                else {},
                "hybrid_outcomes": out,
            }
        )
        row = {"f": float(f), "alpha* grid": res.alpha_grid, "alpha* GD": _nearest(res.alpha_gd, res.alpha_grid)}
        for n in CONTROLLER_NAMES:
            c_ = s["controllers"][n]
            row[f"{n} RMSE (deg)"] = c_["rmse_total_deg"]
            row[f"{n} falls"] = c_["diverged"]
        row["Hybrid J"] = hyb["J"]
        row["Hybrid peak power (W)"] = out["peak_power_W"]
        row["Hybrid seat-off (s)"] = out["seat_off_s"]
        rows.append(row)

    def col(key: str, name: str | None = None) -> np.ndarray:
        return np.array([lv["controllers"][name][key] if name else lv[key] for lv in levels], dtype=float)

    alpha_gd = np.array([_nearest(lv["alpha_star_gd"], lv["alpha_star_grid"]) for lv in levels])
    fig = plot(
        fractions,
        col("alpha_star_grid"),
        alpha_gd,
        {n: col("rmse_total_deg", n) for n in CONTROLLER_NAMES},
        {n: col("diverged", n).astype(bool) for n in CONTROLLER_NAMES},
    )
    ens = {**common.ensemble_header(cfg.ensemble), "note": ENSEMBLE_NOTE, "levels": ens_levels}
    out_summary = common.header(cfg, config_path, quick)
    out_summary.update(
        {
            "levels": levels,
            "ensemble": ens,
            "margins": margins,
            "wall_time_s": clock.wall_times(),
            "stage_times_s": clock.stage_times(),
        }
    )
    a = col("alpha_star_grid")
    out_summary["headline"] = [
        "alpha* (grid) vs wearer fraction: " + ", ".join(f"f={f:g}: {x:.2f}" for f, x in zip(fractions, a)),
        "Hybrid RMSE_total (deg): "
        + ", ".join(f"f={f:g}: {x:.3f}" for f, x in zip(fractions, col("rmse_total_deg", "Hybrid"))),
    ]
    key = common.penalized_key(ens["cvar_level"])
    out_summary["headline"] += [
        f"f={lv['effort_fraction']:g} on its test ensemble (actual effort "
        f"{lv['test']['effort_fraction_actual'][0]:.2f}-{lv['test']['effort_fraction_actual'][1]:.2f}): "
        f"stand rate, penalised CVaR_{ens['cvar_level']:g}: "
        + "; ".join(f"{n} {100 * r['stand_rate']:.0f}%, {r[key]:.4g}" for n, r in lv["test_results"].items())
        for lv in ens_levels
    ]
    out_summary["failures"] = [
        f"the tuned Hybrid diverged at wearer fraction {lv['effort_fraction']:g}"
        for lv in levels
        if lv["controllers"]["Hybrid"]["diverged"]
    ]
    sc = out_summary["scenario"]
    md = (
        "\n".join(
            [
                "# Partial wearer effort",
                "",
                f"Plant {sc['model']} ({sc['backend']}); the wearer supplies f x the inverse-dynamics torque along the "
                "reference, the exoskeleton the rest; each row is the whole alpha study at that f (gains of the "
                f"config's protocol; weights w1 = {sc['weights']['w1_per_rad']:g}, "
                f"w2 = {sc['weights']['w2_per_N2m2s']:g}).",
                "",
                report.markdown_table(rows, float_fmt=".4g"),
                "",
                *ensemble_markdown(ens),
                common.margins_markdown(margins),
            ]
        )
        + "\n"
    )
    return output(out_summary, md, {"wearer_effort.png": fig}, {"levels.csv": rows})
