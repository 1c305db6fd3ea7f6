"""The controller protocol and what every law shares: the observation, saturation, PID's anti-windup.

A :class:`Controller` is a pair of pure functions in the style of optax's ``GradientTransformation``::

    state = controller.init(params)
    tau, state = controller.torque(params, state, obs)

``obs`` is an :class:`Observation`: what the controller measures (through the loop's sensing stage), the
reference, the time and step index of the control sample, and the motor limits. Stateless laws use the empty
state ``()``. All arrays are in the canonical joint order (:data:`sts_jax.conventions.JOINTS`), SI units
(rad, rad/s, N m). Every law saturates through :func:`saturate`, and every law with an integrator integrates
through :func:`saturate_and_integrate` (conditional-integration anti-windup), so two laws that compute the
same unsaturated torque command the same torque bit for bit.

The laws themselves: :mod:`sts_jax.controllers.pid_lqr` (PID, LQR, Hybrid), :mod:`sts_jax.controllers.tvlqr`,
:mod:`sts_jax.controllers.phase_hybrid`; their names: :mod:`sts_jax.controllers.registry`.
"""

from __future__ import annotations

from collections.abc import Callable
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


class PIDState(NamedTuple):
    """Integrator state: int e dt in rad s, shape (6,)."""

    integral: Array


def saturate(tau: Array, obs: Observation) -> Array:
    """``tau`` (N m, (6,)) clipped to the motor limits +-``obs.tau_limit``."""
    return jnp.clip(tau, -obs.tau_limit, obs.tau_limit)


def saturate_and_integrate(tau: Array, s: PIDState, obs: Observation) -> tuple[Array, PIDState]:
    """Clip ``tau`` (N m, (6,)) to the motor limits; integrate the error e = q_ref - q (rad) over ``obs.dt``
    (s) unless that would wind the integrator further.

    Anti-windup by conditional integration: while a joint's command is beyond its limit and its error has
    the same sign as the command, its integrator holds.
    """
    e = obs.q_ref - obs.q
    winding = (jnp.abs(tau) > obs.tau_limit) & (e * tau > 0)
    integral = jnp.where(winding, s.integral, s.integral + e * obs.dt)
    return saturate(tau, obs), PIDState(integral)


NONNEGATIVE_FIELDS = frozenset({"kp", "ki", "kd"})
"""Parameter fields every law needs >= 0 (PID gains, N m/rad, N m/(rad s), N m s/rad)."""

UNIT_INTERVAL_FIELDS = frozenset({"alpha", "alphas"})
"""Parameter fields every law needs in [0, 1] (the blend; a phase schedule's blends)."""


def _float_leaves(params: Any) -> list[tuple[str, str, Any]]:
    """``(field path, rule, leaf)`` of every floating-point leaf of ``params`` (concrete or traced); ``rule``
    is ``"finite"``, ``"finite and >= 0"`` (:data:`NONNEGATIVE_FIELDS`) or ``"in [0, 1]"``
    (:data:`UNIT_INTERVAL_FIELDS`), by the leaf's own field name."""
    out = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        if leaf is None or not jnp.issubdtype(jnp.result_type(leaf), jnp.floating):
            continue
        names = [getattr(k, "name", None) for k in path]
        field = ".".join(n for n in names if n) or "params"
        last = next((n for n in reversed(names) if n), "")
        rule = (
            "finite and >= 0"
            if last in NONNEGATIVE_FIELDS
            else "in [0, 1]"
            if last in UNIT_INTERVAL_FIELDS
            else "finite"
        )
        out.append((field, rule, leaf))
    return out


def _breaks(a: Any, rule: str, xp: Any) -> Any:
    """Elementwise: where ``a`` breaks ``rule`` (``xp``: numpy or jax.numpy). A NaN breaks every rule."""
    bad = ~xp.isfinite(a)
    if rule == "finite and >= 0":
        bad |= a < 0
    elif rule == "in [0, 1]":
        bad |= (a < 0) | (a > 1)
    return bad


def params_valid(params: Any) -> Array:
    """Traced validity flag of controller parameters: the rules of :func:`check_params` in ``jax.numpy``.

    Usable inside jit/vmap, where :func:`check_params` cannot see the values: the closed loop flags such a
    lane ``invalid`` (neither a stand nor a fall) and never simulates its parameters. Returns a boolean scalar.
    """
    ok = jnp.asarray(True)
    for _, rule, leaf in _float_leaves(params):
        ok &= ~jnp.any(_breaks(jnp.asarray(leaf), rule, jnp))
    return ok


def check_params(params: Any) -> Any:
    """Raise ``ValueError`` naming the field if concrete controller parameters cannot be right: a value that
    is not finite, a PID gain below 0 (:data:`NONNEGATIVE_FIELDS`) or a blend outside [0, 1]
    (:data:`UNIT_INTERVAL_FIELDS`). Traced values (a sweep inside ``jit``/``vmap``) are left to the rollout,
    which flags such a lane ``invalid`` by :func:`params_valid`. Returns ``params``."""
    for field, rule, leaf in _float_leaves(params):
        if isinstance(leaf, jax.core.Tracer):
            continue
        a = np.asarray(leaf)
        bad = _breaks(a, rule, np)
        if bad.any():
            i = int(np.argmax(bad.ravel()))
            raise ValueError(
                f"controller parameter {field} must be {rule}, got {a.ravel()[i]}"
                + (f" (element {i})" if a.size > 1 else "")
            )
    return params
