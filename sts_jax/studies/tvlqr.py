"""Experiment ``tvlqr``: time-varying LQR along the reference against the fixed-point LQR and the Hybrid.

For each Q, R rule of ``tvlqr.lqr_rules`` (``"paper"``: Table 3's Q, R as they are; ``"inertia_scaled"``: the
retuned study's rule, times ``tvlqr.inertia_q_scale``), on the config's scenario:

* **LQR**: the fixed-point design at the standing pose, u = u_op - K (x - x_ref) (as every other study);
* **TVLQR**: the same Q, R, linearised at every control sample, Riccati ODE backwards from the CARE at the
  end, u = u_ff(t) - K(t) (x - x_ref) with the inverse-dynamics feed-forward (:mod:`sts_jax.controllers.tvlqr`);
* **Hybrid**: alpha LQR + (1 - alpha) PID, with the config's Hybrid PID part and alpha tuned on J by a grid
  (``tvlqr.alpha_step``);
* **TVLQR-Hybrid**: alpha TVLQR + (1 - alpha) PID, the same PID part, alpha tuned by the same grid.

Reported: RMSE per joint type (deg, mean of both sides), RMSE_total, effort, J, peak torque, whether the wearer
fell; the design's wall time (linearisation + Riccati ODE, cold and warm) and its accuracy against a solve at a
hundredth of the tolerances; an ablation, the fixed K with TVLQR's feed-forward (``LQR+u_ff``), and the two
feed-forward laws with integral action (``LQR+u_ff+I``, ``TVLQR+I``: LQI, :mod:`sts_jax.controllers.integral`) and
the discrete-time TVLQR (``TVLQR (discrete)``: ZOH per control interval, Riccati recursion from the DARE); the
controllers designed for the nominal wearer run on wearers of ``tvlqr.mismatch_body_mass_kg`` (the
feed-forward is then model-mismatched: an honest bound on what the exact-model feed-forward buys); and, when
``experiment.realistic_loop`` names a preset, the whole comparison again on that loop (designs redone, alpha
re-tuned by the same grid).

The TVLQR's weights are also searched (ideal loop; ``tvlqr.weight_scales``, multipliers of each rule's Q): on the
nominal J and on the training ensemble's risk, both answers scored on the held-out test ensemble
(:func:`weight_search`, ``"weight_search"`` per rule): nominal-tuned against ensemble-tuned.

Beside the nominal numbers: every rule's eight controllers (LQR, LQR+u_ff, TVLQR, TVLQR (discrete),
LQR+u_ff+I, TVLQR+I, Hybrid, TVLQR-Hybrid, as designed for the nominal wearer) on the held-out test ensemble
of each loop's scenario (``[ensemble]``: other body masses, statures, segment masses, effort and loops, so
TVLQR's inverse-dynamics feed-forward is the nominal model's, wrong for every member; ``"ensemble"``), and the
sampled-loop margins at the standing pose, TVLQR's from its K at the end of the motion (``"margins"``,
:data:`~sts_jax.studies.tvlqr_report.MARGINS_NOTE`).

Each rule's TVLQR of the ideal loop is exported for an embedded loop as ``controllers/TVLQR_<rule>.json`` +
``.npz`` (:func:`sts_jax.studies.tvlqr_report.export_files`, :mod:`sts_jax.export`). What is computed is
:class:`Computed` (:func:`compute`); its summary, tables and figures are :mod:`sts_jax.studies.tvlqr_report`'s.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sts_jax import scenario
from sts_jax.config.loader import Config
from sts_jax.controllers import discrete, integral, linearize, tvlqr
from sts_jax.controllers import pid_lqr as controllers
from sts_jax.loop.rollout import Rollout
from sts_jax.report.clock import Clock
from sts_jax.scenario import Scenario
from sts_jax.studies import alpha_summary as summary
from sts_jax.studies import common, tvlqr_report
from sts_jax.studies.contract import Output
from sts_jax.studies.tvlqr_report import (
    ABLATION,
    DISCRETE,
    ENSEMBLE_ORDER,
    INTEGRAL,
    MARGINS_NOTE,
    NAMES,
    WEIGHT_TUNED,
)
from sts_jax.tuning import ensemble
from sts_jax.tuning import evaluator as tuning


def lqr_weights(scn: Scenario, rule: str, inertia_q_scale: float) -> tuple[Any, Any, Any]:
    """(Q11, Q22, R) of a rule: ``"paper"`` as Table 3; ``"inertia_scaled"`` with Q x ``inertia_q_scale``."""
    q11, q22, r = tuning.lqr_weights_by_rule(scn, rule)
    s = 1.0 if rule == "paper" else inertia_q_scale
    return s * q11, s * q22, r


def _best_of(f, repeats: int = 3) -> tuple[Any, float]:
    """``f()`` (blocked until ready) and its shortest wall time over ``repeats`` calls, s: on a shared machine
    the minimum is the least disturbed measurement."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(f())
        times.append(time.perf_counter() - t0)
    return out, min(times)


