"""A time-varying LQG law about a nominal trajectory, for a loop with command delay and motor lag.

Designed by :func:`design` from the plant's linearisation along a nominal (states ``X``, delivered torques
``U``) with the pieces of :mod:`sts_jax.controllers.lqg`; run one control sample at a time by :func:`step`::

    state = init(params)
    command, state = step(params, state, k, y)    # y: the measurement at sample k, as C x

Per sample k: the Kalman update of the deviation estimate from the measurement's deviation
``y - C X_k``; the command ``c_ff,k - K_k z_k`` with z the estimate extended by the law's own memory (the
torque its model delivered last sample and the commands still in the delay); then the prediction to k + 1
through the model's delivered torque. The command is not clipped here: the loop saturates it, and the
model's delivered torque is then off by what was clipped (the law assumes its command was applied).

Everything is a traced array (vmap over wearers or noise levels, grad through the design); units those of
the linearisation (SI).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from sts_jax.controllers import lqg
from sts_jax.controllers.base import Controller


class LQGParams(NamedTuple):
    """The designed law (N control samples; nx plant states, nu torques, ny measurements, d delay samples).

    Attributes:
        K: Gains on z = [dx, dtau_prev, held commands], (N, nu, nx + nu (1 + d)), N m per unit of z.
        L: Kalman gains, (N, nx, ny).
        A: Plant state Jacobians of one sample, (N, nx, nx).
        B: Plant Jacobians with respect to the delivered torque, (N, nx, nu), per N m.
        X: Nominal states, (N, nx).
        U: Nominal delivered torques, (N, nu), N m.
        command: Nominal commands aligned with U, (N, nu), N m: ``command[k]`` is the command whose delivery
            (d samples after it was issued) through the lag gives ``U[k]`` from ``U[k - 1]``
            (:func:`sts_jax.controllers.lqg.feedforward_commands` with no delay); the law issues
            ``command[k + d]`` at sample k, and before sample 0 the drive held ``U[0]``.
        C: Measurement matrix, (ny, nx).
        a: Lag coefficient per joint, (nu,) (1: no lag).
    """

    K: Array
    L: Array
    A: Array
    B: Array
    X: Array
    U: Array
    command: Array
    C: Array
    a: Array


class LQGState(NamedTuple):
    """The law's memory between samples.

    Attributes:
        prior: Estimate of dx_k before sample k's measurement, (nx,).
        tau_prev: Torque the model delivered over the previous sample, (nu,), N m.
        held: Commands issued but not yet delivered, oldest first, (d, nu), N m.
        estimate: The last sample's estimate of its dx after its measurement, (nx,).
    """

    prior: Array
    tau_prev: Array
    held: Array
    estimate: Array


def design(
    A: Array,
    B: Array,
    X: Array,
    U: Array,
    *,
    delay: int,
    a: Array,
    Q: Array,
    R: Array,
    C: Array,
    W: Array,
    V: Array,
    P0: Array,
    hold_factor: float | None = 5.0,
) -> LQGParams:
    """The law for z's weights ``Q`` ((nz, nz), :func:`sts_jax.controllers.lqg.augmented_size`) and the
    command's ``R`` ((nu, nu)), the process and measurement covariances ``W`` ((nx, nx)) and ``V`` ((ny, ny))
    of the measurement ``y = C x`` and the prior covariance ``P0`` of the first state. ``hold_factor``:
    gains larger than that many times the median sample's are held at the last normal one
    (:func:`sts_jax.controllers.lqg.hold_outliers`); ``None`` keeps them."""
    a = jnp.broadcast_to(jnp.asarray(a, B.dtype), U.shape[-1:])
    F, G = lqg.augment(A, B, delay, a)
    K = lqg.lqr_gains(F, G, Q, R)
    if hold_factor is not None:
        K = lqg.hold_outliers(K, hold_factor)
    L = lqg.kalman_gains(A, C, W, V, P0)
    return LQGParams(K, L, A, B, X, U, lqg.feedforward_commands(U, 0, a), C, a)


def delay_of(params: LQGParams) -> int:
    """The command delay, in samples, that the law was designed for (static: from the gains' shape)."""
    nx, nu = params.B.shape[1:]
    return (params.K.shape[2] - nx) // nu - 1


def init(params: LQGParams) -> LQGState:
    """The memory at sample 0: no deviation expected, the drive at the nominal's first torque, the delay
    holding the nominal's commands for samples 0 ... d - 1."""
    zero = jnp.zeros(params.X.shape[1], params.X.dtype)
    return LQGState(zero, params.U[0], params.command[: delay_of(params)], zero)


def command(params: LQGParams, state: LQGState, k: Array, y: Array) -> tuple[Array, Array]:
    """The law's command at sample ``k`` (N m, unclipped) for the measurement ``y`` ((ny,)), and its estimate
    of the state's deviation dx_k after that measurement (the filter's posterior). Past the last sample the
    last sample's arrays are used."""
    n = params.X.shape[0]
    k = jnp.clip(k, 0, n - 1)
    d = delay_of(params)
    post = state.prior + params.L[k] @ (y - params.C @ params.X[k] - params.C @ state.prior)
    held_nominal = params.command[jnp.minimum(k + jnp.arange(d), n - 1)]  # issued at k - d ... k - 1
    dtau_prev = state.tau_prev - params.U[jnp.maximum(k - 1, 0)]
    z = jnp.concatenate([post, dtau_prev, (state.held - held_nominal).reshape(-1)])
    return params.command[jnp.minimum(k + d, n - 1)] - params.K[k] @ z, post


def advance(params: LQGParams, state: LQGState, k: Array, post: Array, issued: Array) -> LQGState:
    """The memory at k + 1 after the command ``issued`` at sample ``k`` (N m; the law's own command, or
    whatever the loop issued in its place, as a blend does) from the posterior ``post``: the issued command
    joins the delay queue, the model's drive delivers the oldest through its lag, and the filter predicts
    dx_{k+1} with that delivered torque."""
    k = jnp.clip(k, 0, params.X.shape[0] - 1)
    queue = jnp.concatenate([state.held, issued[None]])
    tau = (1.0 - params.a) * state.tau_prev + params.a * queue[0]
    prior = params.A[k] @ post + params.B[k] @ (tau - params.U[k])
    return LQGState(prior, tau, queue[1:], post)


def step(params: LQGParams, state: LQGState, k: Array, y: Array) -> tuple[Array, LQGState]:
    """The command at sample ``k`` (N m, unclipped) for the measurement ``y`` ((ny,)), and the memory at
    k + 1 (see the module docstring): :func:`command`, then :func:`advance` with that command."""
    c, post = command(params, state, k, y)
    return c, advance(params, state, k, post, c)


class Reading(NamedTuple):
    """What the law reads at one control sample (its observation, in place of the joint-level
    :class:`~sts_jax.controllers.base.Observation` of the welded laws).

    Attributes:
        step: Index k of the control sample (integer scalar).
        y: The measurement, (ny,) (:mod:`sts_jax.loop.estimated`: joint encoders, pelvis IMU, kinematic base).
        tau_limit: Motor torque limits, N m, (nu,).
    """

    step: Array
    y: Array
    tau_limit: Array


def torque(params: LQGParams, state: LQGState, obs: Reading) -> tuple[Array, LQGState]:
    """:func:`step`'s command clipped at ``obs.tau_limit`` (N m), and the next memory (whose model assumes the
    command unclipped, as the loop's drive delivers it)."""
    command, state = step(params, state, obs.step, obs.y)
    return jnp.clip(command, -obs.tau_limit, obs.tau_limit), state


@functools.cache
def contact_lqg() -> Controller[LQGParams, LQGState]:
    """The law as a :class:`~sts_jax.controllers.base.Controller`: ``init`` and :func:`torque` (a
    :class:`Reading` as its observation)."""
    return Controller(init, torque)  # type: ignore[arg-type]
