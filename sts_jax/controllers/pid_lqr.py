"""Joint-space controllers as pure JAX functions over pytrees: PID, LQR and the Hybrid blend.

A :class:`Controller` is a pair of pure functions in the style of optax's ``GradientTransformation``::

    state = controller.init(params)
    tau, state = controller.torque(params, state, obs)

``obs`` is an :class:`Observation`: what the controller measures (through the loop's sensing stage), the
reference, the time and step index of the control sample, and the motor limits. Stateless laws use the empty
state ``()``. All arrays are in the canonical joint order (:data:`sts_jax.conventions.JOINTS`), SI units
(rad, rad/s, N m). Every gain is a traced array, so ``jax.vmap`` over a grid of gains or ``jax.grad`` with
respect to them needs no recompilation. The three laws share one saturation rule and PID's anti-windup, so
``hybrid`` with ``alpha = 0`` (``1``) produces bit-for-bit the torques of ``pid`` (``lqr``) with the same gains.

:data:`CONTROLLERS` is the one registry of controller names (CLI, reports, figures).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any, Generic, NamedTuple, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

P = TypeVar("P")
S = TypeVar("S")


class Observation(NamedTuple):
    """What a controller sees at one control sample.

    Attributes:
        t: Time of the sample, s (scalar).
        step: Index k of the control sample, ``t = k dt`` (integer scalar).
        q: Measured joint angles, rad, shape (6,).
        qd: Measured (or estimated) joint velocities, rad/s, shape (6,).
        q_ref: Reference angles at ``t``, rad, shape (6,).
        qd_ref: Reference velocities at ``t``, rad/s, shape (6,).
        tau_limit: Motor torque limits, N m, shape (6,); the output is clipped to +-tau_limit.
        dt: Control period, s.
    """

    t: Array
    step: Array
    q: Array
    qd: Array
    q_ref: Array
    qd_ref: Array
    tau_limit: Array
    dt: Array


class Controller(NamedTuple, Generic[P, S]):
    """A controller law: ``init(params) -> state`` and ``torque(params, state, obs) -> (tau, state)``.

    Attributes:
        init: Initial controller state from its parameters (``()`` for a stateless law).
        torque: Commanded torque (N m, (6,), already saturated at ``obs.tau_limit``) and the next state.
    """

    init: Callable[[P], S]
    torque: Callable[[P, S, Observation], tuple[Array, S]]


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


class PIDState(NamedTuple):
    """Integrator state: int e dt in rad s, shape (6,)."""

    integral: Array


def _pid_torque(p: PIDParams, s: PIDState, obs: Observation) -> Array:
    e, de = obs.q_ref - obs.q, obs.qd_ref - obs.qd
    # Derivative of the error from the reference and measured velocities, not a numerical difference.
    return p.kp * e + p.ki * s.integral + p.kd * de


def _lqr_torque(p: LQRParams, obs: Observation) -> Array:
    dx = jnp.concatenate([obs.q - obs.q_ref, obs.qd - obs.qd_ref])
    return p.u_op - p.K @ dx


def _saturate(tau: Array, obs: Observation) -> Array:
    return jnp.clip(tau, -obs.tau_limit, obs.tau_limit)


def _saturate_and_integrate(tau: Array, s: PIDState, obs: Observation) -> tuple[Array, PIDState]:
    """Clip to the motor limits; integrate the error unless that would wind the integrator further.

    Anti-windup by conditional integration: while a joint's command is beyond its limit and its error has
    the same sign as the command, its integrator holds.
    """
    e = obs.q_ref - obs.q
    winding = (jnp.abs(tau) > obs.tau_limit) & (e * tau > 0)
    integral = jnp.where(winding, s.integral, s.integral + e * obs.dt)
    return _saturate(tau, obs), PIDState(integral)


@functools.cache
def pid() -> Controller[PIDParams, PIDState]:
    """Per-joint PID with output saturation and conditional-integration anti-windup.

    Example:
        >>> ctrl = pid()
        >>> state = ctrl.init(gains)
        >>> tau, state = ctrl.torque(gains, state, obs)
    """

    def init(params: PIDParams) -> PIDState:
        return PIDState(jnp.zeros_like(params.ki))

    def torque(params: PIDParams, state: PIDState, obs: Observation) -> tuple[Array, PIDState]:
        return _saturate_and_integrate(_pid_torque(params, state, obs), state, obs)

    return Controller(init, torque)


@functools.cache
def lqr() -> Controller[LQRParams, tuple[()]]:
    """LQR tracking law u = u_op - K (x - x_ref), saturated; stateless (state ``()``)."""

    def init(params: LQRParams) -> tuple[()]:
        del params
        return ()

    def torque(params: LQRParams, state: tuple[()], obs: Observation) -> tuple[Array, tuple[()]]:
        return _saturate(_lqr_torque(params, obs), obs), state

    return Controller(init, torque)


@functools.cache
def hybrid() -> Controller[HybridParams, PIDState]:
    """tau = alpha tau_LQR + (1 - alpha) tau_PID, then saturation; the PID part keeps its own integrator."""

    def init(params: HybridParams) -> PIDState:
        return PIDState(jnp.zeros_like(params.pid.ki))

    def torque(params: HybridParams, state: PIDState, obs: Observation) -> tuple[Array, PIDState]:
        return blend(params.alpha, params.lqr, params.pid, state, obs)

    return Controller(init, torque)


def blend(alpha: Array, lqr_params: LQRParams, pid_params: PIDParams, state: PIDState,
          obs: Observation) -> tuple[Array, PIDState]:
    """The Hybrid law at one sample: alpha tau_LQR + (1 - alpha) tau_PID, saturated, with PID's
    conditional-integration anti-windup. Shared by every Hybrid variant (a scheduled alpha, a time-varying LQR
    part), so each is bit for bit :func:`hybrid` when its alpha and LQR gains are constant."""
    tau = alpha * _lqr_torque(lqr_params, obs) + (1.0 - alpha) * _pid_torque(pid_params, state, obs)
    return _saturate_and_integrate(tau, state, obs)


CONTROLLERS: Mapping[str, Callable[[], Controller[Any, Any]]] = {"PID": pid, "LQR": lqr, "Hybrid": hybrid}
"""The registry of controller names: name -> factory. Reports and figures list controllers in this order.
The factories are cached (one instance each), so compiled functions that take a controller as a static
argument are shared."""

CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLERS)


def get(name: str) -> Controller[Any, Any]:
    """The controller registered as ``name`` (``"PID"``, ``"LQR"``, ``"Hybrid"``)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; controllers are {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name]()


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