def timed_design(scn: Scenario, weights, tv) -> tuple[tvlqr.TVLQRDesign, dict[str, Any]]:
    """The TVLQR design with its wall times (s): the first call (compiles, or loads from the persistent cache),
    then warm (best of 3) the whole design, its linearisation part (feed-forward + jacfwd) and its Riccati part
    (terminal CARE + ODE + gains). Also K's relative deviation from a solve at a hundredth of the tolerances."""
    opts = dict(final=tv.final_cost, rtol=tv.rtol, atol=tv.atol, max_steps=tv.max_steps)

    def design_full(**o: Any) -> tvlqr.TVLQRDesign:
        return tvlqr.design_full(
            scn.sim,
            scn.plant_params,
            scn.trajectory,
            scn.reference_qdd(),
            *weights,
            physics_substeps=scn.loop.physics_substeps,
            **o,
        )

    t0 = time.perf_counter()
    jax.block_until_ready(design_full(**opts))
    cold = time.perf_counter() - t0
    d, warm = _best_of(lambda: design_full(**opts))
    n_sub = scn.loop.physics_substeps
    q, qd = scn.trajectory.q[::n_sub], scn.trajectory.qd[::n_sub]
    qdd = jnp.asarray(scn.reference.qdd[: scn.trajectory.q.shape[0]])[::n_sub]

    def linearisation():
        u = tvlqr.feedforward(scn.sim, scn.plant_params, q, qd, qdd)
        return tvlqr.linearize_along(scn.sim, scn.plant_params, q, qd, u)

    _, lin = _best_of(linearisation)
    _, ric = _best_of(lambda: tvlqr.design_from(d.t, d.A, d.B, d.params.u_ff, *weights, **opts))
    fine = design_full(**{**opts, "rtol": tv.rtol / 100, "atol": tv.atol / 100})
    K, K_fine = np.asarray(d.params.K), np.asarray(fine.params.K)
    timing = {
        "samples": int(K.shape[0]),
        "design_first_call_s": round(cold, 3),
        "design_warm_s": round(warm, 4),
        "linearisation_warm_s": round(lin, 4),
        "riccati_warm_s": round(ric, 4),
        "ode_steps": int(d.ode_steps),
        "ode_steps_at_tol_over_100": int(fine.ode_steps),
        "K_rel_dev_vs_tol_over_100": float(np.abs(K - K_fine).max() / np.abs(K_fine).max()),
        "K_finite": bool(np.all(np.isfinite(K))),
    }
    return d, timing


def grid_rollouts(
    ev: tuning.Evaluator,
    base: Any,
    alphas: np.ndarray,
    progress: tuning.ProgressFn,
    stage: str,
    weights: tuple[float, float] | None = None,
) -> Rollout:
    """Full rollouts (numpy records) of ``base`` at every alpha, in chunks of the evaluator's size: the grid's
    costs and the chosen controllers' records come from the same rollouts. With ``weights`` ``(w1, w2)``,
    ``progress`` reports the lowest J so far."""
    a = jnp.asarray(alphas, jnp.asarray(base.alpha).dtype)
    parts, n, c = [], alphas.size, ev.chunk
    best = np.inf
    progress(stage, 0, n)
    for start in range(0, n, c):
        sub = a[start : start + c]
        parts.append(ev.trajectories(tuning.broadcast(base, sub.size)._replace(alpha=sub)))
        if weights is None:
            progress(stage, min(start + c, n), n)
        else:
            part = parts[-1]
            costs = tuning.Costs(*(np.asarray(x) for x in (part.rmse_total, part.effort, part.diverged)))
            best = tuning.lowest(costs.J(*weights), best)
            progress(stage, min(start + c, n), n, best_J=best)
    return jax.tree.map(lambda *xs: np.concatenate(xs), *parts)


