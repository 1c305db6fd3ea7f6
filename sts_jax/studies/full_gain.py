"""Full-gain tuning (``[experiment] kind = "full_gain"``): every Hybrid parameter tuned jointly on J.

From the paper's presets on the configured plant (the Hybrid's PID part of Table 3, the LQR from the paper's
Q and R through the linearisation at the operating pose, alpha = 0.65), the gain space of
:mod:`sts_jax.tuning.gain_space` (``[full_gain] groups``, log multipliers bounded by ``log_bound``) is searched by
each method of ``[full_gain] methods`` (:mod:`sts_jax.tuning.search`: ``"gradient"``, ``"cmaes"``) on the same
objective and the same budget of rollouts. Rows of the result: the paper presets, alpha alone tuned by
gradient (``[gradient]``, the other gains at the presets) and each full-gain method, with J, RMSE_total,
effort, rollouts, wall time, whether it diverged and whether a multiplier sits at the log bound.

With ``experiment.realistic_loop`` set, all of it is repeated on that loop (tuned there too, with
``budget_rollouts_realistic``), and the gains tuned on the ideal loop are evaluated on the realistic one.
Writes ``summary.json`` (every number and trace), ``tables.md``, ``full_gain.csv`` and ``convergence.png``
(best J against rollouts and against wall time).

The full-gain gradient's answer is then tuned further on the training ensemble's risk (``[ensemble]``, CVaR of J
plus a fall penalty; ``[full_gain] ensemble_steps``): nominal-tuned against ensemble-tuned.

Beside the nominal numbers, each loop's gain sets (the presets, each search's answer and the ensemble-tuned
one) are scored on the held-out test ensemble of that loop's scenario (``[ensemble]``; ``"ensemble"``, the
realistic loop's under ``"realistic_loop"``) and their sampled-loop margins are reported at the standing and
seated poses (``"margins"``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import numpy as np
from matplotlib.figure import Figure

from sts_jax import scenario
from sts_jax.config.loader import Config
from sts_jax.controllers.pid_lqr import hybrid
from sts_jax.conventions import JOINT_TYPES, JOINTS
from sts_jax.report import tables as report
from sts_jax.report.clock import Clock
from sts_jax.scenario import Scenario
from sts_jax.studies import common
from sts_jax.studies.contract import Output, output
from sts_jax.tuning import ensemble, gain_space, search
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning.gain_space import GainBase

LABELS = {
    "preset": "paper presets (alpha 0.65)",
    "alpha": "alpha-only (gradient)",
    "gradient": "full-gain gradient",
    "cmaes": "full-gain CMA-ES",
    "ensemble": "full-gain gradient (ensemble-tuned)",
    "ensemble_cmaes": "full-gain CMA-ES (ensemble-tuned)",
}
ENSEMBLE_POINTS = {"gradient": "ensemble", "cmaes": "ensemble_cmaes"}
"""The point (row) name of each method's ensemble-tuned answer."""
COLORS = {"gradient": "tab:blue", "cmaes": "tab:orange", "alpha": "0.45"}


@dataclasses.dataclass
class LoopResult:
    """What one loop (ideal or realistic) produced: its scenario, base design, evaluator and searches."""

    scn: Scenario
    base: GainBase
    ev: tuning.Evaluator
    budget: int
    searches: dict[str, search.Search]
    rows: list[dict[str, Any]]
    ensemble_tuned: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


def base_design(scn: Scenario, log_bound: float) -> GainBase:
    """The paper's presets on the scenario's plant as the gain space's base (Table 3's Hybrid PID part, the
    LQR from Table 3's Q, R at ``scn.linearization()``, alpha 0.65)."""
    p = scn.presets
    return gain_space.make_base(p.hybrid_pid, p.lqr_weights, p.alpha, scn.linearization(), log_bound)


