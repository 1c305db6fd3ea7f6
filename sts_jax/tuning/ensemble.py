"""Evaluation ensembles: held-out wearers and loops on which every controller is scored beside its nominal run.

An ensemble member is a wearer and a loop (``[ensemble]``, :class:`~sts_jax.config.sections.Ensemble`):

* the wearer from the population machinery (:func:`sts_jax.tuning.population.sample`, one mechanism for
  both): body mass, stature, left/right asymmetry and the effort the wearer actually supplies, drawn around
  the fraction the controller assumes (``wearer.effort_fraction``; the controller keeps its design), plus a
  mass factor per de Leva segment (``PlantParams.segment_mass_scale``) renormalised so the member's body
  mass is the drawn one, and a length and a CoM-offset factor per segment (``segment_length_scale``,
  ``segment_com_scale``) on top of the stature;
* the loop: extra command delay (whole control samples), encoder angle noise with the member's own noise
  seed, and a first-order motor lag, each added to the scenario's own loop. Every member runs the encoder
  and motor stages; at zero noise, lag and delay they are bit for bit the ideal stages, so an ensemble of
  one member at nominal values is the nominal rollout (a test checks it).

Fall criterion (every study): a member falls when its rollout leaves a joint's range of motion or a joint
speed exceeds 50 rad/s (``rollout_closed_loop``'s ``diverged``); its J is then +inf. The stand rate is the
fraction of the scored members that do not fall: a member whose controller parameters are invalid (a traced
lane no law accepts: :func:`sts_jax.controllers.base.params_valid`) is neither a stand nor a fall; it is
excluded from every statistic and counted apart (``invalid``). :func:`evaluate` scores one controller on a
whole ensemble in one vmapped batch (sharded over the devices like every batch) and reduces each rollout
inside the compiled function, so a large ensemble costs no more memory than its scalars.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from sts_jax.config.loader import Config
from sts_jax.config.sections import Ensemble as EnsembleSpec
from sts_jax.config.studies import Population as PopulationSpec
from sts_jax.conventions import JOINT_TYPES, SIDES
from sts_jax.loop import actuation, metrics, sensing
from sts_jax.loop.rollout import Loop, LoopParams
from sts_jax.plant import model
from sts_jax.scenario import Scenario
from sts_jax.tuning import distributed, population, risk
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning import robust_descent as robust_tuning


class Ensemble(NamedTuple):
    """N members (every array has a leading axis N; SI units).

    Attributes:
        wearers: The wearers (plant parameters, actual effort fraction, mass, stature, asymmetry).
        tau_wearer: Each wearer's own torque along the reference, N m, (N, T, 6).
        loop: The loop's structure for every member (encoder and motor stages, the longest delay).
        loop_params: Per-member loop parameters (stacked :class:`~sts_jax.loop.rollout.LoopParams`).
        keys: Per-member PRNG keys of the sensing noise, (N,).
        delay_samples: Extra command delay, whole control samples, (N,).
        noise_std_deg: Extra angle noise, deg rms, (N,).
        motor_lag_s: Extra motor lag, s, (N,).
        assumed_effort: The effort fraction the controller was designed for.
        seed: The seed it was drawn from (None for a hand-built ensemble).
    """

    wearers: population.Population
    tau_wearer: Array
    loop: Loop
    loop_params: LoopParams
    keys: Array
    delay_samples: np.ndarray
    noise_std_deg: np.ndarray
    motor_lag_s: np.ndarray
    assumed_effort: float
    seed: int | None

    @property
    def size(self) -> int:
        """Number of members."""
        return int(self.delay_samples.shape[0])


def _uniform(key: Array, lo_hi: tuple[float, ...], n: int) -> np.ndarray:
    lo, hi = (float(x) for x in lo_hi)
    return np.asarray(jax.random.uniform(key, (n,), minval=lo, maxval=hi), dtype=float)


def _realistic_loop(scn: Scenario, max_extra_delay: int) -> tuple[Loop, LoopParams]:
    """The scenario's loop with encoder and motor stages (at its own values where it has them) and room for
    ``max_extra_delay`` more samples of delay."""
    base = scn.loop
    sensor = scn.loop_params.sensor if base.sensing is sensing.ENCODER else sensing.ideal_params()
    motor = scn.loop_params.actuator if base.actuation is actuation.MOTOR else actuation.ideal_params()
    loop = Loop(
        sensing=sensing.ENCODER,
        actuation=actuation.MOTOR,
        physics_substeps=base.physics_substeps,
        max_delay=base.max_delay + int(max_extra_delay),
    )
    return loop, LoopParams(sensor, motor, jnp.asarray(scn.loop_params.delay_steps))


def build(
    scn: Scenario,
    wearers: population.Population,
    delay_samples: Any,
    noise_std_deg: Any,
    motor_lag_s: Any,
    keys: Array,
    seed: int | None = None,
) -> Ensemble:
    """An ensemble of these wearers and loop perturbations on ``scn`` (arrays of N; keys (N,))."""
    d = np.asarray(delay_samples, dtype=int)
    noise = np.asarray(noise_std_deg, dtype=float)
    lag = np.asarray(motor_lag_s, dtype=float)
    n = d.shape[0]
    loop, lp0 = _realistic_loop(scn, int(d.max()) if n else 0)
    stacked = tuning.broadcast(lp0, n)
    base_noise = stacked.sensor.noise_std_rad
    extra = jnp.deg2rad(jnp.asarray(noise))[:, None]
    # Noise adds in quadrature; where a member adds none its loop is exactly the scenario's.
    noise_rad = jnp.where(extra > 0, jnp.sqrt(base_noise**2 + extra**2), base_noise)
    lag_s = jnp.where(
        jnp.asarray(lag)[:, None] > 0,
        stacked.actuator.time_constant_s + jnp.asarray(lag)[:, None],
        stacked.actuator.time_constant_s,
    )
    loop_params = stacked._replace(
        sensor=stacked.sensor._replace(noise_std_rad=noise_rad),
        actuator=stacked.actuator._replace(time_constant_s=lag_s),
        delay_steps=stacked.delay_steps + jnp.asarray(d),
    )
    qdd = np.asarray(scn.reference.qdd)[: scn.trajectory.t.shape[0]]  # a shortened trajectory: its own span
    tau = population.wearer_torques(scn.sim, wearers, scn.trajectory, qdd)
    return Ensemble(
        wearers, tau, loop, loop_params, keys, d, noise, lag, float(scn.config.wearer.effort_fraction), seed
    )


def nominal(scn: Scenario) -> Ensemble:
    """An ensemble of one member: the scenario's own wearer and loop (its rollout is the nominal one)."""
    cfg = scn.config.wearer
    pop = population.members(scn.plant_params, cfg.body_mass_kg, cfg.height_m, 0.0, cfg.effort_fraction)
    pop = pop._replace(params=tuning.broadcast(scn.plant_params, 1))
    return build(scn, pop, [0], [0.0], [0.0], scn.key[None], None)


