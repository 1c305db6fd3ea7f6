"""Discrete-time LQR at the control rate: zero-order-hold discretisation, DARE design and a discrete TVLQR.

The loop computes a torque at every control sample t_k = k dt and holds it over the control period (the
physics substeps see a constant input): a zero-order hold. The continuous LQR
(:func:`sts_jax.controllers.linearize.design_lqr`) ignores the hold; the discrete LQR designs for it:

1. Discretisation (:func:`zoh`): for x' = A x + B u with u constant over [t_k, t_k + dt),
   x_{k+1} = A_d x_k + B_d u_k with ``expm([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]]``, exact.
2. Weights: the continuous cost integral of (x'Q x + u'R u) dt sampled by the rectangle rule,
   sum_k (x_k' (Q dt) x_k + u_k' (R dt) u_k), so Q_d = Q dt and R_d = R dt with the same per-joint weights
   (Q11 on angles, Q22 on velocities, R on torques) as :func:`~sts_jax.controllers.linearize.design_lqr`.
   With this scaling P_d -> P_c and K_d -> K_c as dt -> 0, the error O(dt) (the exact sampled-data cost,
   Van Loan's integrals with a cross term, differs from the rectangle rule by O(dt) as well).
3. Gain: K = (R_d + B_d' P B_d)^-1 B_d' P A_d from the DARE
   (:func:`sts_jax.controllers.riccati.solve_discrete_are`), differentiable in Q, R, dt and the plant.
   The law is the one of :class:`~sts_jax.controllers.pid_lqr.LQRParams`, u_k = u_op - K (x_k - x_ref,k),
   so a discrete design plugs into the same controllers (LQR, Hybrid, TVLQR via
   :func:`sts_jax.controllers.tvlqr.constant`).

On the default plant with the paper's weights, ||K_d - K_c|| / ||K_c|| is about 1 % at 1 kHz (7.8 % at
100 Hz, 0.1 % at 10 kHz: linear in dt), and A_d - B_d K_d is Schur (``tests/test_discrete.py`` checks it).

Time-varying (:func:`riccati_recursion`, :func:`design_dtvlqr_from`): the backward Riccati recursion along
(A_k, B_k), the discrete counterpart of the Riccati ODE of :mod:`sts_jax.controllers.tvlqr`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array, lax
from jax.scipy.linalg import expm
from jax.typing import ArrayLike

from sts_jax.controllers import linearize
from sts_jax.controllers.linearize import Linearization
from sts_jax.controllers.pid_lqr import LQRParams
from sts_jax.controllers.riccati import dlqr_gain, solve_discrete_are
from sts_jax.controllers.tvlqr import TVLQRParams

__all__ = ["DISCRETE_FINAL_COSTS", "design_dlqr", "design_dtvlqr_from", "riccati_recursion", "zoh"]

DISCRETE_FINAL_COSTS: tuple[str, ...] = ("dare",)
"""Terminal conditions P_N the discrete TVLQR knows: ``"dare"``, the stabilising DARE solution at the last
sample (the discrete counterpart of :data:`sts_jax.controllers.tvlqr.FINAL_COSTS`' ``"care"``)."""


def _sym(M: Array) -> Array:
    return 0.5 * (M + jnp.swapaxes(M, -1, -2))


def _check_dt(dt: ArrayLike) -> None:
    if not isinstance(dt, jax.core.Tracer):
        a = np.asarray(dt, dtype=float)
        if a.shape != () or not np.isfinite(a) or a <= 0:
            raise ValueError(f"sample time dt must be a finite scalar > 0 (s), got {a.tolist()}")


@jax.jit
def zoh(A: ArrayLike, B: ArrayLike, dt: ArrayLike) -> tuple[Array, Array]:
    """Exact zero-order-hold discretisation of x' = A x + B u at sample time ``dt``.

    ``expm([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]]``, i.e. A_d = e^(A dt) and
    B_d = int_0^dt e^(A s) ds B (valid for singular A). Differentiable in A, B and dt.

    Args:
        A: Continuous state matrix, 1/s (and 1/s^2 blocks for x = [q, q']), shape ``(..., n, n)``.
        B: Continuous input matrix, shape ``(..., n, m)``.
        dt: Sample (hold) time, s, scalar.

    Returns:
        ``(A_d, B_d)``: dimensionless ``(..., n, n)`` and ``B`` times seconds ``(..., n, m)``. Leading batch
        dimensions broadcast.
    """
    dtype = jnp.result_type(A, B, dt, float)
    A, B, dt = jnp.asarray(A, dtype), jnp.asarray(B, dtype), jnp.asarray(dt, dtype)

    def one(A: Array, B: Array) -> tuple[Array, Array]:
        n, m = B.shape
        M = jnp.zeros((n + m, n + m), dtype).at[:n, :n].set(A * dt).at[:n, n:].set(B * dt)
        E = expm(M)
        return E[:n, :n], E[:n, n:]

    return jnp.vectorize(one, signature="(n,n),(n,m)->(n,n),(n,m)")(A, B)


def design_dlqr(lin: Linearization, q11: ArrayLike, q22: ArrayLike, r: ArrayLike, dt: ArrayLike) -> LQRParams:
    """Discrete LQR tracking gains at control period ``dt`` for the linearisation, with u_op as feed-forward.

    Zero-order-hold discretisation of (lin.A, lin.B) at ``dt`` (:func:`zoh`), weights Q = diag(q11, q22) dt
    and R = diag(r) dt (the continuous cost sampled at dt; same per-joint weights as
    :func:`~sts_jax.controllers.linearize.design_lqr`), K = (R_d + B_d' P B_d)^-1 B_d' P A_d from the DARE.
    Traceable and differentiable in the weights, ``dt`` and the linearisation.

    Args:
        lin: Continuous linearisation (A (12, 12), B (12, 6), u_op N m).
        q11: Weights on the angles, (6,), >= 0. q22: on the velocities, (6,), >= 0.
        r: Weights on the torques, (6,), > 0.
        dt: Control period, s (e.g. 1e-3 for the 1 kHz loop).

    Returns:
        :class:`~sts_jax.controllers.pid_lqr.LQRParams` (K (6, 12): N m/rad, N m s/rad; u_op N m) for the law
        u_k = u_op - K (x_k - x_ref,k), held over the control period.

    Raises:
        ValueError: On concrete values only (inside jit a failed design shows as NaN gains): weights not
            finite or not positive, ``dt`` not a positive scalar, or the DARE solve failed.
    """
    linearize._check_weights(q11, q22, r)
    _check_dt(dt)
    Q, R = linearize.lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    A_d, B_d = zoh(lin.A, lin.B, dt)
    K, _ = dlqr_gain(A_d, B_d, Q * dt, R * dt)
    if not isinstance(K, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(K))):
        bad = (
            "the linearisation is not finite (non-physical plant parameters?)"
            if not (np.all(np.isfinite(np.asarray(lin.A))) and np.all(np.isfinite(np.asarray(lin.B))))
            else "the discrete Riccati equation has no stabilising solution for these weights and dt"
        )
        raise ValueError(f"discrete LQR design failed: K is not finite; {bad}")
    return LQRParams(K=K, u_op=lin.u_op)