def _pick(batch: Rollout, i: int) -> Rollout:
    return Rollout(*(x[i] for x in batch))


def study_rule(
    scn: Scenario, rule: str, cfg: Config, evs: dict[str, tuning.Evaluator], progress: tuning.ProgressFn
) -> dict[str, Any]:
    """The four controllers for one Q, R rule: designs, alpha grids, full rollouts, summaries."""
    tv = cfg.tvlqr
    w1, w2 = scn.weights
    weights = lqr_weights(scn, rule, tv.inertia_q_scale)
    lqr = linearize.design_lqr(scn.linearization(), *weights)
    design, timing = timed_design(scn, weights, tv)
    pid = controllers.check_pid(tuning.hybrid_pid_part(scn.presets.pid, cfg.hybrid.pid_part))
    alphas = np.linspace(0.0, 1.0, int(round(1.0 / tv.alpha_step)) + 1)
    dtype = lqr.K.dtype
    bases: dict[str, Any] = {
        "Hybrid": tuning.as_hybrid(1.0, pid, lqr),
        "TVLQR-Hybrid": tvlqr.TVLQRHybridParams(jnp.asarray(1.0, dtype), pid, design.params),
    }
    grids, best, rollouts, params = {}, {}, {}, {}
    for name, fixed in (("Hybrid", "LQR"), ("TVLQR-Hybrid", "TVLQR")):
        batch = grid_rollouts(evs[name], bases[name], alphas, progress, f"{rule} Q,R: {name} alpha grid", (w1, w2))
        fields = (batch.rmse_total, batch.effort, batch.diverged, batch.invalid)
        J = tuning.Costs(*(np.asarray(x) for x in fields)).J(w1, w2)
        grids[name] = J
        i = int(np.argmin(J)) if np.isfinite(J).any() else alphas.size - 1
        best[name] = float(alphas[i]) if np.isfinite(J).any() else float("nan")
        # alpha = 1 is the (TV)LQR alone, bit for bit (the blend multiplies the PID part by exactly 0).
        rollouts[fixed], rollouts[name] = _pick(batch, alphas.size - 1), _pick(batch, i)
        params[fixed] = bases[name]
        params[name] = bases[name]._replace(alpha=jnp.asarray(alphas[i], dtype))
    rollouts = {n: rollouts[n] for n in NAMES}
    n_ctrl = design.params.K.shape[0]
    params[ABLATION] = tvlqr.TVLQRHybridParams(
        jnp.asarray(1.0, dtype), pid, tvlqr.TVLQRParams(tvlqr.constant(lqr, n_ctrl).K, design.params.u_ff)
    )
    dparams, _, _ = discrete.design_dtvlqr_from(design.t, design.A, design.B, design.params.u_ff, *weights)
    params[DISCRETE] = tvlqr.TVLQRHybridParams(jnp.asarray(1.0, dtype), pid, dparams)
    iw = tv.integral_weight
    params["LQR+u_ff+I"] = integral.design_fixed(scn.linearization(), *weights, design.params.u_ff, iw)
    params["TVLQR+I"] = integral.design_tv(design, *weights, iw, rtol=tv.rtol, atol=tv.atol, max_steps=tv.max_steps)
    t_end = scn.t_motion_end
    sums = {n: summary.controller_summary(r, t_end, w1, w2) for n, r in rollouts.items()}
    alpha_of = {"LQR": 1.0, "TVLQR": 1.0, "Hybrid": best["Hybrid"], "TVLQR-Hybrid": best["TVLQR-Hybrid"]}
    return {
        "rule": rule,
        "weights": weights,
        "lqr": lqr,
        "design": design,
        "timing": timing,
        "alphas": alphas,
        "J_grid": grids,
        "alpha_star": best,
        "alpha_of": alpha_of,
        "rollouts": rollouts,
        "summaries": sums,
        "params": params,
    }


ON_EVALUATOR = {
    "Hybrid": ("LQR", "Hybrid"),
    "TVLQR-Hybrid": ("TVLQR", "TVLQR-Hybrid", ABLATION, DISCRETE, *WEIGHT_TUNED),
    "LQI": INTEGRAL,
}
"""Which controllers run through which compiled law (the fixed-gain ablation is a TVLQR with K(t) = K; both
integral-action laws are one LQI law). A rule's result may lack some (the weight search runs on the ideal loop
only): :func:`present` keeps those it has."""


