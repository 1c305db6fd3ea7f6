"""A nominal sit-to-stand on the contact plant: a motion that is a state of the plant and stands up.

A law designed about a trajectory needs that trajectory to be one the plant can follow. The Moco reference
is not, on the contact plant: with its joint angles and the feet flat the pelvis sits up to 30 mm inside the
seat early in the rise, and the body's centre of mass is barely over the heels at seat-off. Two steps make
a nominal that is:

1. :func:`replan`, the **seat-consistent re-plan**: at every sample, the symmetric joint angles nearest the
   reference (least squares, Levenberg-Marquardt) whose flat-feet pose
   (:meth:`~sts_jax.plant.contact.ContactSimulator.base_pose`) keeps the pelvis and thigh spheres out of the
   seat (to within ``seat_allowance_m``) and, once the reference has come over the feet, the centre of mass
   at least ``margin_m`` ahead of the heels; the change to the reference is then smoothed in time (Gaussian)
   and its velocity is the smoothed change's derivative.
2. :func:`search`, **shooting**: a stiff joint PD (``kp``, ``kd``, no feed-forward) tracks the re-plan plus
   piecewise-linear angle offsets at a few knots (both sides the same), on the contact plant itself, and
   CMA-ES (evosax) searches the offsets for a rollout that stands, stays off the seat, keeps a CoM margin
   and stays near the reference (:func:`fitness`). Its best rollout is the nominal: the states, the torques
   the PD delivered and the solver's warm starts along it (:class:`Nominal`), which the design linearises.

Angles are in the package's canonical joint order and sign (flexion positive), radians inside; the search's
offsets are degrees (the unit a reader of the knots' table thinks in).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import mujoco.mjx as mjx
import numpy as np
from evosax.algorithms import CMA_ES
from jax import Array
from jax.typing import ArrayLike
from scipy.ndimage import gaussian_filter1d

from sts_jax.conventions import FS_HZ, MOTION_DURATION_S, SIDES
from sts_jax.loop import contact_outcomes
from sts_jax.plant.contact import ContactSimulator
from sts_jax.tuning import evaluator as tuning

SEAT_SPHERES: tuple[str, ...] = ("pelvis_back", "pelvis_front", "thigh_pad_r", "thigh_pad_l")
"""The contact MJCF's geoms (spheres) that rest on the seat: the re-plan keeps them out of it."""

SEATED_FOOT_LOAD = 0.02
"""While seated a foot carrying less than this fraction of the body weight counts as lifted (the fitness's
seated-feet term): a wearer's feet stay planted on the floor while the seat carries them."""

LM_ITERATIONS = 60
"""Levenberg-Marquardt iterations per sample of the re-plan (it converges in fewer than 20)."""


class Plan(NamedTuple):
    """The re-planned joint motion (canonical order, both sides equal), numpy.

    Attributes:
        q: Angles, rad, (N, 6).
        qd: Angular velocities, rad/s, (N, 6) (the time derivative of ``q``).
        seat_gap_m: Smallest clearance of the seat spheres above the seat at each sample of the raw
            (unsmoothed) solution, m, (N,) (negative: inside, by at most about ``seat_allowance_m``).
        heel_margin_m: CoM ahead of the rear heel at each sample of the raw solution, m, (N,).
    """

    q: np.ndarray
    qd: np.ndarray
    seat_gap_m: np.ndarray
    heel_margin_m: np.ndarray


class Knots(NamedTuple):
    """Where the search's angle offsets are free (times in s).

    The offset is zero at ``times[0]`` and ``times[1]`` (the seated start is the reference's), free at
    ``times[2:-1]``, and held from the last free knot to ``times[-1]`` (the end of the rollout); between knots
    it is linear in time.
    """

    times: np.ndarray

    @property
    def free(self) -> int:
        """The number of free knots (each has three offsets: hip, knee, ankle)."""
        return len(self.times) - 3

    def offsets(self, theta_deg: Array, t: Array) -> tuple[Array, Array]:
        """Angle and velocity offsets at times ``t`` (s), rad and rad/s, (len(t), 6), from the free knots'
        offsets ``theta_deg`` (deg, (free * 3,): hip, knee, ankle per knot; both sides the same)."""
        free = theta_deg.reshape(self.free, 3)
        values = jnp.concatenate([jnp.zeros((2, 3), theta_deg.dtype), free, free[-1:]], axis=0)
        times = jnp.asarray(self.times, theta_deg.dtype)
        o = jax.vmap(lambda col: jnp.interp(t, times, col), in_axes=1, out_axes=1)(values)
        slope = jnp.diff(values, axis=0) / jnp.diff(times)[:, None]
        segment = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, len(self.times) - 2)
        od = slope[segment]
        sides = len(SIDES)
        return jnp.deg2rad(jnp.tile(o, (1, sides))), jnp.deg2rad(jnp.tile(od, (1, sides)))


