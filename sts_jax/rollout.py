"""Closed-loop rollouts: one ``lax.scan`` of controller + ``mjx.step`` over a reference trajectory.

One code path serves PID, LQR and Hybrid (any :class:`~sts_jax.controllers.Controller`). Controller and
plant parameters are traced pytrees: wrap :func:`rollout_closed_loop` in ``jax.vmap`` over either (or
both) and ``jax.jit`` it; a new batch shape compiles once. ``jax.grad`` of a scalar of the result (e.g.
:func:`composite_cost`) differentiates through all 4000 steps.

Timing: at step k (time t_k = k dt) the controller reads the state x_k and the reference at t_k and
holds its torque tau_k over [t_k, t_k + dt); MuJoCo's Euler step (implicit in joint damping) gives x_{k+1}.
Records hold (t_k, x_k, tau_k) for k = 0 .. T-1, starting from the reference's initial state.

A rollout that leaves the physically meaningful range (a non-finite state, a joint outside the plant's
range of motion ``plant.joint_range`` — the wearer fell — or |q'| > ``qd_bound``) is flagged ``diverged``
and its state frozen from that step on, so its numbers stay finite and its lane of a vmapped batch cannot
poison the others (or their gradients).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from mujoco import mjx

from sts_jax import metrics
from sts_jax.controllers import Controller, Observation
from sts_jax.model import Plant, PlantParams, apply_params


class Trajectory(NamedTuple):
    """Reference as a pytree of arrays (what the rollout needs from :mod:`sts_jax.reference`).

    Attributes:
        t: Time, s, (T,), uniform step equal to the plant's time step.
        q: Reference angles, rad, (T, 6) canonical order.
        qd: Reference velocities, rad/s, (T, 6).
    """

    t: Array
    q: Array
    qd: Array

    @classmethod
    def from_reference(cls, ref: Any) -> Trajectory:
        """From any object with ``t``, ``q``, ``qd`` arrays (e.g. ``reference.load()``)."""
        return cls(jnp.asarray(ref.t), jnp.asarray(ref.q), jnp.asarray(ref.qd))


class Rollout(NamedTuple):
    """Result of one closed-loop rollout (every ``decimation``-th step recorded).

    Attributes:
        t: Time, s, (N,).
        q, qd: Joint angles (rad) and velocities (rad/s), (N, 6).
        tau: Applied (saturated) torques, N m, (N, 6).
        q_ref: Reference angles, rad, (N, 6).
        diverged: True if the rollout left the valid range (its state froze there).
        sq_error_sum: Sum over motion-window steps and joints of (q_ref - q)^2, rad^2 (every step).
        n_error: Number of (step, joint) samples in that sum.
        effort: Integral of ||tau||^2 dt over the whole rollout, N^2 m^2 s (every step).
    """

    t: Array
    q: Array
    qd: Array
    tau: Array
    q_ref: Array
    diverged: Array
    sq_error_sum: Array
    n_error: Array
    effort: Array

    @property
    def rmse_total(self) -> Array:
        """Pooled RMS tracking error over the motion window and all joints, rad (every step)."""
        return jnp.sqrt(self.sq_error_sum / self.n_error)


def rollout_closed_loop(
    plant: Plant,
    controller: Controller,
    ctrl_params: Any,
    plant_params: PlantParams,
    ref: Trajectory,
    *,
    t_motion_end: float = metrics.T_MOTION_END,
    decimation: int = 1,
    checkpoint: bool = False,
    qd_bound: float = 50.0,
) -> Rollout:
    """Simulate the closed loop over the reference.

    Args:
        plant: The loaded plant (static).
        controller: Any controller (static); its params are traced.
        ctrl_params: The controller's parameter pytree.
        plant_params: Traced plant parameters (wearer, damping, torque limits).
        ref: Reference trajectory; its length sets the number of steps.
        t_motion_end: End of the reference motion, s (RMSE window).
        decimation: Record every n-th step (cost terms always use every step).
        checkpoint: Rematerialise each step in reverse mode (``jax.checkpoint``): far less memory for
            ``jax.grad`` at some extra compute.
        qd_bound: Divergence threshold on |q'|, rad/s.

    Returns:
        A :class:`Rollout`.
    """
    mx = apply_params(plant, plant_params)
    j = plant.joints
    dt = jnp.asarray(plant.dt, dtype=ref.t.dtype)
    d0 = mjx.make_data(mx)
    d0 = d0.replace(qpos=d0.qpos.at[j.qpos].set(ref.q[0] * j.sign), qvel=d0.qvel.at[j.qvel].set(ref.qd[0] * j.sign))
    in_motion = metrics.motion_mask(ref.t, t_motion_end)
    q_lo, q_hi = jnp.asarray(plant.joint_range[:, 0]), jnp.asarray(plant.joint_range[:, 1])

    def step(carry, inputs):
        d, c_state, ok, sq_err, eff = carry
        q_ref, qd_ref, counts = inputs
        q, qd = d.qpos[j.qpos] * j.sign, d.qvel[j.qvel] * j.sign
        obs = Observation(q, qd, q_ref, qd_ref, plant_params.torque_limit, dt)
        tau, c_next = controller.torque(ctrl_params, c_state, obs)
        d_next = mjx.step(mx, d.replace(ctrl=d.ctrl.at[j.actuator].set(tau * j.sign)))
        q_next, qd_next = d_next.qpos[j.qpos] * j.sign, d_next.qvel[j.qvel] * j.sign
        ok_next = ok & jnp.all(jnp.isfinite(q_next) & jnp.isfinite(qd_next))
        ok_next &= jnp.all((q_next > q_lo) & (q_next < q_hi)) & jnp.all(jnp.abs(qd_next) < qd_bound)
        # Freeze a diverged lane: keep its last valid state and controller state.
        d_next = jax.tree.map(lambda a, b: jnp.where(ok_next, a, b), d_next, d)
        c_next = jax.tree.map(lambda a, b: jnp.where(ok_next, a, b), c_next, c_state)
        tau = jnp.where(ok, tau, 0.0)
        sq_err = sq_err + counts * jnp.sum((q_ref - q) ** 2)
        eff = eff + jnp.sum(tau**2) * dt
        return (d_next, c_next, ok_next, sq_err, eff), (q, qd, tau)

    if checkpoint:
        step = jax.checkpoint(step)
    zero = jnp.zeros((), ref.t.dtype)
    carry0 = (d0, controller.init(ctrl_params), jnp.array(True), zero, zero)
    (_, _, ok, sq_err, eff), (q, qd, tau) = jax.lax.scan(
        step, carry0, (ref.q, ref.qd, in_motion.astype(ref.t.dtype))
    )
    n_err = jnp.sum(in_motion) * ref.q.shape[1]
    s = slice(None, None, decimation)
    return Rollout(ref.t[s], q[s], qd[s], tau[s], ref.q[s], ~ok, sq_err, n_err.astype(ref.t.dtype), eff)


def composite_cost(rollout: Rollout, w1: Array, w2: Array) -> Array:
    """Paper Eq. 5: J = w1 RMSE_total + w2 int ||tau||^2 dt (w1 in 1/rad, w2 in 1/(N^2 m^2 s))."""
    return metrics.composite_index(rollout.rmse_total, rollout.effort, w1, w2)