@jax.jit
def riccati_recursion(A: Array, B: Array, Q: Array, R: Array, P_final: Array) -> tuple[Array, Array]:
    """Backward discrete Riccati recursion along x_{k+1} = A_k x_k + B_k u_k, k = 0 .. N-1.

    From P_N = ``P_final``, for k = N-1 down to 0 (``lax.scan``)::

        K_k = (R + B_k' P_{k+1} B_k)^-1 B_k' P_{k+1} A_k
        P_k = (A_k - B_k K_k)' P_{k+1} (A_k - B_k K_k) + Q + K_k' R K_k     (Joseph form: stays symmetric PSD)

    the finite-horizon optimum of sum_k (x_k' Q x_k + u_k' R u_k) + x_N' P_final x_N under u_k = -K_k x_k.
    With P_final the DARE solution of (A_{N-1}, B_{N-1}), P_{N-1} = P_final and K_{N-1} is the stationary
    gain; on a time-invariant sequence K_k tends to :func:`~sts_jax.controllers.riccati.dlqr_gain` as
    N - k grows.

    Relation to :func:`sts_jax.controllers.tvlqr.riccati_backward`: that one integrates the continuous
    Riccati ODE -dP/dt = A'P + PA - P B R^-1 B'P + Q through the continuous A(t), B(t) (linearly
    interpolated) and returns P at the samples; here (A_k, B_k) are the zero-order-hold discretisations
    (:func:`zoh`) of each control interval and Q, R are the per-sample weights (Q dt, R dt for the
    continuous ones). Then P_k -> P(t_k) and K_k -> R^-1 B(t_k)' P(t_k) as dt -> 0, with O(dt) error, and
    K_k is the exact optimum for the held input the loop applies. The recursion is N fixed small solves (no
    step-size control), differentiable in forward and reverse mode; :func:`design_dtvlqr_from` is the
    swap-in for :func:`sts_jax.controllers.tvlqr.design_from`.

    Args:
        A: Discrete state-transition matrices, (N, n, n).
        B: Discrete input matrices, (N, n, m).
        Q: State weight per sample, (n, n) symmetric PSD (its symmetric part is used).
        R: Input weight per sample, (m, m) symmetric PD (its symmetric part is used).
        P_final: Terminal cost P_N, (n, n) symmetric PSD.

    Returns:
        ``(K, P)``: gains K_k, (N, m, n), and cost-to-go P_k at the samples, (N, n, n), symmetric
        (P_N = ``P_final`` is not repeated).
    """
    A, B = jnp.asarray(A), jnp.asarray(B)
    dtype = jnp.result_type(A, B, Q, R, P_final, float)
    A, B = A.astype(dtype), B.astype(dtype)
    Q, R = _sym(jnp.asarray(Q, dtype)), _sym(jnp.asarray(R, dtype))

    def step(P_next: Array, AB: tuple[Array, Array]) -> tuple[Array, tuple[Array, Array]]:
        A_k, B_k = AB
        PB = P_next @ B_k
        K = jnp.linalg.solve(_sym(R + B_k.T @ PB), PB.T @ A_k)
        Acl = A_k - B_k @ K
        P = _sym(Acl.T @ P_next @ Acl + Q + K.T @ R @ K)
        return P, (K, P)

    gains: tuple[Array, Array] = lax.scan(step, _sym(jnp.asarray(P_final, dtype)), (A, B), reverse=True)[1]
    return gains