def _segment_scales(plant: model.Plant, key: Array, spread: float, n: int) -> np.ndarray:
    """(N, 8) segment mass factors U(1 - s, 1 + s), each row renormalised so the wearer's total mass is kept."""
    raw = np.asarray(
        jax.random.uniform(key, (n, len(model.SEGMENTS)), minval=1.0 - spread, maxval=1.0 + spread), dtype=float
    )
    mass, wearer, seg, _ = plant.all_parts
    seg_mass = np.bincount(
        np.asarray(seg)[np.asarray(wearer) > 0],
        weights=np.asarray(mass)[np.asarray(wearer) > 0],
        minlength=len(model.SEGMENTS),
    )
    return raw * (seg_mass.sum() / (raw @ seg_mass))[:, None]


def sample(scn: Scenario, spec: EnsembleSpec, seed: int) -> Ensemble:
    """``spec.size`` members drawn from ``seed`` (see the module docstring) around ``scn``'s wearer and loop."""
    key = jax.random.key(seed)
    f0 = float(scn.config.wearer.effort_fraction)
    pop_spec = PopulationSpec(
        size=spec.size,
        body_mass_kg=spec.body_mass_kg,
        height_m=spec.height_m,
        asymmetry=spec.asymmetry,
        effort_fraction=(f0 - spec.effort_error, f0 + spec.effort_error),
    )
    wearers = population.sample(scn.plant, pop_spec, key, scn.plant_params)
    n = spec.size
    k_seg, k_d, k_noise, k_lag, k_seeds, k_len, k_com = (jax.random.fold_in(key, i) for i in range(100, 107))
    wearers = wearers._replace(effort_fraction=jnp.clip(wearers.effort_fraction, 0.0, 1.0))
    if scn.plant.has_wearer and spec.segment_mass_spread > 0:
        seg = _segment_scales(scn.plant, k_seg, spec.segment_mass_spread, n)
        wearers = wearers._replace(
            params=wearers.params._replace(segment_mass_scale=wearers.params.segment_mass_scale * jnp.asarray(seg))
        )
    n_seg = len(model.SEGMENTS)
    if scn.plant.has_wearer and spec.segment_length_spread > 0:
        s = spec.segment_length_spread
        length = jax.random.uniform(k_len, (n, n_seg), minval=1.0 - s, maxval=1.0 + s)
        wearers = wearers._replace(params=wearers.params._replace(segment_length_scale=length))
    if scn.plant.has_wearer and spec.com_offset_spread > 0:
        s = spec.com_offset_spread
        com = jax.random.uniform(k_com, (n, n_seg), minval=1.0 - s, maxval=1.0 + s)
        wearers = wearers._replace(params=wearers.params._replace(segment_com_scale=com))
    lo, hi = (int(x) for x in spec.delay_samples)
    d = np.asarray(jax.random.randint(k_d, (n,), lo, hi + 1))
    return build(
        scn,
        wearers,
        d,
        _uniform(k_noise, spec.noise_std_deg, n),
        _uniform(k_lag, spec.motor_lag_s, n),
        jax.random.split(k_seeds, n),
        seed,
    )


