"""Differentiable continuous- and discrete-time algebraic Riccati equation (CARE, DARE) solvers in pure JAX.

Solves ``A^T P + P A - P B R^-1 B^T P + Q = 0`` for the stabilising solution ``P`` and
gives the LQR gain ``K = R^-1 B^T P``, so that LQR weights can be tuned by gradient
descent through a closed-loop cost.

Method:
    * Forward: matrix sign function of the Hamiltonian ``H = [[A, -G], [-Q, -A^T]]``
      (``G = B R^-1 B^T``) by the determinant-scaled Newton iteration, ``P`` from its
      stable invariant subspace by a QR least-squares solve, then Newton-Kleinman
      polishing steps (Lyapunov solves) to reach working precision.
    * Derivatives: implicit differentiation (``jax.custom_jvp``). The tangent rule is a
      Lyapunov solve that is linear in the tangents, so JAX can transpose it and both
      forward (``jvp``/``jacfwd``) and reverse (``grad``/``vjp``) modes work.

Lyapunov equations are solved in Kronecker form (an ``n^2 x n^2`` LU), which is cheap
for the intended size (n = 12 -> 144 x 144) but scales as O(n^6); use for n <~ 30.

Preconditions (not checkable on traced values, so they are documented, not validated):
    * ``(A, B)`` stabilisable and ``(Q^1/2, A)`` detectable (no Hamiltonian eigenvalues
      on the imaginary axis), otherwise the result is NaN/garbage.
    * ``Q`` symmetric positive semidefinite, ``R`` symmetric positive definite. Only the
      symmetric parts of ``Q`` and ``R`` are used (and differentiated).

Discrete time (DARE), ``P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q``, for the gain
``K = (R + B^T P B)^-1 B^T P A`` of ``u_k = -K x_k`` (:func:`solve_discrete_are`, :func:`dlqr_gain`,
:func:`is_schur`):
    * Forward: the structured doubling algorithm (SDA; Chu, Fan and Lin, 2005) on the symplectic pencil,
      ``A_0 = A``, ``G_0 = B R^-1 B^T``, ``H_0 = Q`` and, with ``W_k = I + G_k H_k``::

          A_{k+1} = A_k W_k^-1 A_k,  G_{k+1} = G_k + A_k W_k^-1 G_k A_k^T,  H_{k+1} = H_k + A_k^T H_k W_k^-1 A_k

      ``H_k -> P`` quadratically, the error falling like ``rho^(2^(k+1))`` with ``rho`` the spectral radius
      of the closed loop ``A - B K``, so a slow closed loop (``rho = 1 - 1e-4`` at a fast sample rate) still
      takes only ~20 doublings. The SDA needs no stabilising initial gain and no invertible ``A`` (a plant
      with a pure delay or a zero-order-hold of a singular system is fine), and ``W_k`` is nonsingular for
      PSD ``G_k``, ``H_k``. Two Newton (Hewer) corrections, each a Stein solve with the closed loop, then
      take ``P`` to working precision.
    * Derivatives: implicit differentiation (``jax.custom_jvp``); the tangent rule is the discrete Lyapunov
      (Stein) equation ``dP - A_cl^T dP A_cl = C``, uniquely solvable for a Schur ``A_cl``, linear in the
      tangents, so forward and reverse modes both work.
    * Preconditions: as for the CARE, in discrete form: ``(A, B)`` stabilisable and ``(Q^1/2, A)``
      detectable (no eigenvalue of the symplectic pencil on the unit circle); ``Q`` symmetric PSD, ``R``
      symmetric PD. Violations give NaN or garbage (check :func:`is_schur` on ``A - B K``). Note the
      detectability: with ``Q = 0`` and an unstable ``A`` the SDA returns ``P = 0``, not the stabilising
      solution.
    * Stein equations are solved in Kronecker form (``n^2 x n^2`` LU), like the Lyapunov ones.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax
from jax.scipy.linalg import lu_factor, lu_solve, solve_triangular

__all__ = ["dlqr_gain", "is_hurwitz", "is_schur", "lqr_gain", "solve_continuous_are", "solve_discrete_are"]

# Newton sign iteration converges quadratically after a scaling-driven initial phase;
# 100 is a generous cap that is only reached when the preconditions are violated.
_MAX_SIGN_ITERS = 100
# Two Newton-Kleinman corrections take the sign-function result (accuracy limited by
# the conditioning of H) to near machine precision; more buys nothing.
_POLISH_STEPS = 2
# SDA doublings: each squares the closed loop's contraction, so 64 is far beyond any solvable problem
# (rho^(2^64)); the cap is only reached when the preconditions are violated.
_MAX_DOUBLINGS = 64


def _sym(M: jax.Array) -> jax.Array:
    return 0.5 * (M + M.T)


def _lyap_factor(Acl: jax.Array):
    """LU factors of the Kronecker operator of ``X -> Acl^T X + X Acl``.

    With row-major vec, vec(M X N) = (M kron N^T) vec(X); both terms give the same
    Kronecker sum, so the layout convention cannot be gotten wrong.
    """
    n = Acl.shape[0]
    eye = jnp.eye(n, dtype=Acl.dtype)
    L = jnp.kron(Acl.T, eye) + jnp.kron(eye, Acl.T)
    return lu_factor(L)


def _lyap_solve(lu_piv, C: jax.Array) -> jax.Array:
    """Solve ``Acl^T X + X Acl = -C`` given the factors from :func:`_lyap_factor`.

    ``lu_solve`` is linear in its right-hand side and built from transposable
    primitives, which is what lets reverse mode go through the custom JVP rule.
    """
    n = C.shape[0]
    return lu_solve(lu_piv, -C.reshape(n * n)).reshape(n, n)


def _matrix_sign(H: jax.Array) -> jax.Array:
    """Matrix sign function by the determinant-scaled Newton iteration."""
    m = H.shape[0]
    eps = jnp.finfo(H.dtype).eps
    # Quadratic convergence: once the step is ~sqrt(eps), the next iterate is accurate
    # to ~eps, so we stop there and take one extra step after the loop.
    tol = 10.0 * jnp.sqrt(eps)
    eye = jnp.eye(m, dtype=H.dtype)

    def step(Z, delta):
        lu, piv = lu_factor(Z)
        Zinv = lu_solve((lu, piv), eye)
        logabsdet = jnp.sum(jnp.log(jnp.abs(jnp.diagonal(lu))))
        # Determinant scaling speeds up the slow initial phase when eigenvalues of H
        # span orders of magnitude (ill-conditioned Q, R); near convergence it only
        # perturbs the quadratic phase, so switch it off there.
        c = jnp.where(delta > 1e-2, jnp.exp(-logabsdet / m), 1.0)
        Znew = 0.5 * (c * Z + Zinv / c)
        change = jnp.sum(jnp.abs(Znew - Z), axis=0).max() / jnp.sum(jnp.abs(Znew), axis=0).max()
        return Znew, change

    def cond(state):
        k, _, delta = state
        return (k < _MAX_SIGN_ITERS) & (delta > tol)

    def body(state):
        k, Z, delta = state
        Z, delta = step(Z, delta)
        return k + 1, Z, delta

    init = (jnp.asarray(0), H, jnp.asarray(jnp.inf, dtype=H.dtype))
    _, Z, delta = lax.while_loop(cond, body, init)
    Z, _ = step(Z, delta)
    return Z


def _care_forward(A, B, Q, R):
    n = A.shape[0]
    G = _sym(B @ jnp.linalg.solve(R, B.T))
    H = jnp.block([[A, -G], [-Q, -A.T]])
    W = _matrix_sign(H)
    # The stable subspace range([I; P]) is the null space of sign(H) + I, so
    # [W12; W22 + I] P = -[W11 + I; W21]. QR (not normal equations) keeps the
    # least-squares solve at the conditioning of the subspace, not its square.
    eye = jnp.eye(n, dtype=A.dtype)
    M = jnp.concatenate([W[:n, n:], W[n:, n:] + eye], axis=0)
    rhs = -jnp.concatenate([W[:n, :n] + eye, W[n:, :n]], axis=0)
    Qm, Rm = jnp.linalg.qr(M)
    P = _sym(solve_triangular(Rm, Qm.T @ rhs, lower=False))

    # Newton-Kleinman in correction form: solving for the update (driven by the
    # residual) rather than for P itself avoids cancellation and recovers the digits
    # lost by the sign iteration.
    for _ in range(_POLISH_STEPS):
        GP = G @ P
        res = _sym(A.T @ P + P @ A - P @ GP + Q)
        P = _sym(P + _lyap_solve(_lyap_factor(A - GP), res))
    return P


@jax.custom_jvp
def _care(A, B, Q, R):
    return _care_forward(A, B, _sym(Q), _sym(R))


@_care.defjvp
def _care_jvp(primals, tangents):
    A, B, Q, R = primals
    dA, dB, dQ, dR = tangents
    P = _care(A, B, Q, R)
    Rs = _sym(R)
    K = jnp.linalg.solve(Rs, B.T @ P)
    Acl = A - B @ K
    # Differentiating the CARE gives a Lyapunov equation in dP with the (Hurwitz)
    # closed-loop matrix, so it is uniquely solvable for a stabilising P.
    PdBK = P @ dB @ K
    C = dA.T @ P + P @ dA - PdBK - PdBK.T + _sym(dQ) + K.T @ _sym(dR) @ K
    dP = _sym(_lyap_solve(_lyap_factor(Acl), _sym(C)))
    return P, dP


def _promote(*xs):
    dtype = jnp.result_type(*xs, float)
    return [jnp.asarray(x, dtype=dtype) for x in xs]


@jax.jit
def solve_continuous_are(A: jax.Array, B: jax.Array, Q: jax.Array, R: jax.Array) -> jax.Array:
    """Stabilising solution of ``A^T P + P A - P B R^-1 B^T P + Q = 0``.

    Leading batch dimensions broadcast (``jnp.vectorize``); the function also composes
    with ``jax.jit``, ``jax.vmap``, ``jax.grad`` and ``jax.jacfwd`` in all arguments.

    Args:
        A: State matrix, shape ``(..., n, n)``.
        B: Input matrix, shape ``(..., n, m)``.
        Q: State weight, shape ``(..., n, n)``, symmetric PSD (symmetric part is used).
        R: Input weight, shape ``(..., m, m)``, symmetric PD (symmetric part is used).

    Returns:
        Symmetric PSD ``P`` of shape ``(..., n, n)``. NaN or meaningless when the
        preconditions in the module docstring are violated (check with
        :func:`is_hurwitz` on ``A - B K``).
    """
    A, B, Q, R = _promote(A, B, Q, R)
    return jnp.vectorize(_care, signature="(n,n),(n,m),(n,n),(m,m)->(n,n)")(A, B, Q, R)


@jax.jit
def lqr_gain(A: jax.Array, B: jax.Array, Q: jax.Array, R: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Continuous-time LQR gain for ``u = -K x``.

    Args:
        A: State matrix, shape ``(..., n, n)``.
        B: Input matrix, shape ``(..., n, m)``.
        Q: State weight, shape ``(..., n, n)``.
        R: Input weight, shape ``(..., m, m)``.

    Returns:
        ``(K, P)`` with ``K = R^-1 B^T P`` of shape ``(..., m, n)`` and ``P`` from
        :func:`solve_continuous_are`.
    """
    A, B, Q, R = _promote(A, B, Q, R)
    P = solve_continuous_are(A, B, Q, R)
    Rs = 0.5 * (R + jnp.swapaxes(R, -1, -2))
    K = jnp.linalg.solve(Rs, jnp.swapaxes(B, -1, -2) @ P)
    return K, P