def _evaluate(ev: tuning.Evaluator, base: GainBase, thetas: dict[str, dict[str, Any]]) -> dict[str, dict]:
    """RMSE_total (deg), effort, J and divergence of each named point, one batch."""
    names = list(thetas)
    batch = tuning.stack([gain_space.to_params(thetas[n], base) for n in names])
    c = ev.costs(batch)
    J = c.J(*ev.scenario.weights)
    return {
        n: {
            "J": float(J[i]),
            "rmse_total_deg": float(np.rad2deg(c.rmse_total[i])),
            "effort_N2m2s": float(c.effort[i]),
            "diverged": bool(c.diverged[i]),
        }
        for i, n in enumerate(names)
    }


def _tune_loop(cfg: Config, label: str, budget: int, progress: tuning.ProgressFn) -> LoopResult:
    fc, gc = cfg.full_gain, cfg.gradient
    scn = scenario.build(cfg)
    w1, w2 = scn.weights
    base = base_design(scn, fc.log_bound)
    theta0 = gain_space.initial_theta(fc.groups, base, fc.tie_sides)
    ev = tuning.Evaluator(scn, hybrid(), chunk=fc.population_size)

    def prog(stage: str, done: int, total: int, best_J: float | None = None) -> None:
        progress(f"{label}: {stage}", done, total, best_J=best_J)

    searches = {"alpha": search.tune_alpha(ev, base, gc.starts, w1, w2, gc.learning_rate, gc.steps, gc.optimizer, prog)}
    for method in fc.methods:
        if method == "gradient":
            ev_grad = tuning.Evaluator(scn, hybrid(), chunk=fc.population_size, checkpoint=True)
            searches[method] = search.tune_gradient(
                ev_grad,
                base,
                theta0,
                w1,
                w2,
                budget,
                fc.learning_rate,
                fc.optimizer,
                fc.gradient_starts,
                fc.sigma_init,
                cfg.run.seed,
                prog,
            )
        else:
            searches[method] = search.tune_cmaes(
                ev, base, theta0, w1, w2, budget, fc.population_size, fc.sigma_init, cfg.run.seed, prog
            )
    points = {"preset": {}, **{m: s.theta for m, s in searches.items()}}
    evals = _evaluate(ev, base, points)
    rows = []
    for name, theta in points.items():
        s = searches.get(name)
        rows.append(
            {
                "loop": label,
                "controller": LABELS[name],
                "method": name,
                "tuned_on": label if s else "-",
                **evals[name],
                "alpha": float(gain_space.to_params(theta, base).alpha),
                "rollouts": int(s.rollouts[-1]) if s else 0,
                "wall_s": float(s.wall_s[-1]) if s else 0.0,
                "compile_s": s.compile_s if s else 0.0,
                "bound_use": search.bound_use(theta, base),
                "at_log_bound": ", ".join(search.at_log_bound(theta, base)),
            }
        )
    return LoopResult(scn, base, ev, budget, searches, rows)


