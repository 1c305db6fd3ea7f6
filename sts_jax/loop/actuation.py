"""The actuation stage of the closed loop: what the motors deliver for the controller's torque command.

An :class:`Actuation` is a pair of pure functions::

    state = actuation.init(params, tau0)
    tau, state = actuation.apply(params, state, tau_cmd, tau_limit, dt)

``apply`` runs once per physics step (the command is held over a control period). :func:`ideal` delivers the
command exactly. :func:`motor` models a geared drive: a torque-rate limit, a first-order torque lag (the
current loop's bandwidth), saturation at the motor limit, and the rotor's reflected inertia
``gear_ratio^2 x rotor_inertia``, which the loop adds to the joint's armature in the physics model. Every
parameter is traced; at its ideal value each option is exactly the identity:

* ``time_constant_s = 0``: no lag; ``rate_limit_Nm_per_s = inf``: no rate limit;
* ``rotor_inertia_kgm2 = 0`` (or ``gear_ratio = 0``): no reflected inertia.

Units: N m, s, N m/s, kg m^2; arrays of shape (6,) in canonical joint order.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array


class ActuatorParams(NamedTuple):
    """Geared-motor model parameters (traced), per joint (6,).

    Attributes:
        time_constant_s: First-order lag from command to delivered torque, s (0 = none).
        rate_limit_Nm_per_s: Largest |d tau / dt| the drive delivers, N m/s (inf = none).
        gear_ratio: Motor-to-joint reduction (dimensionless).
        rotor_inertia_kgm2: Rotor inertia on the motor side, kg m^2; reflected to the joint as
            ``gear_ratio^2 x rotor_inertia`` (MuJoCo's armature).
    """

    time_constant_s: Array
    rate_limit_Nm_per_s: Array
    gear_ratio: Array
    rotor_inertia_kgm2: Array


class ActuatorState(NamedTuple):
    """The drive's memory at the previous physics step, N m, (6,) each.

    Attributes:
        u: The rate-limited command (the rate limiter's own output, before the lag).
        tau: The delivered torque.
    """

    u: Array
    tau: Array


class Actuation(NamedTuple):
    """An actuation model.

    Attributes:
        init: ``init(params, tau0) -> state``; ``tau0`` is the first command (the drive is taken to be in
            steady state before t = 0).
        apply: ``apply(params, state, tau_cmd, tau_limit, dt) -> (tau, state)``, once per physics step.
        armature: ``armature(params) -> (6,)`` reflected inertia added to the joints, kg m^2; ``None`` when
            the model adds none (the plant is left exactly as it is).
    """

    init: Callable[..., Any]
    apply: Callable[..., tuple[Array, Any]]
    armature: Callable[[Any], Array] | None = None


def ideal() -> Actuation:
    """The commanded torque, exactly (the controller already saturates it)."""

    def init(params: Any, tau0: Array) -> tuple[()]:
        return ()

    def apply(params: Any, state: tuple[()], tau_cmd: Array, tau_limit: Array, dt: Array):
        return tau_cmd, state

    return Actuation(init, apply, None)


def ideal_params(n: int = 6) -> ActuatorParams:
    """Parameters at which :func:`motor` delivers the command exactly and adds no inertia."""
    return ActuatorParams(
        time_constant_s=jnp.zeros(n),
        rate_limit_Nm_per_s=jnp.full(n, jnp.inf),
        gear_ratio=jnp.ones(n),
        rotor_inertia_kgm2=jnp.zeros(n),
    )


def reflected_inertia(params: ActuatorParams) -> Array:
    """Rotor inertia seen at the joint, ``gear_ratio^2 x rotor_inertia``, kg m^2."""
    return params.gear_ratio**2 * params.rotor_inertia_kgm2


def motor() -> Actuation:
    """Rate limit, then first-order lag, then saturation (see the module docstring).

    Per physics step of length dt: the rate limiter's output ``u_k = u_{k-1} + clip(cmd - u_{k-1}, -r dt, r dt)``
    (slew rate r), then the lag ``tau_k = tau_{k-1} + (1 - exp(-dt / T)) (u_k - tau_{k-1})`` (exact discretisation
    of ``T tau' = u - tau`` for u held over the step), then ``clip(tau, -limit, limit)``.
    """

    def init(params: ActuatorParams, tau0: Array) -> ActuatorState:
        return ActuatorState(tau0, tau0)

    def apply(params: ActuatorParams, state: ActuatorState, tau_cmd: Array, tau_limit: Array, dt: Array):
        r = params.rate_limit_Nm_per_s
        limited = jnp.isfinite(r)
        r_dt = jnp.where(limited, r, 0.0) * dt
        u = jnp.where(limited, state.u + jnp.clip(tau_cmd - state.u, -r_dt, r_dt), tau_cmd)
        T = params.time_constant_s
        lag = T > 0
        a = 1.0 - jnp.exp(-dt / jnp.where(lag, T, 1.0))
        tau = jnp.where(lag, state.tau + a * (u - state.tau), u)
        tau = jnp.clip(tau, -tau_limit, tau_limit)
        return tau, ActuatorState(u, tau)

    return Actuation(init, apply, reflected_inertia)


IDEAL = ideal()
"""The ideal actuation model (one instance, so loops built with it share a compile)."""

MOTOR = motor()
"""The geared-motor model (one instance, so loops built with it share a compile)."""