def pair(scn: Scenario, cfg: Config | None = None) -> tuple[Ensemble, Ensemble]:
    """The training and the held-out test ensemble of ``cfg`` (default: the scenario's config)."""
    spec = (cfg or scn.config).ensemble
    return sample(scn, spec, spec.train_seed), sample(scn, spec, spec.test_seed)


def cases(ens: Ensemble, ctrl: Any, per_member: bool = False) -> tuning.Case:
    """One :class:`~sts_jax.tuning.evaluator.Case` per member, all with controller parameters ``ctrl`` (or,
    with ``per_member``, ``ctrl`` already stacked with one row per member)."""
    return tuning.Case(
        ctrl if per_member else tuning.broadcast(ctrl, ens.size),
        loop=ens.loop_params,
        plant=ens.wearers.params,
        tau_wearer=ens.tau_wearer,
        key=ens.keys,
    )


class MemberCosts(NamedTuple):
    """Per-member outcome of one controller on an ensemble (numpy, leading axis N).

    Attributes:
        rmse_total: Pooled RMS tracking error over the motion window, rad (frozen at a fall).
        effort: Integral of ||tau||^2 dt, N^2 m^2 s.
        diverged: The member fell (see the fall criterion in the module docstring).
        rmse_joint: RMS error per joint over the motion window's recorded samples, rad, (N, 6).
        peak_torque: Largest |tau| per joint, N m, (N, 6).
        saturated: Fraction of recorded samples and joints at the torque limit, (N,).
        invalid: The member's controller parameters are invalid (never simulated; neither a stand nor a fall).
    """

    rmse_total: np.ndarray
    effort: np.ndarray
    diverged: np.ndarray
    rmse_joint: np.ndarray
    peak_torque: np.ndarray
    saturated: np.ndarray
    invalid: np.ndarray

    def J(self, w1: float, w2: float) -> np.ndarray:
        """Composite index per member; +inf for a member who fell and for an invalid one."""
        J = np.asarray(metrics.composite_index(self.rmse_total, self.effort, w1, w2))
        return np.where(self.diverged | self.invalid, np.inf, J)