def ensemble_tune(cfg: Config, lr: LoopResult, progress: tuning.ProgressFn) -> dict[str, dict[str, Any]]:
    """Each full-gain search's answer tuned further on the training ensemble's risk (CVaR of J + P x fell over
    its members; a step or a candidate that fells more training members than the start is never the answer),
    by the same method: the gradient by :func:`sts_jax.tuning.ensemble.descend` (``[full_gain]
    ensemble_steps`` steps of the same optimizer and rate), CMA-ES by ``ensemble_generations`` generations of
    ``population_size`` from its nominal answer with the initial std ``sigma_init`` / 2 (a local search; the
    answer is the lowest-risk candidate evaluated, the start included)
    (:class:`sts_jax.tuning.search.EnsembleFitness`). The held-out test members are never seen. Keyed by
    method; a method not searched or with no steps is left out."""
    fc = cfg.full_gain
    out: dict[str, dict[str, Any]] = {}
    todo = {"gradient": fc.ensemble_steps, "cmaes": fc.ensemble_generations}
    if not any(m in lr.searches and n > 0 for m, n in todo.items()):
        return out
    train = common.training(lr.scn)
    spec = lr.scn.config.ensemble
    objective = (
        f"CVaR_{spec.cvar_level:g} of J + {spec.fall_penalty:g} x fell over the {train.size} training members "
        f"(seed {spec.train_seed}), from the nominal {{}}'s answer"
    )
    if "gradient" in lr.searches and fc.ensemble_steps > 0:
        path = ensemble.descend(
            dataclasses.replace(lr.ev, checkpoint=True),
            gain_space.to_params,
            lr.searches["gradient"].theta,
            lr.base,
            train,
            spec,
            *lr.scn.weights,
            fc.learning_rate,
            fc.ensemble_steps,
            fc.optimizer,
            progress,
            "full-gain gradient on the training ensemble",
        )
        out["gradient"] = {
            "theta": path.best_theta,
            "objective": objective.format("full-gain gradient"),
            "training_risk_start": float(path.objective[0]),
            "training_risk_best": float(path.objective[path.best_index]),
            "training_fall_rate_start": float(path.fall_rate[0]),
            "training_fall_rate_best": float(path.fall_rate[path.best_index]),
            "steps": int(fc.ensemble_steps),
            "rejected_steps": int(np.sum(~np.asarray(path.accepted))),
        }
    if "cmaes" in lr.searches and fc.ensemble_generations > 0:
        fitness = search.EnsembleFitness(lr.ev, lr.base, train, *lr.scn.weights, spec.cvar_level, spec.fall_penalty)
        start = lr.searches["cmaes"].theta
        fitness(jax.tree.map(lambda x: np.asarray(x)[None], start))  # the start: it always qualifies
        _, risk0, falls0 = fitness.seen[0]
        found = search.cmaes_minimize(
            fitness,
            start,
            fc.ensemble_generations * fc.population_size,
            fc.population_size,
            fc.sigma_init / 2,
            cfg.run.seed + 1,
            lambda stage, done, total, best_J=None: progress(
                "full-gain CMA-ES on the training ensemble", done, total, best_J=best_J
            ),
            warmup=0,
        )
        theta, risk_best, falls_best = fitness.best(falls0)
        out["cmaes"] = {
            "theta": theta,
            "objective": objective.format("full-gain CMA-ES"),
            "training_risk_start": risk0,
            "training_risk_best": risk_best,
            "training_fall_rate_start": falls0 / train.size,
            "training_fall_rate_best": falls_best / train.size,
            "generations": int(fc.ensemble_generations),
            "candidates": len(fitness.seen) - 1,
            "wall_s": float(found.wall_s[-1]),
            "compile_s": found.compile_s,
        }
    return out


def _points(lr: LoopResult) -> dict[str, Any]:
    points: dict[str, Any] = {"preset": {}, **{m: s.theta for m, s in lr.searches.items()}}
    for method, tuned in lr.ensemble_tuned.items():
        points[ENSEMBLE_POINTS[method]] = tuned["theta"]
    return points


def controllers(lr: LoopResult) -> dict[str, Any]:
    """Every row's Hybrid parameters of one loop by label: the paper presets, each search's answer and the
    ensemble-tuned gradient's."""
    return {LABELS[m]: gain_space.to_params(theta, lr.base) for m, theta in _points(lr).items()}


