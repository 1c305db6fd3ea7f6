"""Linearise the MJX plant with ``jax.jacfwd`` and design LQR gains from it.

State x = [q, q'] (12,) and input u = motor torques (6,), canonical joint order, SI units. The continuous
dynamics are x' = f(x, u) = [q', q''(q, q', u)] with q'' from ``mjx.forward``. At an operating point
(q_op, q' = 0, u_op) with u_op the torque that holds q_op against gravity (so f(x_op, u_op) = 0),
A = df/dx and B = df/du. The LQR gain K = R^-1 B^T P comes from the differentiable CARE solver in
:mod:`sts_jax.riccati`, so K is differentiable with respect to Q, R and every plant parameter.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from mujoco import mjx

from sts_jax.controllers import LQRParams
from sts_jax.model import Plant, PlantParams, apply_params
from sts_jax.riccati import lqr_gain


class Linearization(NamedTuple):
    """Continuous-time linear model about an operating point.

    Attributes:
        A: (12, 12), 1/s and 1/s^2 blocks.
        B: (12, 6), rad/(N m s^2) in the lower block.
        q_op: Operating pose, rad, (6,).
        u_op: Holding torque at q_op, N m, (6,).
    """

    A: Array
    B: Array
    q_op: Array
    u_op: Array


def _set_state(plant: Plant, mx: mjx.Model, q: Array, qd: Array, u: Array) -> mjx.Data:
    j = plant.joints
    d = mjx.make_data(mx)
    return d.replace(
        qpos=d.qpos.at[j.qpos].set(q * j.sign),
        qvel=d.qvel.at[j.qvel].set(qd * j.sign),
        ctrl=d.ctrl.at[j.actuator].set(u * j.sign),
    )


def continuous_dynamics(plant: Plant, params: PlantParams):
    """Return f(x, u) -> x' of the plant (canonical coordinates), traceable in ``params``."""
    mx = apply_params(plant, params)
    j = plant.joints

    def f(x: Array, u: Array) -> Array:
        q, qd = x[:6], x[6:]
        d = mjx.forward(mx, _set_state(plant, mx, q, qd, u))
        return jnp.concatenate([qd, d.qacc[j.qvel] * j.sign])

    return f


def holding_torque(plant: Plant, params: PlantParams, q: Array) -> Array:
    """Motor torques (N m) that hold pose ``q`` (rad) at rest: inverse dynamics with q' = q'' = 0."""
    mx = apply_params(plant, params)
    j = plant.joints
    d = mjx.forward(mx, _set_state(plant, mx, q, jnp.zeros(6), jnp.zeros(6)))
    d = mjx.inverse(mx, d.replace(qacc=jnp.zeros_like(d.qacc)))
    gear = mx.actuator_gear[j.actuator, 0]
    return d.qfrc_inverse[j.qvel] * j.sign / gear


@functools.partial(jax.jit, static_argnums=0)
def linearize(plant: Plant, params: PlantParams, q_op: Array) -> Linearization:
    """A, B by forward-mode autodiff of the MJX dynamics at (q_op, 0, u_op) (jitted; plant static)."""
    q_op = jnp.asarray(q_op)
    u_op = holding_torque(plant, params, q_op)
    f = continuous_dynamics(plant, params)
    x_op = jnp.concatenate([q_op, jnp.zeros(6)])
    A, B = jax.jacfwd(f, argnums=(0, 1))(x_op, u_op)
    return Linearization(A, B, q_op, u_op)


def lqr_weights(q11: Array, q22: Array, r: Array) -> tuple[Array, Array]:
    """Q = diag(q11, q22) and R = diag(r) from per-joint weights (each (6,)); Q11 on angles (1/rad^2
    units of cost), Q22 on velocities, R on torques."""
    return jnp.diag(jnp.concatenate([q11, q22])), jnp.diag(r)


def design_lqr(lin: Linearization, q11: Array, q22: Array, r: Array) -> LQRParams:
    """LQR tracking gains K = R^-1 B^T P (CARE) for the linearisation, with u_op as feed-forward."""
    Q, R = lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    K, _ = lqr_gain(lin.A, lin.B, Q, R)
    return LQRParams(K=K, u_op=lin.u_op)