@functools.partial(jax.jit, static_argnames=("static",))
def _member_costs(
    batch: tuning.Case, plant_params: Any, trajectory: Any, key: Any, t_motion_end: Any, *, static: tuning.Static
) -> tuple[Array, ...]:
    def one(case: tuning.Case) -> tuple[Array, ...]:
        out = tuning.rollout_case(static, case, None, plant_params, trajectory, key)
        window = (out.t <= t_motion_end + 1e-9)[:, None]
        err2 = jnp.where(window, (out.q_ref - out.q) ** 2, 0.0)
        rmse_joint = jnp.sqrt(jnp.sum(err2, axis=0) / jnp.maximum(jnp.sum(window), 1))
        limit = case.plant.torque_limit
        sat = jnp.mean(jnp.abs(out.tau) >= limit * (1.0 - 1e-9))
        peak = jnp.max(jnp.abs(out.tau), axis=0)
        return (out.rmse_total, out.effort, out.diverged, rmse_joint, peak, sat, out.invalid)

    return jax.vmap(one)(batch)


def evaluate(ev: tuning.Evaluator, ens: Ensemble, ctrl: Any, per_member: bool = False) -> MemberCosts:
    """Every member's outcome with controller parameters ``ctrl`` (one set for all, or with ``per_member`` one
    row per member; ``ev``'s simulator and controller, the ensemble's loop), in vmapped batches of at most
    :data:`~sts_jax.tuning.population.MEMBERS_PER_CALL` members sharded over the devices (of every process in a
    multi-process run: :mod:`sts_jax.tuning.distributed`)."""
    sc = ev.scenario
    static = tuning.Static(sc.rollout_sim, ev.controller, ens.loop, ev.checkpoint)
    batch = cases(ens, ctrl, per_member)
    sharding = tuning.batch_sharding()
    n_dev = sharding.mesh.size
    n = ens.size
    size = -(-min(n, population.MEMBERS_PER_CALL) // n_dev) * n_dev  # members per call, a multiple of the devices
    scene = distributed.place_args((sc.plant_params, sc.trajectory, sc.key, jnp.asarray(sc.t_motion_end)), sharding)
    parts = []
    for idx in population.member_calls(n, size):
        part = distributed.place_batch(jax.tree.map(lambda x, idx=idx: x[idx], batch), sharding)
        parts.append(distributed.fetch(_member_costs(part, *scene, static=static)))
    out = [np.concatenate([np.asarray(p[i]) for p in parts])[:n] for i in range(len(parts[0]))]
    return MemberCosts(*out)


def grid(
    ev: tuning.Evaluator,
    ens: Ensemble,
    batch: Any,
    progress: tuning.ProgressFn = tuning.no_progress,
    stage: str = "ensemble grid",
    score: Callable[[MemberCosts], float] | None = None,
) -> list[MemberCosts]:
    """:func:`evaluate` for each row of a stacked batch of controller parameters (one compile for all).

    ``score``: the objective of a row's costs (e.g. :func:`training_risk`); ``progress`` then reports the
    lowest so far."""
    n = jax.tree.leaves(batch)[0].shape[0]
    out = []
    best = np.inf
    progress(stage, 0, n)
    for i in range(n):
        out.append(evaluate(ev, ens, jax.tree.map(lambda x, i=i: x[i], batch)))
        if score is None:
            progress(stage, i + 1, n)
        else:
            best = tuning.lowest([score(out[-1])], best)
            progress(stage, i + 1, n, best_J=best)
    return out


def member_cases(ens: Ensemble) -> tuning.Case:
    """The members as a batch of :class:`~sts_jax.tuning.evaluator.Case` without a controller (wearer, wearer
    torque, loop parameters and noise key each), for :func:`sts_jax.tuning.robust_descent.tune`."""
    return tuning.Case(None, loop=ens.loop_params, plant=ens.wearers.params, tau_wearer=ens.tau_wearer, key=ens.keys)


def descend(
    ev: tuning.Evaluator,
    to_params: Any,
    theta0: Any,
    extra: Any,
    ens: Ensemble,
    spec: EnsembleSpec,
    w1: float,
    w2: float,
    learning_rate: float,
    steps: int,
    optimizer: str = "rprop",
    progress: tuning.ProgressFn = tuning.no_progress,
    stage: str = "gradient descent (training ensemble)",
) -> robust_tuning.RobustPath:
    """Gradient descent of :func:`training_risk` (CVaR_level of J + P x fell over ``ens``'s members, the
    ``[ensemble]`` level and penalty) over ``to_params(theta, extra)`` from ``theta0``: the robust tuner
    (:func:`sts_jax.tuning.robust_descent.tune`, a step that fells more members is rolled back) on an
    ensemble's wearers and loops, with ``ev``'s simulator and controller."""
    objective = robust_tuning.Objective("cvar", spec.cvar_level, spec.fall_penalty)
    return robust_tuning.tune(
        ev,
        to_params,
        theta0,
        extra,
        member_cases(ens),
        objective,
        w1,
        w2,
        learning_rate,
        steps,
        optimizer,
        progress,
        reject_new_falls=True,
        stage=stage,
        loop=ens.loop,
    )


def training_risk(costs: MemberCosts, w1: float, w2: float, level: float, penalty: float) -> float:
    """CVaR_level over the members of J_i + P x fell_i (a fall keeps the J of its frozen rollout plus the
    finite penalty P, as the robust tuner scores it; an invalid member is scored like a fall, so it is never
    preferred), the objective every ensemble tuner minimises."""
    fell = costs.diverged | costs.invalid
    J = np.asarray(metrics.composite_index(costs.rmse_total, costs.effort, w1, w2)) + penalty * fell
    return float(risk.cvar(np.where(np.isfinite(J), J, np.finfo(float).max / 1e3), level))


def side_rmse(rmse_joint: np.ndarray) -> dict[str, np.ndarray]:
    """Each member's RMS error over one side's three joints, rad, (N,) per side (``"r"``, ``"l"``), from the
    per-joint RMS errors (N, 6) in :data:`~sts_jax.conventions.JOINTS` order."""
    n = len(JOINT_TYPES)
    return {
        side: np.sqrt(np.mean(np.asarray(rmse_joint)[:, i * n : (i + 1) * n] ** 2, axis=1))
        for i, side in enumerate(SIDES)
    }


def summary(costs: MemberCosts, w1: float, w2: float, level: float) -> dict[str, Any]:
    """What every study reports of a controller on the test ensemble (deg, N m, fractions; J dimensionless).

    Statistics are over the scored members: an invalid member (``MemberCosts.invalid``) is neither a stand nor
    a fall and is counted apart (``invalid``); ``stand_rate`` is the standing fraction of the scored ones.
    Where no member is scored, every statistic is ``None``. ``rmse_side_deg``: the same statistics of each
    side's RMS error (over its three joints, recorded samples), which differ where the members are
    left/right asymmetric.
    """
    scored = ~np.asarray(costs.invalid, dtype=bool)
    J = costs.J(w1, w2)[scored]
    rmse_deg = np.rad2deg(costs.rmse_total[scored])
    peak = costs.peak_torque[scored].max(axis=1)
    saturated = costs.saturated[scored]
    diverged = costs.diverged[scored]
    sides = {s: np.rad2deg(r[scored]) for s, r in side_rmse(costs.rmse_joint).items()}
    any_scored = bool(scored.any())

    def stats(x: np.ndarray) -> dict[str, float | None]:
        if not any_scored:
            return {"median": None, f"cvar_{level:g}": None, "worst": None}
        return {
            "median": float(risk.quantiles(x, (0.5,))[0]),
            f"cvar_{level:g}": float(risk.cvar(x, level)),
            "worst": float(np.max(x)),
        }

    def spread(x: np.ndarray, centre: str, centre_fn: Any) -> dict[str, float | None]:
        return {centre: float(centre_fn(x)), "worst": float(np.max(x))} if any_scored else {centre: None, "worst": None}

    return {
        "members": int(scored.shape[0]),
        "stand_rate": float(np.mean(~diverged)) if any_scored else None,
        "falls": int(np.sum(diverged)),
        "invalid": int(np.sum(~scored)),
        "J": stats(J),
        "rmse_total_deg": stats(rmse_deg),
        "rmse_side_deg": {s: stats(x) for s, x in sides.items()},
        "peak_torque_Nm": spread(peak, "median", np.median),
        "saturated_fraction": spread(saturated, "mean", np.mean),
    }


def describe(ens: Ensemble) -> dict[str, Any]:
    """The ensemble's members in report units, for summaries: ranges drawn and the seed."""
    w = ens.wearers

    def rng(x: Any) -> list[float]:
        a = np.asarray(x, dtype=float)
        return [float(a.min()), float(a.max())]

    return {
        "seed": ens.seed,
        "members": ens.size,
        "body_mass_kg": rng(w.body_mass_kg),
        "height_m": rng(w.height_m),
        "asymmetry": rng(w.asymmetry),
        "effort_fraction_actual": rng(w.effort_fraction),
        "effort_fraction_assumed": ens.assumed_effort,
        "delay_samples": rng(ens.delay_samples),
        "noise_std_deg": rng(ens.noise_std_deg),
        "motor_lag_s": rng(ens.motor_lag_s),
    }


class AdaptiveAlpha(NamedTuple):
    """alpha(m, h) = clip(c0 + c1 (m - 75 kg) + c2 (h - 1.75 m), 0, 1), least squares on the training members'
    own best alphas (each member's argmin over the grid of J + P x fell).

    Attributes:
        coef: (c0, c1 per kg, c2 per m).
        train_best: Each training member's best alpha on the grid, (N,).
        r2: Coefficient of determination of the fit on the training members.
    """

    coef: np.ndarray
    train_best: np.ndarray
    r2: float

    def alpha(self, body_mass_kg: Any, height_m: Any) -> np.ndarray:
        """The fitted alpha for wearers of these masses (kg) and statures (m), in [0, 1]."""
        c = self.coef
        return np.clip(c[0] + c[1] * (np.asarray(body_mass_kg) - 75.0) + c[2] * (np.asarray(height_m) - 1.75), 0.0, 1.0)


def fit_adaptive_alpha(
    alphas: np.ndarray, grid_costs: list[MemberCosts], train: Ensemble, w1: float, w2: float, penalty: float
) -> AdaptiveAlpha:
    """Fit :class:`AdaptiveAlpha` on the training members (``grid_costs``: their outcomes at each alpha)."""
    J = np.stack(
        [
            np.asarray(metrics.composite_index(c.rmse_total, c.effort, w1, w2)) + penalty * (c.diverged | c.invalid)
            for c in grid_costs
        ]
    )  # (A, N)
    best = alphas[np.argmin(J, axis=0)]
    m, h = np.asarray(train.wearers.body_mass_kg), np.asarray(train.wearers.height_m)
    X = np.column_stack([np.ones_like(m), m - 75.0, h - 1.75])
    coef, *_ = np.linalg.lstsq(X, best, rcond=None)
    resid = best - X @ coef
    ss = float(np.sum((best - best.mean()) ** 2))
    return AdaptiveAlpha(coef, best, 1.0 - float(np.sum(resid**2)) / ss if ss > 0 else 1.0)


class AlphaEnsemble(NamedTuple):
    """The alpha study on the ensembles: every controller on the test members, and alpha tuned on the
    training members' risk beside the nominal alpha*.

    Attributes:
        train, test: The two ensembles (the test one never seen by the tuner).
        alphas: The ensemble alpha grid.
        training_risk: CVaR_level of J + P x fell over the training members at each alpha.
        training_stand_rate: Fraction of training members standing at each alpha.
        alpha_star: The grid's argmin of the training risk (a step that fells more training members than the
            best one is never chosen: ties in the risk go to the most members standing).
        test_costs: Per-member outcomes on the test ensemble by controller name.
        adaptive: alpha as a function of body mass and stature fitted on the training members
            (:func:`fit_adaptive_alpha`), judged on the test members as ``"Hybrid (alpha(mass, stature))"``.
    """

    train: Ensemble
    test: Ensemble
    alphas: np.ndarray
    training_risk: np.ndarray
    training_stand_rate: np.ndarray
    alpha_star: float
    test_costs: dict[str, MemberCosts]
    adaptive: AdaptiveAlpha | None = None


def alpha_study(
    ev: tuning.Evaluator,
    train: Ensemble,
    test: Ensemble,
    controllers: dict[str, Any],
    base: Any,
    spec: EnsembleSpec,
    w1: float,
    w2: float,
    progress: tuning.ProgressFn = tuning.no_progress,
) -> AlphaEnsemble:
    """Score ``controllers`` (name -> Hybrid parameters) on ``test``; tune alpha of ``base`` on ``train``'s
    risk (:func:`training_risk`) over the ``[ensemble] alpha_step`` grid and score it on ``test`` as
    ``"Hybrid (ensemble alpha*)"``."""
    alphas = np.linspace(0.0, 1.0, int(round(1.0 / spec.alpha_step)) + 1)
    batch = tuning.stack([base._replace(alpha=jnp.asarray(a, dtype=base.lqr.K.dtype)) for a in alphas])

    def risk_of(c: MemberCosts) -> float:
        return training_risk(c, w1, w2, spec.cvar_level, spec.fall_penalty)

    grid_costs = grid(ev, train, batch, progress, "ensemble alpha grid (training members)", risk_of)
    train_risk = np.array([risk_of(c) for c in grid_costs])
    stand = np.array([float(np.mean(~(c.diverged | c.invalid))) for c in grid_costs])
    best = int(np.lexsort((-stand, train_risk))[0])
    alpha_star = float(alphas[best])
    tuned = {
        **controllers,
        "Hybrid (ensemble alpha*)": base._replace(alpha=jnp.asarray(alpha_star, dtype=base.lqr.K.dtype)),
    }
    test_costs = {}
    progress("ensemble test members", 0, len(tuned) + 1)
    for i, (name, params) in enumerate(tuned.items()):
        test_costs[name] = evaluate(ev, test, params)
        progress("ensemble test members", i + 1, len(tuned) + 1)
    adaptive = fit_adaptive_alpha(alphas, grid_costs, train, w1, w2, spec.fall_penalty)
    a_test = adaptive.alpha(test.wearers.body_mass_kg, test.wearers.height_m)
    per_member = tuning.stack([base._replace(alpha=jnp.asarray(a, dtype=base.lqr.K.dtype)) for a in a_test])
    test_costs["Hybrid (alpha(mass, stature))"] = evaluate(ev, test, per_member, per_member=True)
    progress("ensemble test members", len(tuned) + 1, len(tuned) + 1)
    return AlphaEnsemble(train, test, alphas, train_risk, stand, alpha_star, test_costs, adaptive)


FALL_CRITERION = (
    "a member falls when its rollout leaves a joint's range of motion or a joint speed exceeds "
    "50 rad/s (the welded-feet plant cannot lose balance otherwise)"
)
"""The fall criterion, as every summary states it."""


def alpha_summary(res: AlphaEnsemble, w1: float, w2: float, level: float) -> dict[str, Any]:
    """The ``"ensemble"`` section of an alpha study's summary."""
    return {
        "fall_criterion": FALL_CRITERION,
        "cvar_level": level,
        "train": describe(res.train),
        "test": describe(res.test),
        "test_results": {name: summary(c, w1, w2, level) for name, c in res.test_costs.items()},
        "alpha_star_ensemble": res.alpha_star,
        "adaptive_alpha": None
        if res.adaptive is None
        else {
            "model": "alpha = clip(c0 + c1 (mass - 75 kg) + c2 (stature - 1.75 m), 0, 1), least squares on the "
            "training members' own best alphas",
            "c0": float(res.adaptive.coef[0]),
            "c1_per_kg": float(res.adaptive.coef[1]),
            "c2_per_m": float(res.adaptive.coef[2]),
            "r2_train": res.adaptive.r2,
            "train_best_alpha": res.adaptive.train_best.tolist(),
        },
        "alpha_grid": {
            "alphas": res.alphas.tolist(),
            "training_risk": res.training_risk.tolist(),
            "training_stand_rate": res.training_stand_rate.tolist(),
        },
    }