def design_dtvlqr_from(
    t: Array, A: Array, B: Array, u_ff: Array, q11: ArrayLike, q22: ArrayLike, r: ArrayLike, *, final: str = "dare"
) -> tuple[TVLQRParams, Array, Array]:
    """Discrete TVLQR gains from a continuous linearisation along the control samples.

    Same inputs and outputs as :func:`sts_jax.controllers.tvlqr.design_from` (so a caller can swap one for
    the other): each control interval [t_k, t_k + dt) is discretised by :func:`zoh` with its left sample's
    (A_k, B_k), weights Q = diag(q11, q22) dt and R = diag(r) dt, terminal cost the DARE solution at the last
    sample, and :func:`riccati_recursion` gives K_k. The law u_k = u_ff[k] - K_k (x_k - x_ref,k) is that of
    :func:`sts_jax.controllers.tvlqr.tvlqr`.

    Args:
        t: Uniform control-sample times, s, (N,) (N >= 2); dt = t[1] - t[0].
        A: Continuous df/dx at the samples, (N, 12, 12).
        B: Continuous df/du at the samples, (N, 12, 6).
        u_ff: Feed-forward torque at the samples, N m, (N, 6).
        q11: Per-joint angle weights, (6,), as for the continuous design (1/rad^2).
        q22: Per-joint velocity weights, (6,) (s^2/rad^2).
        r: Per-joint torque weights, (6,) (1/(N m)^2).
        final: Terminal condition, one of :data:`DISCRETE_FINAL_COSTS`.

    Returns:
        ``(params, P, steps)``: :class:`~sts_jax.controllers.tvlqr.TVLQRParams` (K (N, 6, 12), u_ff), the
        cost-to-go P_k (N, 12, 12) (comparable to the continuous P(t_k)), and the number of recursion steps
        (N; the counterpart of the ODE's accepted steps).

    Raises:
        ValueError: Unknown ``final``, or (concrete values) weights not positive or a non-uniform or
            non-increasing ``t``.
    """
    if final not in DISCRETE_FINAL_COSTS:
        raise ValueError(
            f"unknown discrete TVLQR final cost {final!r}; final costs are {', '.join(DISCRETE_FINAL_COSTS)}"
        )
    linearize._check_weights(q11, q22, r)
    t = jnp.asarray(t)
    if not isinstance(t, jax.core.Tracer):
        tn = np.asarray(t, dtype=float)
        h = np.diff(tn)
        if tn.ndim != 1 or tn.size < 2 or np.any(h <= 0) or not np.allclose(h, h[0], rtol=1e-6, atol=0):
            raise ValueError("t must be a uniform, increasing grid of at least two control samples")
    dt = t[1] - t[0]
    Q, R = linearize.lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    A_d, B_d = zoh(A, B, dt)
    Q_d, R_d = Q * dt, R * dt
    P_N = solve_discrete_are(A_d[-1], B_d[-1], Q_d, R_d)
    K, P = riccati_recursion(A_d, B_d, Q_d, R_d, P_N)
    return TVLQRParams(K, jnp.asarray(u_ff)), P, jnp.asarray(A_d.shape[0])