@jax.jit
def is_hurwitz(M: jax.Array) -> jax.Array:
    """Whether every eigenvalue of ``M`` has negative real part.

    Args:
        M: Square matrix or batch, shape ``(..., n, n)``.

    Returns:
        Boolean array of shape ``(...)``. Uses ``jnp.linalg.eigvals`` (non-symmetric
        eigensolver; supported on CPU, may be unavailable on some accelerators).
    """
    return jnp.max(jnp.real(jnp.linalg.eigvals(M)), axis=-1) < 0


# ---------------------------------------------------------------- discrete time (DARE)


def _stein_factor(Acl: jax.Array):
    """LU factors of the Kronecker operator of ``X -> X - Acl^T X Acl``.

    Row-major vec(M X N) = (M kron N^T) vec(X), so ``Acl^T X Acl`` is ``kron(Acl^T, Acl^T)``; column-major
    vec gives the same matrix, so the layout convention cannot be gotten wrong.
    """
    n = Acl.shape[0]
    return lu_factor(jnp.eye(n * n, dtype=Acl.dtype) - jnp.kron(Acl.T, Acl.T))


def _stein_solve(lu_piv, C: jax.Array) -> jax.Array:
    """Solve ``X - Acl^T X Acl = C`` given the factors from :func:`_stein_factor` (linear in ``C``)."""
    n = C.shape[0]
    return lu_solve(lu_piv, C.reshape(n * n)).reshape(n, n)


