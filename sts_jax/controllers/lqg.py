"""Time-varying LQG pieces for a sampled plant whose torque commands reach the joints late and smoothed.

The loop of an exoskeleton (``sts_jax.loop``) delays each command by ``d`` control samples and passes it
through a first-order torque lag (the drive's current loop): the torque delivered over sample k is

    tau_k = (1 - a) tau_{k-1} + a c_{k-d},    a = 1 - exp(-dt / T)

(the exact discretisation of ``T tau' = c - tau`` for a command held over the sample, as
:func:`sts_jax.loop.actuation.motor` applies it; ``T = 0`` gives ``a = 1``, no lag). A gain designed on the
plant's own (A, B) ignores those ``d + 1`` samples of memory and, stiff enough to hold a wearer, can be
destabilised by them. Here the plant's discrete linearisation along a trajectory, dx_{k+1} = A_k dx_k + B_k
dtau_k (deviations from the trajectory's states and delivered torques), is extended by that memory to

    z_k = [dx_k, dtau_{k-1}, dc_{k-d}, ..., dc_{k-1}],    v_k = dc_k (the command's deviation),

which the controller knows exactly except dx (it issued the commands). :func:`augment` builds the extended
model, :func:`lqr_gains` its time-varying LQR gains (the finite-horizon Riccati recursion), :func:`kalman_gains`
the time-varying Kalman filter of dx from what an exoskeleton measures, and :func:`feedforward_commands` the
commands whose delivered torque is the trajectory's. Every function is a pure, traceable map of arrays
(leading axis: the N samples); units are those of the linearisation (SI: rad, m, N m, s).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from sts_jax.controllers.riccati import dlqr_terms


def lag_coefficient(dt: ArrayLike, time_constant_s: ArrayLike) -> Array:
    """``a = 1 - exp(-dt / T)``, the share of a step in the command that a first-order lag of time constant
    ``T`` (s) delivers within one sample of length ``dt`` (s); 1 for ``T = 0`` (no lag)."""
    T = jnp.asarray(time_constant_s)
    return jnp.where(T > 0, 1.0 - jnp.exp(-jnp.asarray(dt) / jnp.where(T > 0, T, 1.0)), 1.0)


def augmented_size(nx: int, nu: int, delay: int) -> int:
    """Length of z: the plant's ``nx``, the previous delivered torque ``nu`` and ``delay`` held commands."""
    return nx + nu * (1 + delay)


def augment(A: Array, B: Array, delay: int, a: ArrayLike) -> tuple[Array, Array]:
    """The extended model z_{k+1} = F_k z_k + G_k v_k of the module docstring.

    Args:
        A: (N, nx, nx) state Jacobians of one sample.
        B: (N, nx, nu) Jacobians with respect to the delivered torque.
        delay: Command delay in whole samples (static, >= 0).
        a: Lag coefficient (:func:`lag_coefficient`), scalar or (nu,).

    Returns:
        F (N, nz, nz) and G (N, nz, nu), nz = :func:`augmented_size`.
    """
    if delay < 0:
        raise ValueError(f"delay must be >= 0 samples, got {delay}")
    N, nx, nu = B.shape
    nz = augmented_size(nx, nu, delay)
    a = jnp.broadcast_to(jnp.asarray(a, B.dtype), (nu,))
    keep, take = jnp.diag(1.0 - a), jnp.diag(a)
    # the torque delivered over sample k in terms of z_k (S) and v_k (H): (1 - a) dtau_{k-1} + a dc_{k-d};
    # the held commands move up by one (shift) and the newest is v_k (feed)
    S = jnp.zeros((nu, nz), B.dtype).at[:, nx : nx + nu].set(keep)
    shift = jnp.zeros((nz - nx - nu, nz), B.dtype)
    feed = jnp.zeros((nz - nx - nu, nu), B.dtype)
    if delay:
        S = S.at[:, nx + nu : nx + 2 * nu].set(take)
        H = jnp.zeros((nu, nu), B.dtype)
        rows = jnp.arange((delay - 1) * nu)
        shift = shift.at[rows, nx + 2 * nu + rows].set(1.0)
        feed = feed.at[(delay - 1) * nu :, :].set(jnp.eye(nu, dtype=B.dtype))
    else:
        H = take

    def one(Ak: Array, Bk: Array) -> tuple[Array, Array]:
        top = jnp.concatenate([Ak, jnp.zeros((nx, nz - nx), B.dtype)], axis=1) + Bk @ S
        F = jnp.concatenate([top, S, shift], axis=0)
        G = jnp.concatenate([Bk @ H, H, feed], axis=0)
        return F, G

    return jax.vmap(one)(A, B)


