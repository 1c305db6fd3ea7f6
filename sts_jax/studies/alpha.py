"""The main job as a library: tune PID, LQR and the Hybrid blend on one scenario and evaluate them.

:func:`compute` takes a built :class:`~sts_jax.scenario.Scenario` and returns a :class:`StudyResult` with every
number the reports need (rollouts as numpy arrays, the searches, alpha* by grid and by gradient descent,
the paper's presets); :func:`run` is the study contract (:mod:`sts_jax.studies.contract`): a config in, the
complete summary (:mod:`sts_jax.studies.alpha_summary`) and its files (:mod:`sts_jax.studies.alpha_report`)
out. Steps (the tuning config's sections):

1. ``[pid_tuning]``: PID gains on J (coordinate-wise grid of multipliers of the paper's gains);
2. ``[lqr]``: Q, R by a stated rule at the scenario's operating pose, then a common Q scale on J;
3. ``[hybrid]``, ``[alpha_grid]``, ``[gradient]``: alpha* by a vmapped grid and by gradient descent;
4. ``[weight_sweep]``: alpha*(w2/w1) from the grid's cost terms;
5. the tuned PID, LQR and Hybrid(alpha*_grid) evaluated in full, and the paper's Table 3 presets as they are
   on every plant of ``run.paper_preset_plants``.

Every controller runs through the Hybrid law (PID at alpha = 0, LQR at alpha = 1), so one compiled batch
function per plant serves every search and evaluation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from sts_jax import scenario
from sts_jax.config.loader import Config
from sts_jax.controllers import discrete, linearize
from sts_jax.controllers import pid_lqr as controllers
from sts_jax.controllers.pid_lqr import HybridParams, LQRParams, hybrid
from sts_jax.conventions import JOINT_TYPES
from sts_jax.loop import margins as margins_mod
from sts_jax.loop.rollout import Rollout
from sts_jax.paper import PAPER_ALPHA
from sts_jax.report.clock import Clock
from sts_jax.report.write import Renderer
from sts_jax.scenario import Scenario
from sts_jax.studies import alpha_contact, alpha_report, alpha_summary
from sts_jax.studies.contract import Output
from sts_jax.tuning import descent
from sts_jax.tuning import ensemble as ensemble_mod
from sts_jax.tuning import evaluator as tuning


@dataclasses.dataclass
class PresetResult:
    """The paper's presets on one plant: the scenario, full rollouts per controller, the LQR position gains."""

    scenario: Scenario
    rollouts: dict[str, Rollout]
    K_position_diag: np.ndarray


@dataclasses.dataclass
class DiscreteLQR:
    """The LQR designed by the DARE at the control rate beside the CARE design (same Q, R, operating pose).

    Attributes:
        gains: The discrete design (same law u = u_op - K (x - x_ref)).
        dt: Control step, s.
        K_rel_diff: ||K_DARE - K_CARE|| / ||K_CARE|| (Frobenius).
        nominal: Its nominal costs (one rollout).
        test: Its per-member outcomes on the test ensemble (None without an ensemble).
    """

    gains: LQRParams
    dt: float
    K_rel_diff: float
    nominal: tuning.Costs
    test: ensemble_mod.MemberCosts | None