class Nominal(NamedTuple):
    """The shooting search's best rollout: what the design linearises about (numpy).

    Attributes:
        theta_deg: The best knots' offsets, deg, (free * 3,).
        q_target: The PD's target angles (re-plan + offsets), rad, (N, 6).
        qd_target: Its target velocities, rad/s, (N, 6).
        X: Plant states before each sample, [qpos, qvel] in MJCF coordinates, (N, nq + nv).
        U: Torques the PD delivered at each sample (saturated), N m, canonical order, (N, 6).
        warmstart: The solver's warm start (``qacc_warmstart``) before each sample, (N, nv).
        fitness: The best fitness (:func:`fitness`).
        history: Best fitness after each generation, (G,).
        wall_s: Wall time of the search, s (compilation included).
    """

    theta_deg: np.ndarray
    q_target: np.ndarray
    qd_target: np.ndarray
    X: np.ndarray
    U: np.ndarray
    warmstart: np.ndarray
    fitness: float
    history: np.ndarray
    wall_s: float


def motion_samples(n: int) -> int:
    """How many of ``n`` samples (at :data:`FS_HZ`) are the motion: the RMSE window, the hold excluded."""
    return min(n, int(round(MOTION_DURATION_S * FS_HZ)))


def _seat_spheres(sim: ContactSimulator) -> np.ndarray:
    m = sim.plant.sim_model
    ids = [int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)) for n in SEAT_SPHERES]
    if min(ids) < 0:
        raise ValueError(f"contact plant {sim.plant.name!r} lacks a seat sphere of {SEAT_SPHERES}")
    return np.asarray(ids)


def posture(sim: ContactSimulator, model: mjx.Model, q: Array) -> tuple[Array, Array]:
    """At joint angles ``q`` (rad, canonical, (6,)) with the feet flat: the seat spheres' clearance above the
    seat (m, (4,), negative inside) and the CoM's distance ahead of the rearmost heel sphere centre (m)."""
    c, spheres = sim.contacts, _seat_spheres(sim)
    assert c is not None
    d = mjx.kinematics(model, mjx.make_data(model).replace(qpos=sim.base_pose(model, q)))
    d = mjx.com_pos(model, d)
    seat_top = model.geom_pos[c.seat, 2] + model.geom_size[c.seat, 2]
    gap = d.geom_xpos[spheres, 2] - model.geom_size[spheres, 0] - seat_top
    heel = jnp.min(d.geom_xpos[c.feet[:, 0], 0])
    return gap, d.subtree_com[0, 0] - heel


def replan(
    sim: ContactSimulator,
    model: mjx.Model,
    q_ref: Array,
    t: Array,
    *,
    seat_allowance_m: float = 3e-4,
    margin_m: float = 0.06,
    margin_from_s: float = 0.95,
    margin_ramp_s: float = 0.2,
    smoothing_s: float = 0.02,
) -> Plan:
    """The seat-consistent re-plan of ``q_ref`` (rad, canonical, (N, 6), its right side used for both) at
    times ``t`` (s, (N,)), see the module docstring.

    Per sample it minimises ``|q - q_ref|^2 + (30 pen)^2 + (10 w max(0, margin_m - m))^2`` over the three
    joints (both sides equal), with ``pen`` the deepest seat sphere's penetration beyond
    ``seat_allowance_m`` (m), ``m`` the CoM's distance ahead of the heels (m) and ``w`` ramping from 0 to 1
    over ``margin_ramp_s`` from ``margin_from_s`` (s, when the reference's CoM reaches the feet). The change
    to the reference is smoothed by a Gaussian of ``smoothing_s`` (s) standard deviation."""
    q3_ref = jnp.asarray(q_ref)[:, :3]
    w = jnp.clip((jnp.asarray(t) - margin_from_s) / margin_ramp_s, 0.0, 1.0)

    def full(q3: Array) -> Array:
        return jnp.tile(q3, len(SIDES))

    def residual(q3: Array, q3r: Array, wk: Array) -> Array:
        gap, margin = posture(sim, model, full(q3))
        pen = jnp.maximum(0.0, -(gap + seat_allowance_m))
        return jnp.concatenate([q3 - q3r, 30.0 * pen, 10.0 * wk * jnp.maximum(0.0, margin_m - margin)[None]])

    def solve(q3r: Array, wk: Array) -> Array:
        def cost(q: Array) -> Array:
            return jnp.sum(residual(q, q3r, wk) ** 2)

        def iterate(carry: tuple[Array, Array], _: None) -> tuple[tuple[Array, Array], None]:
            q, lam = carry
            r = residual(q, q3r, wk)
            J = jax.jacfwd(residual)(q, q3r, wk)
            dq = jnp.linalg.solve(J.T @ J + lam * jnp.eye(3, dtype=q.dtype), -J.T @ r)
            better = cost(q + dq) < jnp.sum(r**2)
            return (jnp.where(better, q + dq, q), jnp.where(better, 0.3 * lam, 10.0 * lam)), None

        (q, _), _ = jax.lax.scan(iterate, (q3r, jnp.asarray(1e-3, q3r.dtype)), None, length=LM_ITERATIONS)
        return q

    q3 = jax.jit(jax.vmap(solve))(q3_ref, w)
    gap, margin = jax.jit(jax.vmap(lambda q: posture(sim, model, full(q))))(q3)
    dt = float(np.mean(np.diff(np.asarray(t))))
    change = gaussian_filter1d(np.asarray(q3 - q3_ref), smoothing_s / dt, axis=0, mode="nearest")
    q = np.asarray(q_ref, dtype=float) + np.tile(change, len(SIDES))
    return Plan(q, np.gradient(q, dt, axis=0), np.asarray(gap).min(axis=1), np.asarray(margin))