def feedforward_commands(U: Array, delay: int, a: ArrayLike) -> Array:
    """Commands c (N, nu) whose delivered torque is ``U`` (N, nu) from sample ``delay`` on, the lag started
    in steady state at ``U[0]``: ``c_{k-d} = (U_k - (1 - a) U_{k-1}) / a``; the last ``delay`` commands (which
    would act past the horizon) hold the last one. Where U steps, c overshoots it by 1 / a."""
    a = jnp.broadcast_to(jnp.asarray(a, U.dtype), U.shape[-1:])
    prev = jnp.concatenate([U[:1], U[:-1]])
    c = (U - (1.0 - a) * prev) / a
    if delay:
        c = jnp.concatenate([c[delay:], jnp.repeat(c[-1:], delay, axis=0)])
    return c


def lqr_gains(F: Array, G: Array, Q: Array, R: Array, Q_final: Array | None = None) -> Array:
    """Time-varying LQR gains K_k (N, nu, nz) minimising sum_k z_k' Q z_k + v_k' R v_k + z_N' Q_final z_N
    (``Q_final`` defaults to ``Q``) under z_{k+1} = F_k z_k + G_k v_k, by the backward Riccati recursion
    P_k = Q + F_k' P_{k+1} (F_k - G_k K_k), K_k = (R + G_k' P_{k+1} G_k)^-1 G_k' P_{k+1} F_k; v_k = -K_k z_k."""

    def back(P: Array, FG: tuple[Array, Array]) -> tuple[Array, Array]:
        Fk, Gk = FG
        K, closed = dlqr_terms(Fk, Gk, R, P)
        P = Q + Fk.T @ P @ closed
        return 0.5 * (P + P.T), K

    return jax.lax.scan(back, Q if Q_final is None else Q_final, (F, G), reverse=True)[1]


def kalman_gains(A: Array, C: Array, W: Array, V: Array, P0: Array) -> Array:
    """Time-varying Kalman gains L_k (N, nx, ny) of the filter x^+_k = x^-_k + L_k (y_k - C x^-_k),
    x^-_{k+1} = A_k x^+_k + B_k dtau_k, for dx_{k+1} = A_k dx_k + w_k, y_k = C dx_k + e_k with covariances
    W (process, (nx, nx)) and V (measurement, (ny, ny)) and prior covariance ``P0`` of dx_0 (the forward
    Riccati recursion; ``A`` (N, nx, nx), ``C`` (ny, nx))."""

    def fwd(P: Array, Ak: Array) -> tuple[Array, Array]:
        L = jnp.linalg.solve(C @ P @ C.T + V, C @ P).T
        P = Ak @ (P - L @ C @ P) @ Ak.T + W
        return 0.5 * (P + P.T), L

    return jax.lax.scan(fwd, P0, A)[1]


def hold_outliers(K: Array, factor: float = 5.0) -> Array:
    """Gains (N, ...) whose largest entry exceeds ``factor`` x the median sample's replaced by the last
    sample's before them that does not. On the contact plant the recursion meets, at seat-off, samples
    where the seat's stiffness is about to vanish and its gains on the base rows reach ~1e6 (a gain no
    drive can apply and no estimate supports); this holds the gain of the last sample before them."""
    size = jnp.max(jnp.abs(K.reshape(K.shape[0], -1)), axis=1)
    bad = size > factor * jnp.median(size)
    last_good = jax.lax.associative_scan(jnp.maximum, jnp.where(bad, 0, jnp.arange(K.shape[0])))
    return K[last_good]