@dataclasses.dataclass
class StudyResult:
    """Everything one run of the main job found (numpy; SI units).

    Attributes:
        scenario: The scenario it ran on.
        lin: Linearisation at the operating pose.
        pid_search: The PID search (gains, chosen scales, history).
        lqr_weights: (Q11, Q22, R) by the configured rule, before the Q scale.
        lqr_scale, lqr_gains, lqr_scale_J: The chosen Q scale, the LQR gains and J per scale.
        hybrid_pid: The PID part of the Hybrid.
        alphas, alpha_costs, alpha_grid: The alpha grid, its cost terms and its argmin.
        gd_paths: One gradient-descent run per start.
        ratios, alpha_vs_ratio: alpha*(w2/w1) from the grid's cost terms.
        controllers: Parameters of the evaluated controllers (Hybrid-law parameters by name).
        rollouts: Full rollouts of those controllers.
        presets: The paper's presets per plant.
        timings: Wall time of each stage, s.
        pd_stability: Sampled-loop PD stability of the PID gains and the Hybrid's PID part.
        ensemble: Every controller on the held-out test ensemble, and alpha tuned on the training ensemble.
        discrete_lqr: The DARE design beside the CARE one, nominal and on the test ensemble.
        margins: Sampled-loop margins (:mod:`sts_jax.loop.margins`) of every tuned controller at the
            standing operating pose and at the seated start, ``{pose: {controller: Margins}}``.
        pd_stability: Sampled-loop stability of the PID gains and of the Hybrid's PID part at the operating
            pose (:func:`~sts_jax.controllers.linearize.sampled_pd_stability`).
        pid_ensemble_search: The same PID search on the training ensemble's risk (``[pid_tuning] objective =
            "ensemble"``), scored on the test ensemble as :data:`ENSEMBLE_PID`; None otherwise.
        contact: The contact plant's outcomes (``[scenario] contact = true``, :mod:`sts_jax.studies.alpha_contact`);
            None on the welded plant.
    """

    scenario: Scenario
    lin: linearize.Linearization
    pid_search: tuning.PIDSearch
    lqr_weights: tuple[Any, Any, Any]
    lqr_scale: float
    lqr_gains: LQRParams
    lqr_scale_J: np.ndarray
    hybrid_pid: Any
    alphas: np.ndarray
    alpha_costs: tuning.Costs
    alpha_grid: float
    gd_paths: list[descent.GDPath]
    ratios: np.ndarray
    alpha_vs_ratio: np.ndarray
    controllers: dict[str, HybridParams]
    rollouts: dict[str, Rollout]
    presets: dict[str, PresetResult]
    timings: dict[str, float]
    pd_stability: dict[str, linearize.SampledPDStability] = dataclasses.field(default_factory=dict)
    ensemble: ensemble_mod.AlphaEnsemble | None = None
    discrete_lqr: DiscreteLQR | None = None
    margins: dict[str, dict[str, margins_mod.Margins]] = dataclasses.field(default_factory=dict)
    pid_ensemble_search: tuning.PIDSearch | None = None
    contact: alpha_contact.ContactPart | None = None

    @property
    def J_grid(self) -> np.ndarray:
        w = self.scenario.weights
        return self.alpha_costs.J(w.w1, w.w2)

    @property
    def alpha_gd(self) -> list[float]:
        return [p.best_alpha for p in self.gd_paths]


def evaluator(scn: Scenario) -> tuning.Evaluator:
    """The scenario's compiled batch evaluator of the Hybrid law (every controller of the study runs on it)."""
    cfg = scn.config
    return tuning.Evaluator(scn, hybrid(), chunk=cfg.run.batch_chunk, checkpoint=cfg.gradient.checkpoint)


def evaluate(ev: tuning.Evaluator, controllers: dict[str, HybridParams]) -> dict[str, Rollout]:
    """Full rollouts of the named controllers (one batch)."""
    names = list(controllers)
    outs = ev.trajectories(tuning.stack([controllers[n] for n in names]))
    return {n: Rollout(*(x[i] for x in outs)) for i, n in enumerate(names)}


def paper_presets(scn: Scenario, ev: tuning.Evaluator | None = None) -> PresetResult:
    """The paper's Table 3 presets, as they are, on the scenario's plant; ``ev`` reuses a compiled
    evaluator of the same scenario."""
    ev = evaluator(scn) if ev is None else ev
    p = scn.presets
    lin = scn.linearization()
    lqr = linearize.design_lqr(lin, *p.lqr_weights)
    ctrls = {
        "PID": tuning.as_hybrid(0.0, p.pid, lqr),
        "LQR": tuning.as_hybrid(1.0, p.pid, lqr),
        "Hybrid": tuning.as_hybrid(p.alpha, p.hybrid_pid, lqr),
    }
    diag = np.diag(np.asarray(lqr.K)[:, : scn.plant.joints.n])
    return PresetResult(scn, evaluate(ev, ctrls), diag)


ENSEMBLE_PID = "PID (ensemble-tuned search)"
"""The name, on the test ensemble, of the PID gains searched on the training ensemble's risk
(``[pid_tuning] objective = "ensemble"``)."""


def ensemble_score(
    ev: tuning.Evaluator,
    train: ensemble_mod.Ensemble,
    spec: Any,
    w1: float,
    w2: float,
    progress: tuning.ProgressFn = tuning.no_progress,
) -> Callable[[Any, str], np.ndarray]:
    """The objective of a search on the training ensemble: each row of a stacked batch of controller
    parameters scored by :func:`sts_jax.tuning.ensemble.training_risk` (CVaR of J + P x fell over
    ``train``'s members, the ``[ensemble]`` level and penalty); for ``tuning.tune_pid(score=...)``."""

    def risk_of(c: ensemble_mod.MemberCosts) -> float:
        return ensemble_mod.training_risk(c, w1, w2, spec.cvar_level, spec.fall_penalty)

    def score(batch: Any, stage: str) -> np.ndarray:
        costs = ensemble_mod.grid(ev, train, batch, progress, f"{stage} (training members)", risk_of)
        return np.array([risk_of(c) for c in costs])

    return score