def present(res: dict[str, Any], names: tuple[str, ...]) -> tuple[str, ...]:
    """The controllers of ``names`` that a rule's result ``res`` designed, in order."""
    return tuple(n for n in names if n in res["params"])


def weight_search(
    scn: Scenario,
    res: dict[str, Any],
    cfg: Config,
    ev: tuning.Evaluator,
    train: Any,
    progress: tuning.ProgressFn,
) -> dict[str, Any]:
    """TVLQR's weights searched two ways over ``tvlqr.weight_scales`` (multipliers s of the rule's Q; R kept):
    on the nominal J (the nominal wearer's rollout) and on the training ensemble's risk (CVaR of J + P x fell
    over ``train``'s members, :func:`sts_jax.tuning.ensemble.training_risk`; a scale that fells more training
    members than s = 1, the rule's own weights, is never chosen). Each scale is a Riccati solve on the rule's
    linearisation along the reference (the same A(t), B(t), u_ff(t); ``ev`` runs the TVLQR-Hybrid law at alpha
    = 1). Adds both answers to ``res["params"]`` as :data:`WEIGHT_TUNED` and returns what was searched."""
    tv, spec = cfg.tvlqr, cfg.ensemble
    w1, w2 = scn.weights
    q11, q22, r = res["weights"]
    d = res["design"]
    base = res["params"]["TVLQR"]
    scales = tuple(float(x) for x in tv.weight_scales)
    if 1.0 not in scales:
        scales = (1.0, *scales)  # the rule's own weights: the start both searches compare with
    cands = []
    progress(f"{res['rule']} Q,R: TVLQR weight designs", 0, len(scales))
    for i, sc in enumerate(scales):
        params, _, _ = tvlqr.design_from(
            d.t,
            d.A,
            d.B,
            d.params.u_ff,
            sc * q11,
            sc * q22,
            r,
            final=tv.final_cost,
            rtol=tv.rtol,
            atol=tv.atol,
            max_steps=tv.max_steps,
        )
        cands.append(base._replace(tvlqr=params))
        progress(f"{res['rule']} Q,R: TVLQR weight designs", i + 1, len(scales))
    J = ev.costs(tuning.stack(cands)).J(w1, w2)
    costs = ensemble.grid(ev, train, tuning.stack(cands), progress, f"{res['rule']} Q,R: TVLQR weights (training)")
    risk = np.array([ensemble.training_risk(c, w1, w2, spec.cvar_level, spec.fall_penalty) for c in costs])
    falls = np.array([int(np.sum(c.diverged | c.invalid)) for c in costs])
    start = scales.index(1.0)
    i_nom = int(np.argmin(J)) if np.isfinite(J).any() else start
    ok = falls <= falls[start]
    i_ens = int(np.argmin(np.where(ok, risk, np.inf)))
    res["params"][WEIGHT_TUNED[0]] = cands[i_nom]
    res["params"][WEIGHT_TUNED[1]] = cands[i_ens]
    return {
        "q_scales": scales,
        "J_nominal": J,
        "training_risk": risk,
        "training_fall_rate": falls / train.size,
        "q_scale_nominal_tuned": scales[i_nom],
        "q_scale_ensemble_tuned": scales[i_ens],
        "objective": f"CVaR_{spec.cvar_level:g} of J + {spec.fall_penalty:g} x fell over the {train.size} training "
        f"members (seed {spec.train_seed}); a scale that fells more of them than s = 1 is never chosen",
    }


def wearer_cases(
    scn: Scenario, res: dict[str, Any], evs: dict[str, tuning.Evaluator], masses: tuple[float, ...]
) -> list[dict[str, Any]]:
    """The nominal designs (gains, feed-forward and alpha of the nominal wearer's design) on wearers of these
    body masses (kg; stature and the rest of the wearer as configured): one batch of (controller, wearer)
    cases per evaluator. Rows per mass: RMSE_total (deg), J and whether the wearer falls, per controller."""
    w1, w2 = scn.weights
    wearers = [
        scenario.wearer_params(scn.plant, dataclasses.replace(scn.config.wearer, body_mass_kg=float(m))) for m in masses
    ]
    rows: list[dict[str, Any]] = [{"rule": res["rule"], "body_mass_kg": float(m)} for m in masses]
    for ev_name, all_names in ON_EVALUATOR.items():
        names = present(res, all_names)
        cases = [tuning.Case(ctrl=res["params"][n], plant=p) for n in names for p in wearers]
        c = evs[ev_name].costs(tuning.stack(cases))
        J = c.J(w1, w2)
        for k, (n, i) in enumerate((n, i) for n in names for i in range(len(masses))):
            rows[i][f"{n} RMSE_total (deg)"] = float(np.rad2deg(c.rmse_total[k]))
            rows[i][f"{n} J"] = float(J[k])
            rows[i][f"{n} falls"] = bool(c.diverged[k])
    return rows