def dlqr_terms(A: jax.Array, B: jax.Array, R: jax.Array, P: jax.Array) -> tuple[jax.Array, jax.Array]:
    """One discrete Riccati step's gain ``K = (R + B^T P B)^-1 B^T P A`` and ``A_cl = A - B K``, for
    symmetric ``R`` and cost-to-go ``P`` (also the time-varying recursion's, :func:`sts_jax.controllers.lqg.
    lqr_gains`)."""
    PB = P @ B
    K = jnp.linalg.solve(_sym(R + B.T @ PB), PB.T @ A)
    return K, A - B @ K


def _sda(A, G, H):
    """Structured doubling for ``X = Q + A^T X (I + G X)^-1 A`` (``G = B R^-1 B^T``, ``H_0 = Q``)."""
    n = A.shape[0]
    eps = jnp.finfo(A.dtype).eps
    # The change of H_k is ~||A_k||^2 and ||A_{k+1}|| ~ ||A_k||^2: once the change is ~sqrt(eps), one more
    # doubling brings it to ~eps (as in the sign iteration: stop there, take one extra step).
    tol = 10.0 * jnp.sqrt(eps)
    eye = jnp.eye(n, dtype=A.dtype)

    def step(Ak, Gk, Hk):
        lu_piv = lu_factor(eye + Gk @ Hk)
        WA = lu_solve(lu_piv, Ak)  # W^-1 A_k
        WG = lu_solve(lu_piv, Gk)  # W^-1 G_k (symmetric in exact arithmetic)
        Hn = _sym(Hk + Ak.T @ (Hk @ WA))
        change = jnp.sum(jnp.abs(Hn - Hk), axis=0).max() / jnp.sum(jnp.abs(Hn), axis=0).max()
        return Ak @ WA, _sym(Gk + Ak @ WG @ Ak.T), Hn, change

    def cond(state):
        k, _, _, _, delta = state
        return (k < _MAX_DOUBLINGS) & (delta > tol)

    def body(state):
        k, Ak, Gk, Hk, _ = state
        Ak, Gk, Hk, delta = step(Ak, Gk, Hk)
        return k + 1, Ak, Gk, Hk, delta

    init = (jnp.asarray(0), A, G, H, jnp.asarray(jnp.inf, dtype=A.dtype))
    _, Ak, Gk, Hk, _ = lax.while_loop(cond, body, init)
    return step(Ak, Gk, Hk)[2]