def compute(scn: Scenario, progress: tuning.ProgressFn = tuning.no_progress, clock: Clock | None = None) -> StudyResult:
    """Run the whole study on a built scenario (see the module docstring); computes, writes nothing.

    ``clock`` (a fresh one by default) gets one mark per stage; its wall times are the result's ``timings``.
    """
    cfg = scn.config
    w1, w2 = scn.weights
    clock = Clock() if clock is None else clock
    mark = clock.mark
    lin = scn.linearization()
    ev = evaluator(scn)
    mark("setup_s")

    lqr_w = tuning.lqr_weights_by_rule(scn, cfg.lqr.rule)
    lqr0 = linearize.design_lqr(lin, *lqr_w)

    def search_pid(score: Callable[[Any, str], np.ndarray] | None = None) -> tuning.PIDSearch:
        """``[pid_tuning]``'s search from the paper's PID gains, PID run as the Hybrid at alpha = 0 (nominal J,
        or ``score``)."""
        pt = cfg.pid_tuning

        def as_params(g: Any) -> HybridParams:
            return tuning.as_hybrid(0.0, g, lqr0)

        return tuning.tune_pid(
            ev, as_params, pt.kp_scale, pt.kd_scale, pt.passes, w1, w2, scn.presets.pid, progress, score
        )

    if cfg.pid_tuning.enabled:
        pid_search = search_pid()
    else:  # the paper protocol: Table 3's PID gains are the tuned gains
        ones = np.ones(len(JOINT_TYPES))
        pid_search = tuning.PIDSearch(scn.presets.pid, ones, ones, [])
    mark("pid_tuning_s")
    if len(cfg.lqr.q_scale) > 1:
        q_scale, lqr_gains, lqr_J = tuning.tune_lqr_scale(
            ev, lin, lqr_w, cfg.lqr.q_scale, lambda g: tuning.as_hybrid(1.0, pid_search.gains, g), w1, w2, progress
        )
    else:  # nothing to choose: no rollouts spent
        q_scale = float(cfg.lqr.q_scale[0])
        lqr_gains = linearize.design_lqr(lin, q_scale * lqr_w[0], q_scale * lqr_w[1], lqr_w[2])
        lqr_J = np.full(1, np.nan)
    mark("lqr_tuning_s")

    pid_part = controllers.check_pid(tuning.hybrid_pid_part(pid_search.gains, cfg.hybrid.pid_part))
    base = tuning.as_hybrid(0.5, pid_part, lqr_gains)
    alphas = np.linspace(0.0, 1.0, int(round(1.0 / cfg.alpha_grid.step)) + 1)
    grid = tuning.alpha_grid_search(ev, base, alphas, progress, weights=(w1, w2))
    # Where every alpha fell there is no alpha* (the summary says null); the Hybrid row is then the paper's
    # blend (alpha 0.65), not the argmin of an all-infinite J (alpha 0: the PID part alone).
    alpha_grid = PAPER_ALPHA if bool(np.all(grid.unusable)) else float(alphas[int(np.argmin(grid.J(w1, w2)))])
    mark("alpha_grid_s")

    g = cfg.gradient
    paths = descent.alpha_gradient_descent(ev, base, g.starts, w1, w2, g.learning_rate, g.steps, g.optimizer, progress)
    mark("gradient_descent_s")

    ws = cfg.weight_sweep
    ratios = np.geomspace(ws.w2_over_w1_min, ws.w2_over_w1_max, ws.points)
    alpha_vs_ratio = tuning.alpha_star_vs_weight_ratio(alphas, grid, ratios)

    tuned = {
        "PID": tuning.as_hybrid(0.0, pid_search.gains, lqr_gains),
        "LQR": tuning.as_hybrid(1.0, pid_search.gains, lqr_gains),
        "Hybrid": base._replace(alpha=jnp.asarray(alpha_grid, dtype=base.lqr.K.dtype)),
    }
    rollouts = evaluate(ev, tuned)
    mark("evaluation_s")
    preset_results = {}
    for name in cfg.run.paper_preset_plants:
        if name == scn.name:
            preset_results[name] = paper_presets(scn, ev)
        else:
            preset_results[name] = paper_presets(scn.with_model(name))
    mark("paper_presets_s")
    dt_c = float(scn.sim.dt * scn.loop.physics_substeps)
    stability = {
        name: linearize.sampled_pd_stability(scn.sim, scn.plant_params, scn.q_op, g.kp, g.kd, dt_c)
        for name, g in (("PID", pid_search.gains), ("Hybrid PID part", pid_part))
    }
    ens, pid_ens = None, None
    if cfg.ensemble.size > 0:
        train, test = ensemble_mod.pair(scn)
        scored = dict(tuned)
        if cfg.pid_tuning.enabled and cfg.pid_tuning.objective == "ensemble":
            pid_ens = search_pid(ensemble_score(ev, train, cfg.ensemble, w1, w2, progress))
            scored[ENSEMBLE_PID] = tuning.as_hybrid(0.0, pid_ens.gains, lqr_gains)
        ens = ensemble_mod.alpha_study(ev, train, test, scored, base, cfg.ensemble, w1, w2, progress)
    mark("ensemble_s")
    lqr_d = discrete.design_dlqr(lin, q_scale * lqr_w[0], q_scale * lqr_w[1], lqr_w[2], dt_c)
    K_c, K_d = np.asarray(lqr_gains.K), np.asarray(lqr_d.K)
    as_lqr = tuning.as_hybrid(1.0, pid_search.gains, lqr_d)
    dlqr = DiscreteLQR(
        lqr_d,
        dt_c,
        float(np.linalg.norm(K_d - K_c) / np.linalg.norm(K_c)),
        ev.costs(tuning.stack([as_lqr])),
        None if ens is None else ensemble_mod.evaluate(ev, ens.test, as_lqr),
    )
    mark("discrete_lqr_s")
    lag = (
        cfg.actuation.time_constant_s if cfg.actuation.model == "motor" and cfg.actuation.time_constant_s > 0 else None
    )
    gains = {**tuned, "LQR (DARE)": as_lqr}
    if ens is not None:
        gains["Hybrid (ensemble alpha*)"] = base._replace(alpha=jnp.asarray(ens.alpha_star, dtype=base.lqr.K.dtype))
    poses = {
        "standing (operating pose)": lin,
        "seated (t = 0)": linearize.linearize(scn.sim, scn.plant_params, scn.trajectory.q[0]),
    }
    margin = {
        pose: {n: margins_mod.margins(lz, g, dt_c, cfg.loop.delay_samples, lag) for n, g in gains.items()}
        for pose, lz in poses.items()
    }
    mark("margins_s")
    contact = None
    if scn.contact_sim is not None:
        gd_alphas = [float(np.asarray(p.alpha)[p.best_index]) for p in paths]
        contact = alpha_contact.compute(scn, ev, tuned, base, alpha_grid, gd_alphas, progress)
        mark("contact_s")
    return StudyResult(
        scn,
        lin,
        pid_search,
        lqr_w,
        q_scale,
        lqr_gains,
        lqr_J,
        pid_part,
        alphas,
        grid,
        alpha_grid,
        paths,
        ratios,
        alpha_vs_ratio,
        tuned,
        rollouts,
        preset_results,
        dict(clock.marks),
        stability,
        ens,
        dlqr,
        margin,
        pid_ens,
        contact,
    )


def summarised(
    cfg: Config,
    config_path: str | None,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
) -> tuple[StudyResult, dict[str, Any], dict[str, Renderer]]:
    """Compute the study of ``cfg``, render its posture images and rollout video, and summarise it: the
    result, the complete summary (``wall_time_s`` and ``stage_times_s`` included) and its files."""
    clock = Clock()
    res = compute(scenario.build(cfg), progress, clock)
    images = alpha_report.posture_images(res)
    vid = alpha_report.rollout_video(res)
    clock.mark("posture_and_video_s")
    s = alpha_summary.build(
        res,
        config_path=config_path,
        quick=quick,
        posture_rendered=images is not None,
        video=alpha_report.video_summary(vid),
    )
    s["wall_time_s"]["video_s"] = vid.render_s
    s["wall_time_s"]["total_s"] = clock.total()
    s["stage_times_s"] = clock.stage_times()
    return res, s, alpha_report.files(s, res, images, vid)


def run(
    cfg: Config,
    config_path: str | Path | None = None,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
    plan: Any = None,
) -> Output:
    """The alpha study of one config: compute, summarise (wall and compile times included), and list its
    files."""
    _, s, files = summarised(cfg, None if config_path is None else str(config_path), progress, quick)
    return Output(s, files)
