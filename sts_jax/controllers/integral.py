"""Integral action for the model-based laws: LQI, so a feed-forward computed from the wrong model still tracks.

A feed-forward u_ff from the nominal model (LQR's u_op, TVLQR's inverse dynamics) is wrong by the model error
for any other wearer, and a proportional-derivative state feedback leaves a steady error of (its K)^-1 times
that torque error. Integral action removes it. The tracking error x~ = x - x_ref = [q - q_ref, q' - q_ref'] is
augmented with its angle integral w = int (q - q_ref) dt (rad s; the controller keeps z = -w, the PID's
integrator of q_ref - q, :class:`~sts_jax.controllers.base.PIDState`), so w' = C x~ and::

    d/dt [x~; w] = [[A, 0], [C, 0]] [x~; w] + [B; 0] du,    C = [I 0]

LQR on the augmented system with Q_aug = diag(Q, Q_w) (:func:`augment`) gives K_aug = [K, Kz] and the law

    u = u_ff - K x~ - Kz w

(:func:`lqi`, saturated; the integrator holds while a joint is saturated and its error would wind it further,
the conditional-integration anti-windup every law here shares). Q_w = ``integral_weight`` x Q's angle block:
the integral weight (1/s^2) sets how fast the integral state is driven to zero compared with the angle error;
its square root is roughly the integral loop's bandwidth (rad/s).

* **LQR+u_ff+I**: the LQI at the standing operating pose (one K_aug) with TVLQR's inverse-dynamics
  feed-forward u_ff(t) (:func:`design_fixed`);
* **TVLQR+I**: the time-varying LQI, the Riccati differential equation of the augmented system along the
  reference (:func:`sts_jax.controllers.tvlqr.riccati_backward` on 18 states, from the augmented CARE at the last
  sample; :func:`design_tv`), so K_x(t), K_z(t).

Both are :class:`LQIParams` (gains per control sample), so one compiled law runs both. With K_z = 0 the law is
bit for bit TVLQR's (:func:`sts_jax.controllers.tvlqr.tvlqr`) for the same K and u_ff.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from sts_jax.controllers import linearize, tvlqr
from sts_jax.controllers.base import Controller, Observation, PIDState, saturate_and_integrate
from sts_jax.controllers.riccati import lqr_gain, solve_continuous_are

DEFAULT_INTEGRAL_WEIGHT = 4.0
"""Q_z / Q_angle, 1/s^2: an integral loop about 2 rad/s (0.3 Hz) slower than the angle loop it corrects."""


class LQIParams(NamedTuple):
    """u_k = u_ff[k] - K[k] (x_k - x_ref,k) - Kz[k] w_k at control sample k, w = int (q - q_ref) dt.

    Attributes:
        K: State gains at the N control samples, (N, 6, 12): N m/rad (first 6 columns), N m s/rad (last 6).
        Kz: Integral gains on w, (N, 6, 6), N m/(rad s).
        u_ff: Feed-forward torque at the control samples, N m, (N, 6).
    """

    K: Array
    Kz: Array
    u_ff: Array


def _torque(p: LQIParams, state: PIDState, obs: Observation) -> Array:
    k = jnp.clip(obs.step, 0, p.K.shape[0] - 1)
    dx = jnp.concatenate([obs.q - obs.q_ref, obs.qd - obs.qd_ref])
    w = -state.integral  # the integrator keeps z = int (q_ref - q) dt = -w
    return p.u_ff[k] - p.K[k] @ dx - p.Kz[k] @ w


@functools.cache
def lqi() -> Controller[LQIParams, PIDState]:
    """The LQI law u = u_ff[k] - K[k] x~ - Kz[k] w (see the module docstring), saturated, with the shared
    conditional-integration anti-windup on the integrator."""

    def init(params: LQIParams) -> PIDState:
        return PIDState(jnp.zeros(params.u_ff.shape[-1], params.u_ff.dtype))

    def torque(params: LQIParams, state: PIDState, obs: Observation) -> tuple[Array, PIDState]:
        return saturate_and_integrate(_torque(params, state, obs), state, obs)

    return Controller(init, torque)


def augment(A: Array, B: Array, Q: Array, integral_weight: ArrayLike) -> tuple[Array, Array, Array]:
    """The augmented system and weight of the LQI (batched over leading axes of A (..., 12, 12), B (..., 12, 6)).

    State [x~ (12), w (6)], w' = C x~: (A_aug (..., 18, 18), B_aug (..., 18, 6), Q_aug (18, 18)),
    Q_aug = diag(Q, integral_weight Q_angle)."""
    n, m = A.shape[-1], B.shape[-1]
    C = jnp.eye(m, n, dtype=A.dtype)
    batch = A.shape[:-2]
    top = jnp.concatenate([A, jnp.zeros(batch + (n, m), A.dtype)], axis=-1)
    bottom = jnp.concatenate([jnp.broadcast_to(C, batch + (m, n)), jnp.zeros(batch + (m, m), A.dtype)], axis=-1)
    A_aug = jnp.concatenate([top, bottom], axis=-2)
    B_aug = jnp.concatenate([B, jnp.zeros(batch + (m, m), B.dtype)], axis=-2)
    Qz = jnp.asarray(integral_weight) * Q[:m, :m]
    Q_aug = jnp.zeros((n + m, n + m), Q.dtype).at[:n, :n].set(Q).at[n:, n:].set(Qz)
    return A_aug, B_aug, Q_aug


def _split(K_aug: Array, n: int) -> tuple[Array, Array]:
    """(K, Kz): the augmented gain's columns on x~ (first n) and on w (the rest)."""
    return K_aug[..., :n], K_aug[..., n:]


