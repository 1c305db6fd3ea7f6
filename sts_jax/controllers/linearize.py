"""Linearise the plant with ``jax.jacfwd`` and design LQR gains from it.

State x = [q, q'] (12,) and input u = motor torques (6,), canonical joint order, SI units. The continuous
dynamics are x' = f(x, u) = [q', q''(q, q', u)] with q'' from the simulator's forward dynamics
(``mjx.forward`` for MJX). At an operating point (q_op, q' = 0, u_op) with u_op the torque that holds q_op
against gravity (so f(x_op, u_op) = 0), A = df/dx and B = df/du. The LQR gain K = R^-1 B^T P comes from the
differentiable CARE solver in :mod:`sts_jax.controllers.riccati`, so K is differentiable with respect to Q, R and every
plant parameter.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from sts_jax.controllers.pid_lqr import LQRParams
from sts_jax.controllers.riccati import lqr_gain
from sts_jax.plant.model import PlantParams
from sts_jax.plant.simulator import Simulator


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


def continuous_dynamics(sim: Simulator, params: PlantParams):
    """Return f(x, u) -> x' of the plant (canonical coordinates), traceable in ``params``."""
    model = sim.prepare(params)
    n = sim.joints.n

    def f(x: Array, u: Array) -> Array:
        q, qd = x[:n], x[n:]
        return jnp.concatenate([qd, sim.forward_dynamics(model, q, qd, u)])

    return f


def holding_torque(sim: Simulator, params: PlantParams, q: Array) -> Array:
    """Motor torques (N m) that hold pose ``q`` (rad) at rest: inverse dynamics with q' = q'' = 0."""
    return sim.holding_torque(sim.prepare(params), q)


def inverse_dynamics(sim: Simulator, params: PlantParams, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> Array:
    """Joint torques (N m) that produce accelerations ``qdd`` (rad/s^2) at state (``q``, ``qd``):
    tau = M(q) (qdd - q''(q, qd, 0)), i.e. M qdd plus the gravity, Coriolis and damping torques.

    Shapes (..., 6): leading axes (samples of a trajectory) are vmapped. Traceable in ``params``.
    """
    model = sim.prepare(params)

    def one(q, qd, qdd):
        free = sim.forward_dynamics(model, q, qd, jnp.zeros_like(q))
        return sim.mass_matrix(model, q) @ (qdd - free)

    q, qd, qdd = (jnp.asarray(x) for x in (q, qd, qdd))
    flat = [x.reshape(-1, q.shape[-1]) for x in (q, qd, qdd)]
    return jax.vmap(one)(*flat).reshape(q.shape)


@functools.partial(jax.jit, static_argnums=0)
def joint_inertia(sim: Simulator, params: PlantParams, q: Array) -> Array:
    """Diagonal of the joint-space inertia matrix M(q), kg m^2, canonical order."""
    return jnp.diagonal(sim.mass_matrix(sim.prepare(params), jnp.asarray(q)))


@functools.partial(jax.jit, static_argnums=0)
def linearize(sim: Simulator, params: PlantParams, q_op: Array) -> Linearization:
    """A, B by forward-mode autodiff of the dynamics at (q_op, 0, u_op) (jitted; simulator static)."""
    q_op = jnp.asarray(q_op)
    u_op = holding_torque(sim, params, q_op)
    f = continuous_dynamics(sim, params)
    x_op = jnp.concatenate([q_op, jnp.zeros_like(q_op)])
    A, B = jax.jacfwd(f, argnums=(0, 1))(x_op, u_op)
    return Linearization(A, B, q_op, u_op)


def lqr_weights(q11: Array, q22: Array, r: Array) -> tuple[Array, Array]:
    """Q = diag(q11, q22) and R = diag(r) from per-joint weights (each (6,)); Q11 on angles (1/rad^2
    units of cost), Q22 on velocities, R on torques."""
    return jnp.diag(jnp.concatenate([q11, q22])), jnp.diag(r)


def _check_weights(q11: ArrayLike, q22: ArrayLike, r: ArrayLike) -> None:
    """``ValueError`` unless the concrete weights are finite, Q11, Q22 >= 0 and R > 0 (tracers pass)."""
    for name, w, strict in (("Q11", q11, False), ("Q22", q22, False), ("R", r, True)):
        if not isinstance(w, jax.core.Tracer):
            a = np.asarray(w, dtype=float)
            if not np.all(np.isfinite(a)) or np.any(a <= 0 if strict else a < 0):
                raise ValueError(
                    f"LQR weight {name} must be finite and {'> 0' if strict else '>= 0'}, got {a.tolist()}"
                )


def design_lqr(lin: Linearization, q11: Array, q22: Array, r: Array) -> LQRParams:
    """LQR tracking gains K = R^-1 B^T P (CARE) for the linearisation, with u_op as feed-forward.

    Raises ``ValueError`` (concrete values only; inside jit a failed design shows as NaN gains, which the
    rollout flags as diverged) when the weights are not positive or the Riccati solve fails.
    """
    _check_weights(q11, q22, r)
    Q, R = lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    K, _ = lqr_gain(lin.A, lin.B, Q, R)
    if not isinstance(K, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(K))):
        bad = (
            "the linearisation is not finite (non-physical plant parameters?)"
            if not (np.all(np.isfinite(np.asarray(lin.A))) and np.all(np.isfinite(np.asarray(lin.B))))
            else "the Riccati equation has no stabilising solution for these weights"
        )
        raise ValueError(f"LQR design failed: K is not finite; {bad}")
    return LQRParams(K=K, u_op=lin.u_op)


class SampledPDStability(NamedTuple):
    """Stability of each joint's PD loop sampled at dt on its own inertia (the integral term neglected).

    With a = Kp dt^2 / I and b = Kd dt / I, the semi-implicit Euler loop is stable iff 0 < b < 2 and
    0 < a < 4 - 2 b (Jury's test on its characteristic polynomial). Attributes are (6,) arrays.
    """

    a: np.ndarray
    b: np.ndarray
    stable: np.ndarray


def sampled_pd_stability(
    sim: Simulator, params: PlantParams, q: Array, kp: Array, kd: Array, dt: float
) -> SampledPDStability:
    """:class:`SampledPDStability` of PD gains (N m/rad, N m s/rad) at pose ``q`` with control period dt (s).

    This is the check behind the exoskeleton-alone result: the paper's Kd = 12 N m s/rad on a foot of
    2.7e-3 kg m^2 gives b > 2 at 1 kHz. Saturation turns such a loop into a limit cycle rather than a blow-up,
    so the rollout alone may not show it.
    """
    inertia = np.asarray(joint_inertia(sim, params, jnp.asarray(q)))
    a = np.asarray(kp) * dt**2 / inertia
    b = np.asarray(kd) * dt / inertia
    return SampledPDStability(a, b, (b > 0) & (b < 2) & (a > 0) & (a < 4 - 2 * b))
