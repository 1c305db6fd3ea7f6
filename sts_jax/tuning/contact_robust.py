"""One law for a population of wearers on the contact plant: a blend of the contact-designed LQG and a PD
whose targets, gains and feed-forward are tuned over the training ensemble.

The contact LQG (:mod:`sts_jax.controllers.lqg_law`) is designed about one nominal wearer's motion. Its gains
are high and its linearisation carries that wearer's contact modes (the nominal's feet lift while seated),
so another body, even one whose segments are 5 % longer, leaves the design's model and falls. The shooting
search's stiff joint PD (:mod:`sts_jax.tuning.contact_nominal`) needs no model and stands about half of the
held-out wearers in the ideal loop. The law here is the paper's blend on the contact plant:

    tau = alpha c_LQG + (1 - alpha) [f s U(t) + Kp (q_t(t) - q^) + Kd (q_t'(t) - q^')],

* ``c_LQG`` the contact LQG's command (its estimator and feed-forward as designed);
* ``q^``, ``q^'`` the joint angles and velocities of the LQG's state estimate (its Kalman filter on the
  exoskeleton's encoders, pelvis IMU and kinematic base; in the ideal loop the exact state), so both parts
  read the same sensors;
* ``q_t`` the PD's targets: the seat-consistent re-plan plus piecewise-linear offsets at the search's knots
  (:class:`~sts_jax.tuning.contact_nominal.Knots`);
* ``Kp``, ``Kd`` the search's PD gains times one factor per joint type (hip, knee, ankle; both sides);
* ``U(t)`` the nominal's torque, scaled by the wearer's mass times stature over the nominal's (``s``: what a
  clinician knows of a wearer) and by a share ``f`` in [0, 1].

The estimator predicts with the command actually delivered (the blend, not the LQG's own), so a blend is
one consistent loop. Per wearer the LQG's nominal states are re-expressed for that wearer's legs
(:func:`member_law`: the same joint angles and pelvis pitch, the base where that wearer's heels are where
the nominal's are), which the kinematic base measurement needs.

:func:`search` tunes the PD part by CMA-ES (evosax) over the training members: the share of members that
fall first, then the CVaR of a per-member score (:func:`member_score`), seeded. Units SI; angles in the
design vector are degrees, gain factors their natural logarithm.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco.mjx as mjx
import numpy as np
from evosax.algorithms import CMA_ES
from jax import Array

from sts_jax.controllers import lqg_law
from sts_jax.loop import contact_outcomes, estimated
from sts_jax.plant.contact import ContactSimulator
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning.contact_nominal import Knots, Plan

GAIN_TYPES = 3
"""Gain factors in the design vector: hip, knee, ankle (both sides share them)."""


class Design(NamedTuple):
    """The PD part's free parameters, unpacked from the design vector (:func:`unpack`).

    Attributes:
        offsets_deg: The knots' target offsets, deg, (free knots x 3,).
        log_gain: Natural log of the factor on the PD gains per joint type (hip, knee, ankle), (3,).
        feedforward: Share f of the scaled nominal torque, in [0, 1].
    """

    offsets_deg: Array
    log_gain: Array
    feedforward: Array


def size(knots: Knots) -> int:
    """Length of the design vector: the knots' offsets, the gain factors, the feed-forward share."""
    return knots.free * 3 + GAIN_TYPES + 1


def unpack(theta: Array, knots: Knots) -> Design:
    """The :class:`Design` of vector ``theta`` (the feed-forward share clipped to [0, 1])."""
    k = knots.free * 3
    return Design(theta[:k], theta[k : k + GAIN_TYPES], jnp.clip(theta[k + GAIN_TYPES], 0.0, 1.0))


def pack(design: Design) -> Array:
    """The design vector of ``design``."""
    return jnp.concatenate([design.offsets_deg, design.log_gain, jnp.reshape(design.feedforward, (1,))])


class PD(NamedTuple):
    """The PD part of the blend for one wearer (canonical joint order).

    Attributes:
        q_target: Target angles, rad, (N, 6).
        qd_target: Target velocities, rad/s, (N, 6).
        kp: Stiffness per joint, N m/rad, (6,).
        kd: Damping per joint, N m s/rad, (6,).
        feedforward: Feed-forward torque, N m, (N, 6).
    """

    q_target: Array
    qd_target: Array
    kp: Array
    kd: Array
    feedforward: Array


def pd_part(design: Design, plan: Plan, knots: Knots, U: Array, kp: float, kd: float, scale: Array, dt: float) -> PD:
    """The PD of ``design`` about the re-plan ``plan`` (its targets plus the knots' offsets), the base gains
    ``kp``, ``kd`` and the nominal torque ``U`` (N m, (N, 6)) scaled by ``scale`` (the wearer's mass x
    stature over the nominal's) and the design's share (traceable)."""
    n = U.shape[0]
    o, od = knots.offsets(design.offsets_deg, jnp.arange(n) * dt)
    g = jnp.tile(jnp.exp(design.log_gain), 2)
    return PD(jnp.asarray(plan.q) + o, jnp.asarray(plan.qd) + od, kp * g, kd * g, design.feedforward * scale * U)


