"""Joint-space controllers as pure JAX functions over pytrees: PID, LQR and the Hybrid blend.

Each law is a :class:`~sts_jax.controllers.base.Controller` (``init(params) -> state``,
``torque(params, state, obs) -> (tau, state)`` over an :class:`~sts_jax.controllers.base.Observation`; both
are re-exported here). All arrays are in the canonical joint order (:data:`sts_jax.conventions.JOINTS`), SI
units (rad, rad/s, N m). Every gain is a traced array, so ``jax.vmap`` over a grid of gains or ``jax.grad``
with respect to them needs no recompilation. The three laws share one saturation rule and PID's anti-windup
(:mod:`sts_jax.controllers.base`), so ``hybrid`` with ``alpha = 0`` (``1``) produces bit-for-bit the torques of
``pid`` (``lqr``) with the same gains.

Their names (and every other law's) are in :mod:`sts_jax.controllers.registry`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from sts_jax.controllers.base import Controller, Observation, PIDState, saturate, saturate_and_integrate

__all__ = [  # Controller, Observation and PIDState are re-exported from sts_jax.controllers.base
    "Controller",
    "HybridParams",
    "LQRParams",
    "Observation",
    "PIDParams",
    "PIDState",
    "blend",
    "check_pid",
    "hybrid",
    "lqr",
    "pid",
]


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
    """LQR tracking law u = u_op - K (x - x_ref), x = [q, q'] (see :mod:`sts_jax.controllers.linearize`).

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


def _pid_torque(p: PIDParams, s: PIDState, obs: Observation) -> Array:
    e, de = obs.q_ref - obs.q, obs.qd_ref - obs.qd
    # Derivative of the error from the reference and measured velocities, not a numerical difference.
    return p.kp * e + p.ki * s.integral + p.kd * de


def _lqr_torque(p: LQRParams, obs: Observation) -> Array:
    dx = jnp.concatenate([obs.q - obs.q_ref, obs.qd - obs.qd_ref])
    return p.u_op - p.K @ dx


@functools.cache
def pid() -> Controller[PIDParams, PIDState]:
    """Per-joint PID with output saturation and conditional-integration anti-windup.

    Examples:
        >>> ctrl = pid()
        >>> state = ctrl.init(gains)
        >>> tau, state = ctrl.torque(gains, state, obs)
    """

    def init(params: PIDParams) -> PIDState:
        return PIDState(jnp.zeros_like(params.ki))

    def torque(params: PIDParams, state: PIDState, obs: Observation) -> tuple[Array, PIDState]:
        return saturate_and_integrate(_pid_torque(params, state, obs), state, obs)

    return Controller(init, torque)


@functools.cache
def lqr() -> Controller[LQRParams, tuple[()]]:
    """LQR tracking law u = u_op - K (x - x_ref), saturated; stateless (state ``()``)."""

    def init(params: LQRParams) -> tuple[()]:
        del params
        return ()

    def torque(params: LQRParams, state: tuple[()], obs: Observation) -> tuple[Array, tuple[()]]:
        return saturate(_lqr_torque(params, obs), obs), state

    return Controller(init, torque)


@functools.cache
def hybrid() -> Controller[HybridParams, PIDState]:
    """tau = alpha tau_LQR + (1 - alpha) tau_PID, then saturation; the PID part keeps its own integrator."""

    def init(params: HybridParams) -> PIDState:
        return PIDState(jnp.zeros_like(params.pid.ki))

    def torque(params: HybridParams, state: PIDState, obs: Observation) -> tuple[Array, PIDState]:
        return blend(params.alpha, params.lqr, params.pid, state, obs)

    return Controller(init, torque)


def blend(
    alpha: Array, lqr_params: LQRParams, pid_params: PIDParams, state: PIDState, obs: Observation
) -> tuple[Array, PIDState]:
    """The Hybrid law at one sample: alpha tau_LQR + (1 - alpha) tau_PID, saturated, with PID's
    conditional-integration anti-windup. Shared by every Hybrid variant (a scheduled alpha, a time-varying LQR
    part), so each is bit for bit :func:`hybrid` when its alpha and LQR gains are constant.

    Args:
        alpha: Blend weight in [0, 1] (dimensionless), scalar or per joint (6,).
        lqr_params: The LQR part's gains at this sample.
        pid_params: The PID part's gains.
        state: The PID part's integrator (rad s).
        obs: The observation at this sample.

    Returns:
        ``(tau, state)``: the saturated torque, N m, (6,), and the next integrator state.
    """
    tau = alpha * _lqr_torque(lqr_params, obs) + (1.0 - alpha) * _pid_torque(pid_params, state, obs)
    return saturate_and_integrate(tau, state, obs)


def check_pid(params: PIDParams) -> PIDParams:
    """Raise ``ValueError`` naming the gain and joint if concrete PID gains are negative or not finite."""
    for name in ("kp", "ki", "kd"):
        x = getattr(params, name)
        if isinstance(x, jax.core.Tracer):
            continue
        a = np.asarray(x, dtype=float)
        bad = ~np.isfinite(a) | (a < 0)
        if bad.any():
            i = int(np.argmax(bad.ravel()))
            raise ValueError(f"PIDParams.{name} must be finite and >= 0, got {a.ravel()[i]} (element {i})")
    return params