class Fitness(NamedTuple):
    """One candidate's score and what it is made of.

    Attributes:
        value: The fitness (lower is better, dimensionless): ``10 + (t_end - fall_s)`` if it fell, plus 3 if
            the wearer sat back down, plus ``rmse_weight`` x the joint RMSE against the reference (deg, over
            the motion), plus ``margin_penalty`` x the CoM margin's shortfall below ``margin_goal_m`` (m) if it
            did not fall, plus ``foot_penalty`` x the share of the samples before seat-off at which a foot carries
            less than :data:`SEATED_FOOT_LOAD` of the weight (feet lifted while seated).
        seated_lift_share: That share.
        outcome: The rollout's :class:`~sts_jax.loop.contact_outcomes.ContactOutcome`.
        rmse_deg: Joint RMSE against the Moco reference over the motion (the hold excluded), deg.
    """

    value: Array
    outcome: contact_outcomes.ContactOutcome
    rmse_deg: Array
    seated_lift_share: Array


def pd_rollout(
    sim: ContactSimulator,
    model: mjx.Model,
    q_target: Array,
    qd_target: Array,
    kp: ArrayLike,
    kd: ArrayLike,
    limit: Array,
) -> tuple[Array, Array, Array, Array, contact_outcomes.ContactObservation]:
    """The stiff PD ``kp (q_target - q) + kd (qd_target - qd)`` (N m/rad, N m s/rad; scalars or per joint
    (6,)), clipped at ``limit``
    (N m), from the targets' first sample with the feet at rest: per sample the state before it
    ([qpos, qvel]), the delivered torque (canonical), the warm start, the joint angles (canonical, rad), and
    the observation after it."""
    start = sim.init(model, q_target[0], qd_target[0])

    def body(d: mjx.Data, k: Array) -> tuple[mjx.Data, tuple]:
        q, qd = sim.joint_state(d)
        tau = jnp.clip(kp * (q_target[k] - q) + kd * (qd_target[k] - qd), -limit, limit)
        d2 = sim.step(model, d, tau)
        return d2, (jnp.concatenate([d.qpos, d.qvel]), tau, d.qacc_warmstart, q, sim.observe(model, d2))

    _, (x, tau, ws, q, obs) = jax.lax.scan(body, start, jnp.arange(q_target.shape[0]))
    return x, tau, ws, q, obs


def fitness(
    sim: ContactSimulator,
    model: mjx.Model,
    plan_q: Array,
    plan_qd: Array,
    q_ref: Array,
    knots: Knots,
    theta_deg: Array,
    *,
    kp: float,
    kd: float,
    limit: Array,
    weight_N: Array,
    margin_goal_m: float,
    margin_penalty: float,
    foot_penalty: float = 0.0,
    rmse_weight: float = 0.05,
) -> Fitness:
    """The shooting search's score of the knots' offsets ``theta_deg`` (see :class:`Fitness`; traceable)."""
    n = plan_q.shape[0]
    dt = sim.dt
    t = jnp.arange(n) * dt
    o, od = knots.offsets(theta_deg, t)
    _, _, _, q, obs = pd_rollout(sim, model, plan_q + o, plan_qd + od, kp, kd, limit)
    out = contact_outcomes.outcome(t, obs, weight_N, False)
    motion = motion_samples(n)
    rmse = jnp.rad2deg(jnp.sqrt(jnp.mean((q[:motion] - q_ref[:motion]) ** 2)))
    t_end = n * dt
    fall = jnp.where(jnp.isfinite(out.fall_s), out.fall_s, t_end)
    margin = jnp.where(jnp.isfinite(out.min_com_margin_m), out.min_com_margin_m, -1.0)
    seated = ~(t >= jnp.where(jnp.isfinite(out.seat_off_s), out.seat_off_s, t_end))
    lifted = jnp.min(obs.foot_normal_N, axis=-1) < SEATED_FOOT_LOAD * weight_N
    lift_share = jnp.sum(lifted & seated) / jnp.maximum(jnp.sum(seated), 1)
    value = (
        jnp.where(out.fell, 10.0 + (t_end - fall), 0.0)
        + 3.0 * out.reseated
        + rmse_weight * rmse
        + margin_penalty * jnp.maximum(0.0, margin_goal_m - margin) * ~out.fell
        + foot_penalty * lift_share
    )
    return Fitness(value, out, rmse, lift_share)