def ensemble_part(
    scn: Scenario, results: dict[str, dict[str, Any]], evs: dict[str, tuning.Evaluator], progress: tuning.ProgressFn
) -> dict[str, Any]:
    """Every rule's controllers (:data:`ENSEMBLE_ORDER`), designed for the nominal wearer, on ``scn``'s held-out
    test ensemble (each through its own law: ``evs`` by :data:`ON_EVALUATOR`). The members' masses differ from
    the design's, so TVLQR's inverse-dynamics feed-forward is the nominal model's, wrong for them."""
    test = common.held_out(scn)
    costs = {}
    for rule, res in results.items():
        per: dict[str, Any] = {}
        for ev_name, names in ON_EVALUATOR.items():
            per.update(
                common.ensemble_costs(
                    evs[ev_name],
                    test,
                    {n: res["params"][n] for n in present(res, names)},
                    progress,
                    f"{rule} Q,R: ensemble test members ({ev_name} law)",
                )
            )
        costs.update({f"{n} ({rule} Q,R)": per[n] for n in present(res, ENSEMBLE_ORDER)})
    return common.ensemble_part(test, costs, *scn.weights, scn.config.ensemble)


def end_of_motion_lqr(scn: Scenario, design: tvlqr.TVLQRDesign) -> controllers.LQRParams:
    """TVLQR's K(t) and u_ff(t) at the last control sample of the motion, as a fixed :class:`LQRParams` (the
    margins' frozen-time view of the time-varying law where it meets the standing operating pose)."""
    t = np.asarray(design.t)
    k = min(int(np.searchsorted(t, scn.t_motion_end - 1e-9)), t.size - 1)
    return controllers.LQRParams(design.params.K[k], design.params.u_ff[k])


def margin_params(scn: Scenario, res: dict[str, Any]) -> dict[str, Any]:
    """Each rule's controllers as the fixed-gain parameters :func:`sts_jax.loop.margins.margins` takes (TVLQR at
    the end of the motion; the ablation, whose feedback is the fixed LQR's, left out)."""
    p = res["params"]
    k_end = end_of_motion_lqr(scn, res["design"])
    tvh = p["TVLQR-Hybrid"]
    return {
        f"LQR ({res['rule']} Q,R)": p["LQR"],
        f"TVLQR ({res['rule']} Q,R)": k_end,
        f"Hybrid ({res['rule']} Q,R)": p["Hybrid"],
        f"TVLQR-Hybrid ({res['rule']} Q,R)": controllers.HybridParams(tvh.alpha, tvh.pid, k_end),
    }


def ablation_row(label: str, nominal: dict[str, Any]) -> dict[str, Any]:
    """LQR, the fixed K with u_ff(t) and TVLQR side by side, from a :func:`wearer_cases` row."""
    return {
        "rule": label,
        **{
            f"{n} {k}": nominal[f"{n} {k}"]
            for n in ("LQR", ABLATION, "TVLQR", DISCRETE, *INTEGRAL)
            for k in ("RMSE_total (deg)", "falls")
        },
    }


class Computed(NamedTuple):
    """Everything the study computed, for :func:`sts_jax.studies.tvlqr_report.output`.

    Attributes:
        scn, scn_realistic: The config's scenario and, with ``experiment.realistic_loop``, the realistic one.
        results, realistic: Per Q, R rule, :func:`study_rule`'s result on each (``realistic`` empty without).
        searches: Per rule, :func:`weight_search`'s record.
        ablation, mismatch: The feed-forward ablation rows and the model-mismatch rows (:func:`wearer_cases`).
        ensemble: The held-out test ensemble part (:func:`ensemble_part`; a ``"realistic_loop"`` entry too).
        margins: The sampled-loop margins at the standing pose, per loop.
    """

    scn: Scenario
    scn_realistic: Scenario | None
    results: dict[str, dict[str, Any]]
    realistic: dict[str, dict[str, Any]]
    searches: dict[str, dict[str, Any]]
    ablation: list[dict[str, Any]]
    mismatch: list[dict[str, Any]]
    ensemble: dict[str, Any]
    margins: dict[str, Any]


