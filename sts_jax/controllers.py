"""Joint-space controllers as pure JAX functions over pytrees: PID, LQR and the Hybrid blend.

Each factory returns a :class:`Controller`, a pair of pure functions in the style of optax's
``GradientTransformation``::

    state = controller.init(params)
    tau, state = controller.torque(params, state, obs)

All arrays are in the canonical joint order (``model.JOINTS``), SI units (rad, rad/s, N m). Every gain is
a traced array, so ``jax.vmap`` over a grid of gains or ``jax.grad`` with respect to them needs no
recompilation. The three laws share one saturation and anti-windup rule, so ``hybrid`` with
``alpha = 0`` (``1``) produces bit-for-bit the torques of ``pid`` (``lqr``) with the same gains.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array


class Observation(NamedTuple):
    """What a controller sees at one control step.

    Attributes:
        q: Measured joint angles, rad, shape (6,).
        qd: Measured joint velocities, rad/s, shape (6,).
        q_ref: Reference angles, rad, shape (6,).
        qd_ref: Reference velocities, rad/s, shape (6,).
        tau_limit: Motor torque limits, N m, shape (6,); the output is clipped to +-tau_limit.
        dt: Control period, s.
    """

    q: Array
    qd: Array
    q_ref: Array
    qd_ref: Array
    tau_limit: Array
    dt: Array


class PIDParams(NamedTuple):
    """Per-joint PID gains (paper Eq. 2: tau = Kp e + Ki int e dt + Kd de/dt, e = q_ref - q).

    Attributes:
        kp: N m/rad, shape (6,).
        ki: N m/(rad s), shape (6,).
        kd: N m s/rad, shape (6,).
    """

    kp: Array
    ki: Array
    kd: Array


class LQRParams(NamedTuple):
    """LQR tracking law u = u_op - K (x - x_ref), x = [q, q'] (see :mod:`sts_jax.linearize`).

    Attributes:
        K: State-feedback gain, shape (6, 12): N m/rad (first 6 columns), N m s/rad (last 6).
        u_op: Torque holding the operating point against gravity, N m, shape (6,).
    """

    K: Array
    u_op: Array


class HybridParams(NamedTuple):
    """Hybrid blend tau = alpha tau_LQR + (1 - alpha) tau_PID (paper Eq. 4).

    Attributes:
        alpha: Blend weight in [0, 1], scalar or per joint (6,).
        pid: Gains of the PID part.
        lqr: Gains of the LQR part.
    """

    alpha: Array
    pid: PIDParams
    lqr: LQRParams


class PIDState(NamedTuple):
    """Integrator state: int e dt in rad s, shape (6,)."""

    integral: Array


class Controller(NamedTuple):
    """A controller: ``init(params) -> state`` and ``torque(params, state, obs) -> (tau, state)``."""

    init: Callable
    torque: Callable


def _pid_torque(p: PIDParams, s: PIDState, obs: Observation) -> Array:
    e, de = obs.q_ref - obs.q, obs.qd_ref - obs.qd
    # Derivative of the error from the reference and measured velocities, not a numerical difference.
    return p.kp * e + p.ki * s.integral + p.kd * de


def _lqr_torque(p: LQRParams, obs: Observation) -> Array:
    dx = jnp.concatenate([obs.q - obs.q_ref, obs.qd - obs.qd_ref])
    return p.u_op - p.K @ dx


def _saturate_and_integrate(tau: Array, s: PIDState, obs: Observation) -> tuple[Array, PIDState]:
    """Clip to the motor limits; integrate the error unless that would wind the integrator further.

    Anti-windup by conditional integration: while a joint's command is beyond its limit and its error has
    the same sign as the command, its integrator holds.
    """
    e = obs.q_ref - obs.q
    tau_sat = jnp.clip(tau, -obs.tau_limit, obs.tau_limit)
    winding = (jnp.abs(tau) > obs.tau_limit) & (e * tau > 0)
    integral = jnp.where(winding, s.integral, s.integral + e * obs.dt)
    return tau_sat, PIDState(integral)


def _init(params) -> PIDState:
    del params
    return PIDState(jnp.zeros(6))


def pid() -> Controller:
    """Per-joint PID with output saturation and conditional-integration anti-windup.

    Example:
        >>> ctrl = pid()
        >>> state = ctrl.init(gains)
        >>> tau, state = ctrl.torque(gains, state, obs)
    """

    def torque(params: PIDParams, state: PIDState, obs: Observation):
        return _saturate_and_integrate(_pid_torque(params, state, obs), state, obs)

    return Controller(_init, torque)


def lqr() -> Controller:
    """LQR tracking law u = u_op - K (x - x_ref), saturated. Its (unused) integrator state keeps the
    state pytree identical across the three laws, so one rollout code path serves all of them."""

    def torque(params: LQRParams, state: PIDState, obs: Observation):
        return _saturate_and_integrate(_lqr_torque(params, obs), state, obs)

    return Controller(_init, torque)


def hybrid() -> Controller:
    """tau = alpha tau_LQR + (1 - alpha) tau_PID, then saturation; the PID part keeps its own integrator."""

    def torque(params: HybridParams, state: PIDState, obs: Observation):
        a = params.alpha
        tau = a * _lqr_torque(params.lqr, obs) + (1.0 - a) * _pid_torque(params.pid, state, obs)
        return _saturate_and_integrate(tau, state, obs)

    return Controller(_init, torque)