def member_law(sim: ContactSimulator, nominal: mjx.Model, member: mjx.Model, law: lqg_law.LQGParams) -> Any:
    """``law`` with its nominal states re-expressed for the wearer of ``member``: joint angles and pelvis
    pitch kept, the base's x and z moved by the difference between where the two bodies' legs put it with
    the heels where the nominal's are at each sample, and their velocities by that difference's central
    differences (traceable; the nominal's own model leaves the law unchanged)."""
    base, nq = sim.contacts.base, member.nq  # type: ignore[union-attr]

    def shift(x: Array) -> Array:
        heels = sim.heel_points(nominal, x[:nq])
        return sim.base_from_heels(member, x[:nq], heels) - sim.base_from_heels(nominal, x[:nq], heels)

    dxz = jax.vmap(shift)(law.X)
    dv = jnp.asarray(jnp.gradient(dxz, sim.dt, axis=0))
    X = law.X.at[:, base[0]].add(dxz[:, 0]).at[:, base[1]].add(dxz[:, 1])
    X = X.at[:, nq + base[0]].add(dv[:, 0]).at[:, nq + base[1]].add(dv[:, 1])
    return law._replace(X=X)


def rollout(
    sim: ContactSimulator,
    model: mjx.Model,
    law: lqg_law.LQGParams,
    pd: PD,
    alpha: Array,
    start: mjx.Data,
    *,
    tau_limit: Array,
    delay: int,
    a: Array,
    sensors: estimated.Sensors,
    key: Array,
) -> estimated.Records:
    """The blend (module docstring) with weight ``alpha`` on the LQG (a scalar, or one per sample (N,)) in
    the loop of :func:`sts_jax.loop.estimated.rollout` (``delay`` command samples, static; lag coefficient
    ``a``; ``sensors``' noise), from ``start``; commands clipped at ``tau_limit`` (N m). Traceable."""
    nq, last = model.nq, law.X.shape[0] - 1
    jq, jv, sign = sim.joints.qpos, sim.joints.qvel, sim.joints.sign
    heels = jax.vmap(lambda x: sim.heel_points(model, x[:nq]))(law.X)
    a = jnp.broadcast_to(jnp.asarray(a, law.U.dtype), (6,))
    d_law = lqg_law.delay_of(law)
    weight = jnp.broadcast_to(jnp.asarray(alpha, law.U.dtype), (law.X.shape[0],))

    def body(carry: tuple, k: Array) -> tuple[tuple, estimated.Records]:
        d, memory, held, tau_prev, key = carry
        key, sub = jax.random.split(key)
        y = estimated.measure(sim, model, d, heels[k], sensors, sub)
        c_lqg, post = lqg_law.command(law, memory, k, y)
        xh = law.X[k] + post
        kt = jnp.minimum(k + d_law, last)  # the PD aims where the LQG aims: at the sample its command lands
        c_pd = (
            pd.feedforward[kt]
            + pd.kp * (pd.q_target[kt] - xh[jq] * sign)
            + pd.kd * (pd.qd_target[kt] - xh[nq + jv] * sign)
        )
        c = jnp.clip(weight[k] * c_lqg + (1.0 - weight[k]) * c_pd, -tau_limit, tau_limit)
        memory = lqg_law.advance(law, memory, k, post, c)
        queue = jnp.concatenate([held, c[None]])
        tau = (1.0 - a) * tau_prev + a * queue[0]
        x = jnp.concatenate([d.qpos, d.qvel])
        nxt = sim.step(model, d, tau)
        return (nxt, memory, queue[1:], tau, key), estimated.Records(sim.observe(model, nxt), x, tau, xh - x)

    carry = (start, lqg_law.init(law), law.command[:delay], law.U[0], key)
    return jax.lax.scan(body, carry, jnp.arange(law.X.shape[0]))[1]


class Outcome(NamedTuple):
    """One wearer's rollout reduced to scalars (JAX; see :func:`outcome`)."""

    stood: Array
    fell: Array
    fall_s: Array
    seat_off_s: Array
    reseated: Array
    min_com_margin_m: Array
    saturated_share: Array
    peak_torque_over_limit: Array
    rmse_vs_target_deg: Array
    rmse_vs_moco_deg: Array
    score: Array


