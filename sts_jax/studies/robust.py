"""Experiment ``robust``: one controller tuned for a population of wearers, for the mean J or its tail.

The base design is the paper protocol (Table 3's Hybrid PID part, the paper's Q and R through the CARE at the
standing pose, the paper's alpha = 0.65). The controller is designed once, for the nominal wearer of
``[wearer]`` (75 kg, 1.75 m, symmetric, passive): the exoskeleton does not know who wears it, so its LQR
feed-forward u_op holds that wearer's weight for every member, and the PID integral and the state feedback
must absorb the difference. From the base, the gain-space parameters of ``robust.groups`` are tuned by
gradient descent with the same budget (``robust.steps``) three ways:

* ``nominal``: on the nominal wearer alone (the usual tuning);
* ``mean``: on the mean J over the training population (seed ``run.seed``);
* ``cvar`` / ``worst``: on the tail of J over the training population (``robust.risk``).

Every controller (and the untuned base, ``paper``) is then scored on a held-out test population of the same
size (seed ``run.seed + 1``): success rate (members who do not fall), the distribution of J and of RMSE,
CVaR. Beside it, each test member's own alpha* with the base gains (a vmapped alpha grid) against body mass:
the paper's "adaptive tuning for user variability", and what a controller that knew each wearer's alpha*
would score (``per-member alpha*``: an oracle, not a controller the exoskeleton can run).

Beside the ``[population]`` test population, every controller but the oracle is also scored on the held-out
``[ensemble]`` test ensemble (wearers with other segment masses and effort, and perturbed loops: delay,
encoder noise, motor lag; ``"ensemble"``, with the tail claim again on it), and its sampled-loop margins are
reported at the standing and seated poses (``"margins"``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import numpy as np
from matplotlib.figure import Figure

from sts_jax import scenario
from sts_jax.config.loader import Config
from sts_jax.controllers.pid_lqr import HybridParams, hybrid
from sts_jax.report import tables as report
from sts_jax.report.clock import Clock
from sts_jax.studies import common
from sts_jax.studies.contract import Output, output
from sts_jax.tuning import descent, gain_space, population, risk
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning import robust_descent as robust_tuning
from sts_jax.tuning.robust_descent import PopulationCosts

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
MASS_BINS_KG = (50.0, 65.0, 80.0, 95.0, 110.0)
ORACLE = "per-member alpha*"


# ---- statistics -----------------------------------------------------------------------------------------


def distribution(c: PopulationCosts, w1: float, w2: float, level: float, penalty: float) -> dict[str, Any]:
    """Success rate, J (inf: fell) quantiles, mean and CVaR, the tuner's penalised CVaR, and the RMSE (deg)
    quantiles of the members who did not fall. Over the scored members: an invalid one (controller parameters
    no law accepts) is neither a success nor a fall, and is counted apart (``invalid``)."""
    scored = c.scored
    n_invalid = int(np.sum(~scored))
    c = PopulationCosts(c.rmse_total[scored], c.effort[scored], np.asarray(c.diverged)[scored])
    J = c.J(w1, w2)
    ok = ~c.diverged
    rmse_deg = np.rad2deg(c.rmse_total[ok])
    out: dict[str, Any] = {"n": int(J.size), "success_rate": c.success_rate, "fell": int(np.sum(c.diverged))}
    out["invalid"] = n_invalid
    out.update({f"J_q{round(100 * q):02d}": float(v) for q, v in zip(QUANTILES, risk.quantiles(J, QUANTILES))})
    out["J_mean"] = float(np.mean(J))
    out["J_mean_standing"] = float(np.mean(J[ok])) if ok.any() else float("nan")
    out[f"J_cvar{level:g}"] = float(risk.cvar(J, level))
    out["J_worst"] = float(np.max(J))
    out[f"J_penalized_cvar{level:g}"] = float(risk.cvar(c.penalized(w1, w2, penalty), level))
    out["J_penalized_mean"] = float(np.mean(c.penalized(w1, w2, penalty)))
    qs = risk.quantiles(rmse_deg, QUANTILES) if ok.any() else np.full(len(QUANTILES), np.nan)
    out.update({f"rmse_deg_q{round(100 * q):02d}": float(v) for q, v in zip(QUANTILES, qs)})
    return out


def alpha_grid(
    ev: tuning.Evaluator,
    ctrl: HybridParams,
    members: population.Members,
    alphas: np.ndarray,
    progress: tuning.ProgressFn,
) -> list[PopulationCosts]:
    """Every member's costs at every alpha of the grid with ``ctrl``'s gains (one population batch per alpha)."""
    out = []
    progress("alpha grid per member", 0, len(alphas))
    for i, a in enumerate(alphas):
        out.append(robust_tuning.population_costs(ev, tuning.as_hybrid(float(a), ctrl.pid, ctrl.lqr), members))
        progress("alpha grid per member", i + 1, len(alphas))
    return out


def per_member_optimum(
    grid: list[PopulationCosts], alphas: np.ndarray, w1: float, w2: float
) -> tuple[np.ndarray, PopulationCosts, np.ndarray]:
    """alpha* per member (NaN where it falls at every alpha), its costs there, and the smallest alpha that
    holds each member (NaN: none)."""
    J = np.stack([c.J(w1, w2) for c in grid])  # (A, N)
    held = np.isfinite(J)
    best = np.argmin(np.where(held, J, np.inf), axis=0)
    cols = np.arange(J.shape[1])
    any_held = held.any(axis=0)
    star = np.where(any_held, alphas[best], np.nan)
    pick = PopulationCosts(*(np.stack([getattr(c, f) for c in grid])[best, cols] for f in PopulationCosts._fields))
    lowest = np.where(any_held, alphas[np.argmax(held, axis=0)], np.nan)
    return star, pick, lowest


def regression(y: np.ndarray, pop: population.Population) -> dict[str, Any]:
    """Least-squares fit of ``y`` on the wearer's traits (members with finite y): the slope against body mass
    alone with its Pearson r, and the joint fit's coefficients per 10 kg, 0.1 m, 10 % |asymmetry| and 0.1
    effort fraction."""
    m, h, a, f = (np.asarray(x, float) for x in (pop.body_mass_kg, pop.height_m, pop.asymmetry, pop.effort_fraction))
    ok = np.isfinite(y)
    if ok.sum() < 6:
        return {"n": int(ok.sum())}
    slope = np.polyfit(m[ok] / 10, y[ok], 1)[0]
    r = float(np.corrcoef(m[ok], y[ok])[0, 1])
    X = np.column_stack([np.ones(ok.sum()), m[ok] / 10, h[ok] / 0.1, np.abs(a[ok]) / 0.1, f[ok] / 0.1])
    coef, *_ = np.linalg.lstsq(X, y[ok], rcond=None)
    resid = y[ok] - X @ coef
    r2 = float(1 - resid.var() / y[ok].var()) if y[ok].var() > 0 else float("nan")
    return {
        "n": int(ok.sum()),
        "slope_per_10kg_mass_only": float(slope),
        "pearson_r_mass": r,
        "joint_fit": {
            "intercept": float(coef[0]),
            "per_10kg": float(coef[1]),
            "per_0.1m": float(coef[2]),
            "per_10pct_abs_asymmetry": float(coef[3]),
            "per_0.1_effort": float(coef[4]),
            "r2": r2,
        },
    }


def by_mass(results: dict[str, PopulationCosts], pop: population.Population, w1: float, w2: float) -> list[dict]:
    """Success rate and median J of each controller per body-mass bin of the population."""
    m = np.asarray(pop.body_mass_kg)
    rows = []
    for lo, hi in zip(MASS_BINS_KG[:-1], MASS_BINS_KG[1:]):
        sel = (m >= lo) & (m < hi) if hi < MASS_BINS_KG[-1] else (m >= lo) & (m <= hi)
        row: dict[str, Any] = {"body mass (kg)": f"{lo:g}-{hi:g}", "n": int(sel.sum())}
        for name, c in results.items():
            if sel.any():
                row[f"{name} success"] = float(1 - c.diverged[sel].mean())
                row[f"{name} median J"] = float(risk.quantiles(c.J(w1, w2)[sel], (0.5,))[0])
        rows.append(row)
    return rows


# ---- figures --------------------------------------------------------------------------------------------


def plot_distributions(results: dict[str, PopulationCosts], w1: float, w2: float, level: float) -> Figure:
    """Empirical CDF of J over the test population per controller: a curve that stops below 1 is the members
    who fell (J = inf); the dotted line marks the CVaR level."""
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.subplots()
    finite_max = 0.0
    for i, (name, c) in enumerate(results.items()):
        J = np.sort(c.J(w1, w2))
        n = J.size
        fin = J[np.isfinite(J)]
        finite_max = max(finite_max, float(fin.max()) if fin.size else 0.0)
        y = np.arange(1, fin.size + 1) / n
        ls = ":" if name == ORACLE else "-"
        ax.step(fin, y, where="post", color=f"C{i}", ls=ls, label=f"{name}: {100 * c.success_rate:.0f}% stand")
    ax.axhline(level, color="0.5", lw=0.8, ls=":")
    ax.text(ax.get_xlim()[0], level, f" CVaR level {level:g}", va="bottom", fontsize=8, color="0.4")
    ax.set_xlabel(f"J = {w1:g} RMSE_total + {w2:g} effort")
    ax.set_ylabel("fraction of test members with J <= x")
    ax.set_ylim(0, 1.02)
    ax.set_title("J over the held-out test population (a curve ending below 1: members who fell)", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    return fig


def plot_vs_mass(
    pop: population.Population,
    alpha_star: np.ndarray,
    alpha_hold: np.ndarray,
    results: dict[str, PopulationCosts],
    fits: dict[str, dict[str, Any]],
) -> Figure:
    """Left: each test member's alpha* (base gains; dots coloured by effort fraction) and the smallest alpha
    that holds it (triangles) against body mass, with least-squares lines. Right: each controller's
    RMSE_total against body mass (x: the member fell, drawn at the top)."""
    m = np.asarray(pop.body_mass_kg)
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ok = np.isfinite(alpha_star)
    sc = ax1.scatter(m[ok], alpha_star[ok], c=np.asarray(pop.effort_fraction)[ok], cmap="viridis", s=22)
    fig.colorbar(sc, ax=ax1, label="wearer effort fraction f")
    ax1.scatter(
        m[ok], alpha_hold[ok], marker="^", facecolors="none", edgecolors="0.4", s=22, label="smallest alpha that holds"
    )
    xs = np.array([m.min(), m.max()])
    for y, fit, style, what in (
        (alpha_star, fits["alpha_star"], "k--", "alpha*"),
        (alpha_hold, fits["alpha_lowest_holding"], "k:", "holding"),
    ):
        if "slope_per_10kg_mass_only" in fit:
            b = np.polyfit(m[ok], y[ok], 1)
            ax1.plot(
                xs,
                np.polyval(b, xs),
                style,
                lw=1,
                label=f"{what}: {fit['slope_per_10kg_mass_only']:+.3f} per 10 kg (r = {fit['pearson_r_mass']:.2f})",
            )
    if (~ok).any():
        ax1.plot(m[~ok], np.ones((~ok).sum()), "rx", label="falls at every alpha")
    ax1.legend(fontsize=7, loc="lower right")
    ax1.set_xlabel("body mass (kg)")
    ax1.set_ylabel("alpha* (base gains)")
    ax1.set_ylim(-0.02, 1.05)
    top = max(float(np.rad2deg(c.rmse_total[~c.diverged]).max()) for c in results.values() if (~c.diverged).any())
    for i, (name, c) in enumerate(results.items()):
        r = np.rad2deg(c.rmse_total)
        st = ~c.diverged
        mk = "." if name == ORACLE else "o"
        ax2.plot(m[st], r[st], mk, color=f"C{i}", ms=4, label=name)
        ax2.plot(m[~st], np.full((~st).sum(), 1.08 * top), "x", color=f"C{i}", ms=7)
    ax2.set_xlabel("body mass (kg)")
    ax2.set_ylabel("RMSE_total (deg)")
    ax2.set_title("x at the top: the member fell", fontsize=9)
    ax2.legend(fontsize=8)
    return fig


# ---- the experiment -------------------------------------------------------------------------------------


def _population_summary(pop: population.Population, seed: int) -> dict[str, Any]:
    def stats(x):
        x = np.asarray(x, float)
        return {"min": float(x.min()), "mean": float(x.mean()), "max": float(x.max())}

    return {
        "seed": seed,
        "size": pop.size,
        "body_mass_kg": stats(pop.body_mass_kg),
        "height_m": stats(pop.height_m),
        "asymmetry": stats(pop.asymmetry),
        "effort_fraction": stats(pop.effort_fraction),
    }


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
    rb, seed = cfg.robust, cfg.run.seed
    scn = scenario.build(cfg)
    w1, w2 = scn.weights
    p = scn.presets
    base = gain_space.make_base(p.hybrid_pid, p.lqr_weights, p.alpha, scn.linearization(), rb.log_bound)
    theta0 = gain_space.initial_theta(rb.groups, base, rb.tie_sides)
    train = population.sample(scn.plant, cfg.population, jax.random.key(seed), scn.plant_params)
    test = population.sample(scn.plant, cfg.population, jax.random.key(seed + 1), scn.plant_params)
    nominal = population.members(
        scn.plant_params, cfg.wearer.body_mass_kg, cfg.wearer.height_m, 0.0, cfg.wearer.effort_fraction
    )
    batches = {
        name: population.batch(scn.sim, pop, scn.trajectory, scn.reference.qdd)
        for name, pop in (("train", train), ("test", test), ("nominal", nominal))
    }
    ev = tuning.Evaluator(scn, hybrid(), chunk=cfg.population.size)
    clock.mark("setup_s")

    tuners = {"nominal": ("mean", "nominal"), "mean": ("mean", "train")}
    if rb.risk != "mean":
        tuners[rb.risk] = (rb.risk, "train")
    paths: dict[str, robust_tuning.RobustPath] = {}
    for name, (kind, on) in tuners.items():
        obj = robust_tuning.Objective(kind, rb.cvar_level, rb.fall_penalty)
        paths[name] = robust_tuning.tune(
            ev,
            gain_space.to_params,
            theta0,
            base,
            batches[on],
            obj,
            w1,
            w2,
            rb.learning_rate,
            rb.steps,
            rb.optimizer,
            progress,
            mode=rb.gradient_mode,
            reject_new_falls=rb.reject_new_falls,
            stage=f"gradient descent (robust: {name})",
        )
        clock.mark(f"tune_{name}_s")
    ctrls = {"paper": gain_space.to_params(theta0, base)}
    ctrls.update({n: gain_space.to_params(jax.tree.map(np.asarray, pt.best_theta), base) for n, pt in paths.items()})

    test_costs = {n: robust_tuning.population_costs(ev, c, batches["test"]) for n, c in ctrls.items()}
    train_costs = {n: robust_tuning.population_costs(ev, c, batches["train"]) for n, c in ctrls.items()}
    nominal_costs = {n: robust_tuning.population_costs(ev, c, batches["nominal"]) for n, c in ctrls.items()}
    clock.mark("evaluate_s")
    alphas = np.round(np.arange(0.0, 1.0 + rb.alpha_step / 2, rb.alpha_step), 10)
    grid = alpha_grid(ev, ctrls["paper"], batches["test"], alphas, progress)
    alpha_star, oracle, alpha_hold = per_member_optimum(grid, alphas, w1, w2)
    clock.mark("alpha_grid_s")
    ens = common.ensemble_section(ev, scn, ctrls, w1, w2, progress)
    ens["note"] = (
        "the [ensemble] test members (wearers, segment masses, effort error and loops) beside the "
        f"[population] test population; the {ORACLE} oracle is not scored (it is not a controller: "
        "one alpha per wearer, chosen on that wearer's own rollouts)"
    )
    clock.mark("ensemble_s")
    margins = common.margins_section(scn, ctrls, f"the {ORACLE} oracle has no margins (not one controller)")
    clock.mark("margins_s")

    level, pen = rb.cvar_level, rb.fall_penalty
    shown = {**test_costs, ORACLE: oracle}
    dist = {n: distribution(c, w1, w2, level, pen) for n, c in shown.items()}
    fits = {"alpha_star": regression(alpha_star, test), "alpha_lowest_holding": regression(alpha_hold, test)}
    fits.update(
        {
            f"rmse_deg_{n}": regression(np.where(c.diverged, np.nan, np.rad2deg(c.rmse_total)), test)
            for n, c in shown.items()
        }
    )
    tail = rb.risk if rb.risk != "mean" else "mean"
    cv = f"J_penalized_cvar{level:g}"
    holds = dist[tail][cv] < dist["nominal"][cv]

    out = common.header(cfg, config_path, quick)
    out.update(
        {
            "design": {
                "base": "paper protocol: Table 3 Hybrid PID part, paper Q/R (CARE at the standing pose), "
                f"alpha {p.alpha}",
                "u_op": "designed once for the nominal wearer of [wearer] "
                f"({cfg.wearer.body_mass_kg:g} kg, {cfg.wearer.height_m:g} m, symmetric, effort "
                f"{cfg.wearer.effort_fraction:g}); the same for every member",
                "groups": list(rb.groups),
                "tie_sides": rb.tie_sides,
                "n_params": gain_space.n_params(theta0),
                "gradient_mode": descent.gradient_mode(theta0, rb.gradient_mode),
                "risk": rb.risk,
                "cvar_level": level,
                "fall_penalty": pen,
                "reject_new_falls": rb.reject_new_falls,
                "objective": "risk of J_i = w1 RMSE_i + w2 effort_i + fall_penalty x fell_i",
            },
            "populations": {"train": _population_summary(train, seed), "test": _population_summary(test, seed + 1)},
            "tuners": {n: _tuner_summary(pt, *tuners[n], base) for n, pt in paths.items()},
            "test": dist,
            "train": {n: distribution(c, w1, w2, level, pen) for n, c in train_costs.items()},
            "nominal_wearer": {
                n: {
                    "J": float(c.J(w1, w2)[0]),
                    "rmse_total_deg": float(np.rad2deg(c.rmse_total[0])),
                    "fell": bool(c.diverged[0]),
                }
                for n, c in nominal_costs.items()
            },
            "alpha_star_test": {
                "alphas_step": rb.alpha_step,
                "per_member": alpha_star.tolist(),
                "lowest_holding": alpha_hold.tolist(),
                "fits": fits,
                "members_never_held": int(np.isnan(alpha_star).sum()),
            },
            "by_body_mass_test": by_mass(shown, test, w1, w2),
            "tail_claim": {
                "statement": f"{tail}-tuned beats nominal-tuned on the test population's penalised CVaR_{level:g} of J",
                "holds": bool(holds),
                tail: dist[tail][cv],
                "nominal": dist["nominal"][cv],
            },
            "ensemble": ens,
            "tail_claim_ensemble": _ensemble_claim(ens, tail),
            "margins": margins,
            "notes": [
                "J is +inf for a member who fell: null in this file, inf in tables.md",
                "quantiles are members' own values (inverted CDF); rmse_deg_* over members who stood",
                "J_penalized_*: the tuner's objective terms, J_i + fall_penalty for a fall (finite RMSE and "
                "effort of the rollout frozen at the fall)",
            ],
            "wall_time_s": clock.wall_times(),
            "stage_times_s": clock.stage_times(),
        }
    )
    fmt = ", ".join
    out["headline"] = [
        f"test population (N = {test.size}, seed {seed + 1}): success rate "
        + fmt(f"{n} {100 * d['success_rate']:.0f}%" for n, d in dist.items()),
        f"penalised CVaR_{level:g} of J (test): " + fmt(f"{n} {d[cv]:.4g}" for n, d in dist.items()),
        "median J (test): " + fmt(f"{n} {d['J_q50']:.4g}" for n, d in dist.items()),
        f"alpha* (base gains) vs body mass: {fits['alpha_star'].get('slope_per_10kg_mass_only', float('nan')):+.3f} "
        f"per 10 kg (r = {fits['alpha_star'].get('pearson_r_mass', float('nan')):.2f}); "
        f"{out['alpha_star_test']['members_never_held']} members fall at every alpha",
        f"tail claim ({tail}-tuned < nominal-tuned on test CVaR): {'holds' if holds else 'does NOT hold'}",
        f"[ensemble] test ensemble (N = {ens['test']['members']}, seed {ens['test']['seed']}): stand rate "
        + fmt(f"{n} {100 * r['stand_rate']:.0f}%" for n, r in ens["test_results"].items())
        + f"; penalised CVaR_{ens['cvar_level']:g} "
        + fmt(f"{n} {r[common.penalized_key(ens['cvar_level'])]:.4g}" for n, r in ens["test_results"].items()),
        f"tail claim on the [ensemble] test ensemble: "
        f"{'holds' if out['tail_claim_ensemble']['holds'] else 'does NOT hold'}",
    ]
    out["failures"] = [
        f"tuner {n}: no step lowered its objective ({pt.objective[0]:.4g})"
        for n, pt in paths.items()
        if pt.best_index == 0 and rb.steps > 1
    ]
    if not np.isfinite(alpha_star).any():
        out["failures"].append("alpha grid: no test member is held at any alpha")

    figs = {
        "robust_J_cdf.png": plot_distributions(shown, w1, w2, level),
        "robust_vs_mass.png": plot_vs_mass(test, alpha_star, alpha_hold, test_costs, fits),
    }
    csv = _member_rows(test, alpha_star, alpha_hold, shown, w1, w2)
    return output(out, tables(out, level), figs, {"test_members.csv": csv})


def _ensemble_claim(ens: dict[str, Any], tail: str) -> dict[str, Any]:
    """The tail claim again on the ``[ensemble]`` test members (its own CVaR level and fall penalty)."""
    key = common.penalized_key(ens["cvar_level"])
    r = ens["test_results"]
    return {
        "statement": f"{tail}-tuned beats nominal-tuned on the [ensemble] test members' penalised "
        f"CVaR_{ens['cvar_level']:g} of J (fall penalty {ens['fall_penalty']:g})",
        "holds": bool(r[tail][key] < r["nominal"][key]),
        tail: r[tail][key],
        "nominal": r["nominal"][key],
        "stand_rate": {tail: r[tail]["stand_rate"], "nominal": r["nominal"]["stand_rate"]},
        "note": "where the tail's members fall under both controllers, the penalised CVaR compares the J of "
        "their rollouts frozen at the fall: read it beside the stand rate",
    }


def _tuner_summary(pt: robust_tuning.RobustPath, objective: str, on: str, base: gain_space.GainBase) -> dict:
    b = pt.best_index
    return {
        "objective": objective,
        "population": on,
        "steps": len(pt.objective) - 1,
        "objective_start": float(pt.objective[0]),
        "objective_best": float(pt.objective[b]),
        "best_step": b,
        "fall_rate_start": float(pt.fall_rate[0]),
        "fall_rate_best": float(pt.fall_rate[b]),
        "rejected_steps": int((~pt.accepted).sum()),
        "objective_path": pt.objective.tolist(),
        "fall_rate_path": pt.fall_rate.tolist(),
        "accepted_path": pt.accepted.tolist(),
        "tuned": gain_space.describe(jax.tree.map(np.asarray, pt.best_theta), base),
    }


def _member_rows(
    pop: population.Population,
    alpha_star: np.ndarray,
    alpha_hold: np.ndarray,
    results: dict[str, PopulationCosts],
    w1: float,
    w2: float,
) -> list[dict]:
    rows = population.table(pop)
    for i, row in enumerate(rows):
        row["alpha_star"] = float(alpha_star[i])
        row["alpha_lowest_holding"] = float(alpha_hold[i])
        for n, c in results.items():
            row[f"J {n}"] = float(c.J(w1, w2)[i])
            row[f"RMSE deg {n}"] = float(np.rad2deg(c.rmse_total[i]))
            row[f"fell {n}"] = bool(c.diverged[i])
    return rows


def _inf(v: Any) -> Any:
    """``"inf"`` for +inf (a member who fell counts), so tables do not show it as missing."""
    return "inf" if isinstance(v, float) and v == np.inf else v


def tables(s: dict[str, Any], level: float) -> str:
    """``tables.md``: the populations, the tuners, the test distributions, by body mass and alpha* fits."""
    sc, d = s["scenario"], s["design"]
    pops = [
        {
            "population": k,
            "seed": v["seed"],
            "N": v["size"],
            **{
                f"{t} min/mean/max": f"{v[t]['min']:.3g} / {v[t]['mean']:.3g} / {v[t]['max']:.3g}"
                for t in ("body_mass_kg", "height_m", "asymmetry", "effort_fraction")
            },
        }
        for k, v in s["populations"].items()
    ]
    tun = [
        {
            "controller": n,
            "objective": t["objective"],
            "tuned on": t["population"],
            "steps": t["steps"],
            "objective start": t["objective_start"],
            "objective best": t["objective_best"],
            "best step": t["best_step"],
            "fall rate start": t["fall_rate_start"],
            "fall rate best": t["fall_rate_best"],
            "alpha": t["tuned"]["alpha"],
            **{
                f"{g} x (hip/knee/ankle)": "/".join(f"{x:.2f}" for x in t["tuned"][f"{g}_multiplier"])
                for g in ("kp", "ki", "kd")
                if f"{g}_multiplier" in t["tuned"]
            },
        }
        for n, t in s["tuners"].items()
    ]
    cols = [
        "n",
        "success_rate",
        "J_q05",
        "J_q25",
        "J_q50",
        "J_q75",
        "J_q95",
        "J_mean",
        f"J_cvar{level:g}",
        "J_worst",
        f"J_penalized_cvar{level:g}",
        "J_mean_standing",
        "rmse_deg_q05",
        "rmse_deg_q50",
        "rmse_deg_q95",
    ]
    dist = [{"controller": n, **{k: _inf(v[k]) for k in cols}} for n, v in s["test"].items()]
    train = [{"controller": n, **{k: _inf(v[k]) for k in cols}} for n, v in s["train"].items()]
    nom = [{"controller": n, **v} for n, v in s["nominal_wearer"].items()]
    fits = []
    for name, f in s["alpha_star_test"]["fits"].items():
        if "joint_fit" in f:
            fits.append(
                {
                    "quantity": name,
                    "n": f["n"],
                    "slope per 10 kg (mass only)": f["slope_per_10kg_mass_only"],
                    "r (mass)": f["pearson_r_mass"],
                    **{k: v for k, v in f["joint_fit"].items()},
                }
            )
    claim = s["tail_claim"]
    mass_rows = [{k: _inf(v) for k, v in r.items()} for r in s["by_body_mass_test"]]
    return (
        "\n".join(
            [
                "# Population-robust tuning",
                "",
                f"Plant {sc['model']} ({sc['backend']} backend); weights w1 = {sc['weights']['w1_per_rad']:g} 1/rad, "
                f"w2 = {sc['weights']['w2_per_N2m2s']:g} 1/(N^2 m^2 s). Base: {d['base']}. u_op: {d['u_op']}. Tuned: "
                f"{', '.join(d['groups'])} ({d['n_params']} parameters, {d['gradient_mode']} mode). Objective: "
                f"{d['objective']} (fall_penalty = {d['fall_penalty']:g}). J = inf where the member fell; "
                f"CVaR_{level:g} "
                f"is the mean of the worst {100 * (1 - level):.0f}% of members.",
                "",
                "## Populations",
                "",
                report.markdown_table(pops),
                "",
                "## Tuners (same budget; objective on the population each was tuned on)",
                "",
                report.markdown_table(tun, float_fmt=".4g"),
                "",
                "## Held-out test population",
                "",
                "Quantiles are members' own values (inverted CDF); RMSE (deg) over members who stood.",
                "",
                report.markdown_table(dist, float_fmt=".4g"),
                "",
                f"Tail claim: {claim['statement']}: **{'holds' if claim['holds'] else 'does not hold'}**.",
                "",
                "## Training population",
                "",
                report.markdown_table(train, float_fmt=".4g"),
                "",
                "## The nominal wearer alone",
                "",
                report.markdown_table(nom, float_fmt=".4g"),
                "",
                "## By body mass (test population)",
                "",
                report.markdown_table(mass_rows, float_fmt=".3g"),
                "",
                "## alpha* and RMSE against the wearer (test population; least squares)",
                "",
                "alpha_star: each member's alpha* with the base gains on the alpha grid; alpha_lowest_holding: the "
                "smallest alpha of the grid that holds the member; rmse_deg_*: RMSE of members who stood. Joint fit "
                "coefficients per 10 kg body mass, 0.1 m stature, 10 % |asymmetry| and 0.1 effort fraction.",
                "",
                report.markdown_table(fits, float_fmt=".4g"),
                "",
                common.ensemble_markdown(
                    s["ensemble"], "## On the held-out test ensemble ([ensemble]: wearers and loops)"
                ),
                f"{s['ensemble']['note'][0].upper()}{s['ensemble']['note'][1:]}.",
                "",
                f"Tail claim on these members: {s['tail_claim_ensemble']['statement']}: "
                f"**{'holds' if s['tail_claim_ensemble']['holds'] else 'does not hold'}** (stand rate "
                + ", ".join(f"{k} {v:.0%}" for k, v in s["tail_claim_ensemble"]["stand_rate"].items())
                + f"; {s['tail_claim_ensemble']['note']}).",
                "",
                common.margins_markdown(s["margins"]),
            ]
        )
        + "\n"
    )