def _checked(K: Array, what: str) -> None:
    if not np.all(np.isfinite(np.asarray(K))):
        raise ValueError(f"{what} design failed: the gains are not finite (no stabilising Riccati solution)")


def design_fixed(
    lin: linearize.Linearization,
    q11: ArrayLike,
    q22: ArrayLike,
    r: ArrayLike,
    u_ff: ArrayLike,
    integral_weight: float = DEFAULT_INTEGRAL_WEIGHT,
) -> LQIParams:
    """LQR+u_ff+I: the LQI at the linearisation's pose (A, B of ``lin``; Q = diag(q11, q22), R = diag(r), each
    (6,)) with the feed-forward ``u_ff`` (N m, (N, 6), e.g. TVLQR's inverse dynamics), held over N samples."""
    Q, R = linearize.lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    A_aug, B_aug, Q_aug = augment(lin.A, lin.B, Q, integral_weight)
    K_aug, _ = lqr_gain(A_aug, B_aug, Q_aug, R)
    _checked(K_aug, "LQI")
    K, Kz = _split(K_aug, lin.A.shape[-1])
    u = jnp.asarray(u_ff)
    n = u.shape[0]
    return LQIParams(jnp.broadcast_to(K, (n,) + K.shape), jnp.broadcast_to(Kz, (n,) + Kz.shape), u)


def design_tv(
    design: tvlqr.TVLQRDesign,
    q11: ArrayLike,
    q22: ArrayLike,
    r: ArrayLike,
    integral_weight: float = DEFAULT_INTEGRAL_WEIGHT,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 100_000,
) -> LQIParams:
    """TVLQR+I: the time-varying LQI along a TVLQR design's linearisation (its A(t), B(t) and u_ff(t)), the
    augmented Riccati differential equation solved backwards from the augmented CARE at the last sample."""
    Q, R = linearize.lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    A_aug, B_aug, Q_aug = augment(design.A, design.B, Q, integral_weight)
    P_T = solve_continuous_are(A_aug[-1], B_aug[-1], Q_aug, R)
    P, _ = tvlqr.riccati_backward(design.t, A_aug, B_aug, Q_aug, R, P_T, rtol=rtol, atol=atol, max_steps=max_steps)
    K_aug = tvlqr.gains(B_aug, R, P)
    _checked(K_aug, "TVLQR+I")
    K, Kz = _split(K_aug, design.A.shape[-1])
    return LQIParams(K, Kz, design.params.u_ff)


def from_tvlqr(params: tvlqr.TVLQRParams) -> LQIParams:
    """A TVLQR as an LQI with no integral action (Kz = 0): the same torques bit for bit."""
    K = params.K
    return LQIParams(K, jnp.zeros(K.shape[:-1] + (K.shape[-2],), K.dtype), params.u_ff)