def search(
    sim: ContactSimulator,
    model: mjx.Model,
    plan: Plan,
    q_ref: ArrayLike,
    knots: Knots,
    *,
    kp: float,
    kd: float,
    limit: Array,
    weight_N: Array,
    generations: int,
    population: int,
    std_deg: float,
    margin_goal_m: float,
    margin_penalty: float,
    seed: int,
    foot_penalty: float = 0.0,
    progress: tuning.ProgressFn = tuning.no_progress,
) -> Nominal:
    """CMA-ES over the knots' offsets from zero (std ``std_deg``, ``population`` candidates a generation,
    one vmapped batch of rollouts each), seeded; returns the best candidate's rollout as the
    :class:`Nominal` (the zero offsets included as a candidate of their own)."""
    t0 = time.perf_counter()
    pq, pqd, qr = (jnp.asarray(a) for a in (plan.q, plan.qd, q_ref))

    def score(theta: Array) -> Array:
        return fitness(
            sim,
            model,
            pq,
            pqd,
            qr,
            knots,
            theta,
            kp=kp,
            kd=kd,
            limit=limit,
            weight_N=weight_N,
            margin_goal_m=margin_goal_m,
            margin_penalty=margin_penalty,
            foot_penalty=foot_penalty,
        ).value

    batch: Callable[[Array], Array] = jax.jit(jax.vmap(score))
    theta0 = jnp.zeros(knots.free * 3, dtype=pq.dtype)
    # the zero offsets scored by the batch's own compiled program (one compile for the whole search)
    best = float(batch(jnp.broadcast_to(theta0, (population, theta0.shape[0])))[0])
    es = CMA_ES(population_size=population, solution=theta0)
    params = es.default_params.replace(std_init=jnp.asarray(std_deg))
    key = jax.random.key(seed)
    key, k0 = jax.random.split(key)
    state = es.init(k0, theta0, params)
    best_theta = np.zeros(knots.free * 3)
    history = []
    for g in range(generations):
        key, k_ask, k_tell = jax.random.split(key, 3)
        pop, state = es.ask(k_ask, state, params)
        f = batch(pop)
        state, _ = es.tell(k_tell, pop, f, state, params)
        i = int(jnp.argmin(f))
        if float(f[i]) < best:
            best, best_theta = float(f[i]), np.asarray(pop[i])
        history.append(best)
        progress("nominal search", g + 1, generations, best)
    return nominal_of(sim, model, plan, knots, best_theta, kp=kp, kd=kd, limit=limit)._replace(
        fitness=best, history=np.asarray(history), wall_s=time.perf_counter() - t0
    )


def nominal_of(
    sim: ContactSimulator,
    model: mjx.Model,
    plan: Plan,
    knots: Knots,
    theta_deg: ArrayLike,
    *,
    kp: ArrayLike,
    kd: ArrayLike,
    limit: Array,
) -> Nominal:
    """The :class:`Nominal` of the knots' offsets ``theta_deg`` (deg): the PD's rollout about ``plan`` with
    them (what :func:`search` returns for its best; fitness NaN, no history, here), stiffness ``kp`` (N m/rad)
    and damping ``kd`` (N m s/rad), scalars or one per joint (6,)."""
    pq, pqd = jnp.asarray(plan.q), jnp.asarray(plan.qd)
    n = pq.shape[0]
    theta = np.asarray(theta_deg, dtype=float)
    o, od = knots.offsets(jnp.asarray(theta, pq.dtype), jnp.arange(n) * sim.dt)
    qt, qdt = pq + o, pqd + od
    x, tau, ws, _, _ = jax.jit(pd_rollout, static_argnums=(0,))(sim, model, qt, qdt, kp, kd, limit)
    return Nominal(
        theta,
        np.asarray(qt),
        np.asarray(qdt),
        np.asarray(x),
        np.asarray(tau),
        np.asarray(ws),
        float("nan"),
        np.zeros(0),
        0.0,
    )