def outcome(
    rec: estimated.Records,
    sim: ContactSimulator,
    weight_N: Array,
    tau_limit: Array,
    q_target: Array,
    q_moco: Array,
    motion: int,
) -> Outcome:
    """The rollout's :func:`~sts_jax.loop.contact_outcomes.outcome` and its tracking (joint RMSE over the
    first ``motion`` samples, or up to the fall, against the PD's targets and the Moco reference, deg),
    saturation (share of torque samples at a limit, the peak torque over its limit) and score
    (:func:`member_score`)."""
    n = rec.tau.shape[0]
    t = jnp.arange(n) * sim.dt
    out = contact_outcomes.outcome(t, rec.obs, weight_N, False)
    q = rec.x[:, sim.joints.qpos] * sim.joints.sign
    end = jnp.where(jnp.isfinite(out.fall_s), jnp.round(out.fall_s / sim.dt), motion)
    window = (jnp.arange(n) < jnp.clip(end, 1, motion))[:, None]

    def rmse(ref: Array) -> Array:
        return jnp.rad2deg(jnp.sqrt(jnp.sum(window * (q - ref) ** 2) / (6 * jnp.sum(window))))

    return Outcome(
        out.stood,
        out.fell,
        out.fall_s,
        out.seat_off_s,
        out.reseated,
        out.min_com_margin_m,
        jnp.mean(jnp.abs(rec.tau) >= tau_limit - 1e-9),
        jnp.max(jnp.abs(rec.tau) / tau_limit),
        rmse(q_target),
        rmse(q_moco),
        member_score(out, n * sim.dt),
    )


def member_score(out: contact_outcomes.ContactOutcome, t_end: float, margin_goal_m: float = 0.03) -> Array:
    """A wearer's score (lower is better): ``10 + (t_end - fall_s)`` if they fell, 3 if they sat back down,
    200 per metre of CoM margin short of ``margin_goal_m`` if they did not fall."""
    fall = jnp.where(jnp.isfinite(out.fall_s), out.fall_s, t_end)
    margin = jnp.where(jnp.isfinite(out.min_com_margin_m), out.min_com_margin_m, -1.0)
    return (
        jnp.where(out.fell, 10.0 + (t_end - fall), 0.0)
        + 3.0 * out.reseated
        + 200.0 * jnp.maximum(0.0, margin_goal_m - margin) * ~out.fell
    )


def risk(stood: Array, score: Array, level: float) -> Array:
    """The search's objective over members: 10 x the share that did not stand, plus 0.1 x the CVaR at
    ``level`` of their scores (the mean of the worst 1 - level share)."""
    n = score.shape[0]
    worst = max(1, int(np.ceil((1.0 - level) * n)))
    return 10.0 * (1.0 - jnp.mean(stood)) + 0.1 * jnp.mean(jnp.sort(score)[-worst:])


class Found(NamedTuple):
    """What :func:`search` found: the best design vector (deg / log / share), its objective and training
    stand rate, the best objective after each generation, and the wall time (s, compilation included)."""

    theta: np.ndarray
    objective: float
    stand_rate: float
    history: np.ndarray
    wall_s: float


def search(
    objective: Any,
    theta0: Array,
    scale: Array,
    *,
    generations: int,
    population: int,
    seed: int,
    progress: tuning.ProgressFn = tuning.no_progress,
    stage: str = "robust search",
) -> Found:
    """CMA-ES (evosax) from ``theta0`` in coordinates scaled by ``scale`` (the initial std of each entry of
    the design vector, in its units; CMA-ES itself starts at std 1 in the scaled coordinates),
    ``population`` candidates a generation scored by ``objective`` (a jitted batch: (P, D) -> (objective
    (P,), stand rate (P,))), seeded; ``theta0`` itself is scored by the same compiled batch and kept if
    nothing beats it."""
    t0 = time.perf_counter()
    theta0, scale = jnp.asarray(theta0), jnp.asarray(scale, theta0.dtype)
    f0, s0 = objective(jnp.broadcast_to(theta0, (population, theta0.shape[0])))
    best, best_rate, best_theta = float(f0[0]), float(s0[0]), np.asarray(theta0)
    z0 = jnp.zeros_like(theta0)
    es = CMA_ES(population_size=population, solution=z0)
    params = es.default_params.replace(std_init=jnp.asarray(1.0))
    key = jax.random.key(seed)
    key, k0 = jax.random.split(key)
    state = es.init(k0, z0, params)
    history = []
    for g in range(generations):
        key, k_ask, k_tell = jax.random.split(key, 3)
        z, state = es.ask(k_ask, state, params)
        pop = theta0 + z * scale
        f, rate = objective(pop)
        state, _ = es.tell(k_tell, z, f, state, params)
        i = int(jnp.argmin(f))
        if float(f[i]) < best:
            best, best_rate, best_theta = float(f[i]), float(rate[i]), np.asarray(pop[i])
        history.append(best)
        progress(stage, g + 1, generations, best)
    return Found(best_theta, best, best_rate, np.asarray(history), time.perf_counter() - t0)


def scales(knots: Knots, offsets_deg: float, log_gain: float, feedforward: float) -> Array:
    """The search's initial std per entry of the design vector: ``offsets_deg`` (deg) for every offset,
    ``log_gain`` for every gain factor's logarithm, ``feedforward`` for the share."""
    return jnp.concatenate(
        [jnp.full(knots.free * 3, offsets_deg), jnp.full(GAIN_TYPES, log_gain), jnp.array([feedforward])]
    )


def mass_stature_scale(body_mass_kg: Array, height_m: Array, nominal_mass_kg: float, nominal_height_m: float) -> Array:
    """The feed-forward's wearer scale s: body mass x stature over the nominal wearer's."""
    return jnp.asarray(body_mass_kg) * jnp.asarray(height_m) / (nominal_mass_kg * nominal_height_m)