def compute(cfg: Config, progress: tuning.ProgressFn, clock: Clock) -> Computed:
    """Run every stage of the study (see the module docstring), one ``clock`` mark each; writes nothing."""
    scn = scenario.build(cfg)
    chunk = cfg.run.batch_chunk
    evs = {
        "Hybrid": tuning.Evaluator(scn, controllers.hybrid(), chunk=chunk),
        "TVLQR-Hybrid": tuning.Evaluator(scn, tvlqr.tvlqr_hybrid(), chunk=chunk),
        "LQI": tuning.Evaluator(scn, integral.lqi(), chunk=chunk),
    }
    masses = (cfg.wearer.body_mass_kg, *cfg.tvlqr.mismatch_body_mass_kg)  # the nominal wearer first
    n_cases = max(len(v) for v in ON_EVALUATOR.values()) * len(masses)  # (controller, wearer) pairs per batch
    case_evs = {k: dataclasses.replace(ev, chunk=n_cases) for k, ev in evs.items()}
    clock.mark("setup_s")
    results: dict[str, dict[str, Any]] = {}
    ablation, mism = [], []
    train = common.training(scn)
    searches: dict[str, dict[str, Any]] = {}
    for rule in cfg.tvlqr.lqr_rules:
        results[rule] = study_rule(scn, rule, cfg, evs, progress)
        clock.mark(f"{rule}_s")
        searches[rule] = weight_search(scn, results[rule], cfg, evs["TVLQR-Hybrid"], train, progress)
        clock.mark(f"{rule}_weight_search_s")
        nominal, *others = wearer_cases(scn, results[rule], case_evs, masses)
        ablation.append(ablation_row(rule, nominal))
        mism += others
        clock.mark(f"{rule}_mismatch_s")

    realistic: dict[str, dict[str, Any]] = {}
    scn_r: Scenario | None = None
    if cfg.experiment.realistic_loop:
        scn_r = scenario.build(common.realistic(cfg))
        evs_r = {k: dataclasses.replace(ev, scenario=scn_r) for k, ev in evs.items()}

        def realistic_progress(stage: str, done: int, total: int, best_J: float | None = None) -> None:
            progress(f"realistic {stage}", done, total, best_J=best_J)

        for rule in cfg.tvlqr.lqr_rules:
            realistic[rule] = study_rule(scn_r, rule, cfg, evs_r, realistic_progress)
            clock.mark(f"{rule}_realistic_s")
        n_ff = max(len(v) for v in ON_EVALUATOR.values())
        case_evs_r = {k: dataclasses.replace(ev, chunk=n_ff) for k, ev in evs_r.items()}
        for rule, res in realistic.items():
            (nominal,) = wearer_cases(scn_r, res, case_evs_r, (cfg.wearer.body_mass_kg,))
            ablation.append(ablation_row(f"{rule} (realistic loop)", nominal))
        clock.mark("realistic_ablation_s")

    ens = {
        **common.ensemble_header(cfg.ensemble),
        **ensemble_part(scn, results, evs, progress),
        "note": "the controllers designed for the nominal wearer (gains, feed-forward, alpha*) on wearers of "
        "other masses, statures, segment masses and effort, and perturbed loops: TVLQR's feed-forward "
        "u_ff(t) is the nominal model's inverse dynamics, wrong for every member",
    }
    margins = {
        "note": common.margins_note(MARGINS_NOTE),
        f"{common.STANDING}, ideal loop": {
            n: m
            for res in results.values()
            for n, m in common.margins_at(scn, scn.linearization(), margin_params(scn, res)).items()
        },
    }
    if realistic and scn_r is not None:
        ens["realistic_loop"] = {
            **ensemble_part(scn_r, realistic, evs_r, progress),
            "note": "the realistic loop's designs (alpha re-tuned there) on its scenario with "
            "the ensemble's loop perturbations added",
        }
        margins[f"{common.STANDING}, realistic loop"] = {
            n: m
            for res in realistic.values()
            for n, m in common.margins_at(scn_r, scn_r.linearization(), margin_params(scn_r, res)).items()
        }
    clock.mark("ensemble_and_margins_s")
    return Computed(scn, scn_r, results, realistic, searches, ablation, mism, ens, margins)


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
    return tvlqr_report.output(compute(cfg, progress, clock), cfg, config_path, quick, clock)