def ensemble_and_margins(
    loops: dict[str, LoopResult], progress: tuning.ProgressFn
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Each loop's controllers on the held-out test ensemble of that loop's scenario (the ideal loop's at the top
    of the section, the realistic loop's under ``"realistic_loop"``) and their sampled-loop margins on it."""
    ens: dict[str, Any] = {}
    margins: dict[str, Any] = {
        "note": common.margins_note("each loop's controllers with that loop's control period, delay and motor lag")
    }
    for label, lr in loops.items():
        named = controllers(lr)
        test = common.held_out(lr.scn)
        costs = common.ensemble_costs(lr.ev, test, named, progress, f"{label}: ensemble test members")
        part = common.ensemble_part(test, costs, *lr.scn.weights, lr.scn.config.ensemble)
        if label == "ideal":
            ens.update({**common.ensemble_header(lr.scn.config.ensemble), **part})
        else:
            ens[f"{label}_loop"] = {
                **part,
                "note": f"the {label} loop's scenario with the ensemble's loop "
                "perturbations added to it; its own tuned gains",
            }
        for pose, lin in common.poses(lr.scn).items():
            margins[f"{pose}, {label} loop"] = common.margins_at(lr.scn, lin, named)
    return ens, margins


def _transfer_rows(ideal: LoopResult, real: LoopResult) -> list[dict[str, Any]]:
    """The gains tuned on the ideal loop (their own HybridParams, LQR from the ideal design) on the realistic
    loop: do they survive it?"""
    names = [m for m in ideal.searches]
    params = [gain_space.to_params(ideal.searches[m].theta, ideal.base) for m in names]
    c = real.ev.costs(tuning.stack(params))
    J = c.J(*real.scn.weights)
    return [
        {
            "loop": "realistic",
            "controller": f"{LABELS[m]}, tuned on ideal",
            "method": m,
            "tuned_on": "ideal",
            "J": float(J[i]),
            "rmse_total_deg": float(np.rad2deg(c.rmse_total[i])),
            "effort_N2m2s": float(c.effort[i]),
            "diverged": bool(c.diverged[i]),
            "alpha": float(params[i].alpha),
            "rollouts": None,
            "wall_s": None,
            "compile_s": None,
            "bound_use": search.bound_use(ideal.searches[m].theta, ideal.base),
            "at_log_bound": ", ".join(search.at_log_bound(ideal.searches[m].theta, ideal.base)),
        }
        for i, m in enumerate(names)
    ]


def plot_convergence(loops: dict[str, LoopResult]) -> Figure:
    """Best J so far against rollouts spent and against wall time (compile excluded), one row per loop, with
    the paper presets' J and the alpha-only J as horizontal lines."""
    fig = Figure(figsize=(11, 3.6 * len(loops)), constrained_layout=True)
    axes = fig.subplots(len(loops), 2, squeeze=False)
    for row, (label, lr) in zip(axes, loops.items()):
        preset = next(r["J"] for r in lr.rows if r["method"] == "preset")
        alpha = next(r["J"] for r in lr.rows if r["method"] == "alpha")
        for ax, key, xlabel in ((row[0], "rollouts", "rollouts spent"), (row[1], "wall_s", "wall time, s")):
            for m, s in lr.searches.items():
                if m == "alpha":
                    continue
                ax.step(getattr(s, key), s.best_J, where="post", color=COLORS[m], label=LABELS[m])
            ax.axhline(preset, color="k", ls="--", lw=1, label=f"{LABELS['preset']}: {preset:.4f}")
            ax.axhline(alpha, color=COLORS["alpha"], ls=":", lw=1.5, label=f"{LABELS['alpha']}: {alpha:.4f}")
            ax.set_xlabel(xlabel + (" (log)" if key == "wall_s" else ""))
            if key == "wall_s":
                ax.set_xscale("log")
            ax.set_ylabel("best J so far")
            ax.set_title(f"{label} loop: budget {lr.budget} rollouts per method")
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=8)
    return fig


def _gain_rows(loops: dict[str, LoopResult]) -> list[dict[str, Any]]:
    """Tuned gains per loop and method in physical units (per joint type when sides are tied)."""
    rows = []
    for label, lr in loops.items():
        for m, theta in _points(lr).items():
            d = gain_space.describe(theta, lr.base)
            tied = lr.scn.config.full_gain.tie_sides
            names = JOINT_TYPES if tied else JOINTS
            for key in ("kp", "ki", "kd", "q11", "q22", "r"):
                vals = np.asarray(d[key], float)[: len(names)]
                rows.append(
                    {"loop": label, "controller": LABELS[m], "gain": key, **{n: float(v) for n, v in zip(names, vals)}}
                )
    return rows


def _headline(loops: dict[str, LoopResult], transfer: list[dict[str, Any]], ens: dict[str, Any]) -> list[str]:
    out = []
    for label, lr in loops.items():
        parts = []
        for r in lr.rows:
            if r["tuned_on"] == "training ensemble":
                parts.append(f"{r['method']}, ensemble-tuned {r['J']:.4f}")
                continue
            extra = "" if r["method"] == "preset" else f" ({r['rollouts']} rollouts, {r['wall_s']:.1f} s)"
            parts.append(f"{r['method']} {r['J']:.4f}{extra}")
        out.append(f"{label} loop, J: " + "; ".join(parts))
    for r in transfer:
        out.append(
            f"{r['controller']} on the realistic loop: J {r['J']:.4f}" + (" (diverged)" if r["diverged"] else "")
        )
    key = common.penalized_key(ens["cvar_level"])
    ens_parts = {"ideal loop": ens, **{k.replace("_", " "): v for k, v in ens.items() if k.endswith("_loop")}}
    for label, part in ens_parts.items():
        out.append(
            f"held-out test ensemble, {label} (N = {part['test']['members']}): stand rate, penalised "
            f"CVaR_{ens['cvar_level']:g}: "
            + "; ".join(f"{n} {100 * r['stand_rate']:.0f}%, {r[key]:.4g}" for n, r in part["test_results"].items())
        )
    return out


BOUNDS_NOTE = (
    "With ideal actuation J keeps falling as the gains grow, until the 1 kHz sampling or the torque limits "
    "stop it: with w2 = 0 only those limits and the log bound b (every gain within [e^-b, e^b] of the preset) "
    "stop the search. Here w2 = {w2:g} prices the torque, and the log bound b = {b:g} caps each multiplier at "
    "e^{b:g} = {eb:.1f}; a multiplier within 1 % of b is listed under at_log_bound (bound_use = max |log m| / b)."
)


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
    fc = cfg.full_gain
    loops = {"ideal": _tune_loop(cfg, "ideal", fc.budget_rollouts, progress)}
    clock.mark("ideal_s")
    ideal = loops["ideal"]
    ideal.ensemble_tuned = ensemble_tune(cfg, ideal, progress)
    for method, tuned in ideal.ensemble_tuned.items():
        name = ENSEMBLE_POINTS[method]
        theta = tuned["theta"]
        ev = _evaluate(ideal.ev, ideal.base, {name: theta})[name]
        ideal.rows.append(
            {
                "loop": "ideal",
                "controller": LABELS[name],
                "method": method,
                "tuned_on": "training ensemble",
                **ev,
                "alpha": float(gain_space.to_params(theta, ideal.base).alpha),
                "rollouts": None,
                "wall_s": None,
                "compile_s": None,
                "bound_use": search.bound_use(theta, ideal.base),
                "at_log_bound": ", ".join(search.at_log_bound(theta, ideal.base)),
            }
        )
    clock.mark("ensemble_tuning_s")
    transfer: list[dict[str, Any]] = []
    if cfg.experiment.realistic_loop:
        loops["realistic"] = _tune_loop(common.realistic(cfg), "realistic", fc.budget_rollouts_realistic, progress)
        transfer = _transfer_rows(loops["ideal"], loops["realistic"])
        clock.mark("realistic_s")
    ens, margins = ensemble_and_margins(loops, progress)
    clock.mark("ensemble_and_margins_s")
    rows = [r for lr in loops.values() for r in lr.rows] + transfer
    gains = _gain_rows(loops)
    w2 = cfg.weights.w2_per_N2m2s
    note = BOUNDS_NOTE.format(w2=w2, b=fc.log_bound, eb=float(np.exp(fc.log_bound)))
    failures = [
        f"{r['loop']} loop: {r['controller']} diverged" for r in rows if r["diverged"] and r["tuned_on"] == r["loop"]
    ]
    summary = {
        **common.header(cfg, config_path, quick),
        "headline": _headline(loops, transfer, ens),
        "failures": failures,
        "rows": rows,
        "gains": {
            label: {
                "preset": gain_space.describe({}, lr.base),
                **{m: gain_space.describe(s.theta, lr.base) for m, s in lr.searches.items()},
            }
            for label, lr in loops.items()
        },
        "theta": {label: {m: s.theta for m, s in lr.searches.items()} for label, lr in loops.items()},
        "ensemble_tuning": {
            method: {
                **{k: v for k, v in tuned.items() if k != "theta"},
                "gains": gain_space.describe(tuned["theta"], ideal.base),
            }
            for method, tuned in ideal.ensemble_tuned.items()
        },
        "traces": {label: {m: s.trace() for m, s in lr.searches.items()} for label, lr in loops.items()},
        "budgets": {label: lr.budget for label, lr in loops.items()},
        "what_bounds_the_gains": note,
        "ensemble": ens,
        "margins": margins,
        "notes": [
            "One rollout is counted per gradient evaluation (a reverse-mode pass costs several forward rollouts' "
            "wall time: compare wall_s); CMA-ES spends generations x population_size rollouts.",
            "Wall time excludes compilation (compile_s: the compile and one warm-up evaluation or generation, "
            "not counted in the budget).",
            "CMA-ES ranks a diverged member (J = +inf) behind every held one: its fitness is the generation's "
            "worst finite J + 1 + its squared distance from the mean (full_gain.ranking_fitness).",
            "The CMA-ES answer is its best evaluated member; the gradient's its lowest-J iterate; J, RMSE and "
            "effort in rows are from one re-evaluation of each answer.",
        ],
    }
    columns = [
        "loop",
        "controller",
        "tuned_on",
        "J",
        "rmse_total_deg",
        "effort_N2m2s",
        "alpha",
        "rollouts",
        "wall_s",
        "compile_s",
        "diverged",
        "bound_use",
        "at_log_bound",
    ]
    fmt = {
        "J": ".4f",
        "rmse_total_deg": ".3f",
        "effort_N2m2s": ".4g",
        "wall_s": ".1f",
        "compile_s": ".1f",
        "bound_use": ".2f",
    }
    tables = (
        f"# Full-gain tuning ({cfg.scenario.name})\n\nJ = {cfg.weights.w1_per_rad:g} RMSE_total + {w2:g} "
        f"effort; budgets (rollouts per method): {summary['budgets']}.\n\n"
        + report.markdown_table(rows, columns, fmt)
        + f"\n{note}\n\n## Tuned gains\n\n"
        "kp N m/rad, ki N m/(rad s), kd N m s/rad; q11, q22, r the LQR weights.\n\n"
        + report.markdown_table(gains, float_fmt=".4g")
        + "\n"
        + common.ensemble_markdown(ens, "## On the held-out test ensemble (ideal loop)")
        + "\n"
        + "".join(
            f"## On the held-out test ensemble ({label.replace('_', ' ')})\n\n{part['note'].capitalize()}."
            f"\n\n{common.ensemble_table(part, ens['cvar_level'])}\n"
            for label, part in ens.items()
            if label.endswith("_loop")
        )
        + common.margins_markdown(margins)
    )
    summary["wall_time_s"] = clock.wall_times()
    summary["stage_times_s"] = clock.stage_times()
    return output(
        summary, tables, {"convergence.png": plot_convergence(loops)}, {"full_gain.csv": rows, "gains.csv": gains}
    )