def _dare_forward(A, B, Q, R):
    G = _sym(B @ jnp.linalg.solve(R, B.T))
    P = _sda(A, G, Q)
    # Newton (Hewer) in correction form: with K optimal for P, the DARE residual is
    # Res = Q + K^T R K + A_cl^T P A_cl - P, and the Newton update solves dP - A_cl^T dP A_cl = Res.
    for _ in range(_POLISH_STEPS):
        K, Acl = dlqr_terms(A, B, R, P)
        res = _sym(Q + K.T @ R @ K + Acl.T @ P @ Acl - P)
        P = _sym(P + _stein_solve(_stein_factor(Acl), res))
    return P


@jax.custom_jvp
def _dare(A, B, Q, R):
    return _dare_forward(A, B, _sym(Q), _sym(R))


@_dare.defjvp
def _dare_jvp(primals, tangents):
    A, B, Q, R = primals
    dA, dB, dQ, dR = tangents
    P = _dare(A, B, Q, R)
    K, Acl = dlqr_terms(A, B, _sym(R), P)
    # P = A_cl^T P A_cl + Q + K^T R K is stationary in K at the optimal K, so K's tangent drops out and
    # dP - A_cl^T dP A_cl = E + E^T + dQ + K^T dR K with E = A_cl^T P (dA - dB K).
    E = Acl.T @ P @ (dA - dB @ K)
    C = E + E.T + _sym(dQ) + K.T @ _sym(dR) @ K
    dP = _sym(_stein_solve(_stein_factor(Acl), _sym(C)))
    return P, dP


@jax.jit
def solve_discrete_are(A: jax.Array, B: jax.Array, Q: jax.Array, R: jax.Array) -> jax.Array:
    """Stabilising solution of ``P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q``.

    Forward pass by structured doubling and Newton (Hewer) polishing, derivatives by implicit
    differentiation (module docstring). Leading batch dimensions broadcast (``jnp.vectorize``); composes
    with ``jax.jit``, ``jax.vmap``, ``jax.grad`` and ``jax.jacfwd`` in all arguments.

    Args:
        A: State-transition matrix of ``x_{k+1} = A x_k + B u_k``, shape ``(..., n, n)``.
        B: Input matrix, shape ``(..., n, m)``.
        Q: State weight per sample, shape ``(..., n, n)``, symmetric PSD (symmetric part is used).
        R: Input weight per sample, shape ``(..., m, m)``, symmetric PD (symmetric part is used).

    Returns:
        Symmetric PSD ``P`` of shape ``(..., n, n)`` (units of the cost per unit state squared). NaN or
        meaningless when the preconditions in the module docstring are violated (check with
        :func:`is_schur` on ``A - B K``).
    """
    A, B, Q, R = _promote(A, B, Q, R)
    return jnp.vectorize(_dare, signature="(n,n),(n,m),(n,n),(m,m)->(n,n)")(A, B, Q, R)


@jax.jit
def dlqr_gain(A: jax.Array, B: jax.Array, Q: jax.Array, R: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Discrete-time LQR gain for ``u_k = -K x_k`` minimising ``sum_k x_k^T Q x_k + u_k^T R u_k``.

    Args:
        A: State-transition matrix, shape ``(..., n, n)``.
        B: Input matrix, shape ``(..., n, m)``.
        Q: State weight per sample, shape ``(..., n, n)``.
        R: Input weight per sample, shape ``(..., m, m)``.

    Returns:
        ``(K, P)`` with ``K = (R + B^T P B)^-1 B^T P A`` of shape ``(..., m, n)`` and ``P`` from
        :func:`solve_discrete_are`.
    """
    A, B, Q, R = _promote(A, B, Q, R)
    P = solve_discrete_are(A, B, Q, R)
    Bt = jnp.swapaxes(B, -1, -2)
    S = R + Bt @ P @ B
    S = 0.5 * (S + jnp.swapaxes(S, -1, -2))
    K = jnp.linalg.solve(S, Bt @ P @ A)
    return K, P


@jax.jit
def is_schur(M: jax.Array) -> jax.Array:
    """Whether every eigenvalue of ``M`` lies strictly inside the unit circle (spectral radius < 1).

    Args:
        M: Square matrix or batch, shape ``(..., n, n)``.

    Returns:
        Boolean array of shape ``(...)``. Uses ``jnp.linalg.eigvals`` (as :func:`is_hurwitz`).
    """
    return jnp.max(jnp.abs(jnp.linalg.eigvals(M)), axis=-1) < 1
