"""Tests for the discrete-time LQR: the DARE solver (sts_jax.controllers.riccati) against scipy and finite
differences, and sts_jax.controllers.discrete (zero-order hold, DARE design, backward Riccati recursion)."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig

from sts_jax.controllers import discrete as D
from sts_jax.controllers import linearize as L
from sts_jax.controllers.riccati import dlqr_gain, is_schur, solve_discrete_are


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


def random_system(n, m, seed):
    """A random system with open-loop eigenvalues outside the unit circle (generic B: controllable)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) * 1.3 / np.sqrt(n)
    B = rng.normal(size=(n, m))
    X = rng.normal(size=(n, n))
    Y = rng.normal(size=(m, m))
    Q = X @ X.T / n + 1e-2 * np.eye(n)
    R = Y @ Y.T / m + 0.1 * np.eye(m)
    assert np.abs(np.linalg.eigvals(A)).max() > 1.05  # really unstable
    return A, B, Q, R


def chain(nj, seed=0):
    """Continuous linearised chain about an upright (unstable) equilibrium, x = [q, q']."""
    rng = np.random.default_rng(seed)
    X, Y, Z = (rng.normal(size=(nj, nj)) for _ in range(3))
    Mi = np.linalg.inv(X @ X.T + nj * np.eye(nj))
    G, Dm = Y @ Y.T + np.eye(nj), 0.1 * (Z @ Z.T) + 0.5 * np.eye(nj)
    A = np.block([[np.zeros((nj, nj)), np.eye(nj)], [Mi @ G, -Mi @ Dm]])
    B = np.vstack([np.zeros((nj, nj)), Mi])
    return A, B


def dare_residual(A, B, Q, R, P):
    PB = P @ B
    res = A.T @ P @ A - A.T @ PB @ np.linalg.solve(R + B.T @ PB, PB.T @ A) + Q - P
    return np.linalg.norm(res) / (np.linalg.norm(A.T @ P @ A) + np.linalg.norm(Q) + np.linalg.norm(P))


# ---------------------------------------------------------------- DARE


@pytest.mark.parametrize("n, m", [(4, 2), (12, 6)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dare_matches_scipy(n, m, seed):
    A, B, Q, R = random_system(n, m, seed)
    K, P = dlqr_gain(A, B, Q, R)
    P_ref = sla.solve_discrete_are(A, B, Q, R)
    K_ref = np.linalg.solve(R + B.T @ P_ref @ B, B.T @ P_ref @ A)
    assert np.abs(np.asarray(P) - P_ref).max() < 1e-10 * np.abs(P_ref).max()
    assert rel(K, K_ref) < 1e-10
    assert np.array_equal(np.asarray(P), np.asarray(P).T)
    assert dare_residual(A, B, Q, R, np.asarray(P)) < 1e-13
    assert bool(is_schur(A - B @ K))


def test_is_schur_and_batching():
    assert bool(is_schur(0.5 * np.eye(3)))
    np.testing.assert_array_equal(
        is_schur(jnp.stack([0.9 * jnp.eye(2), jnp.diag(jnp.array([0.5, 1.0]))])), [True, False]
    )
    systems = [random_system(4, 2, s) for s in range(3)]
    As, Bs, Qs, Rs = (np.stack([s[i] for s in systems]) for i in range(4))
    Pb = solve_discrete_are(As, Bs, Qs, Rs)
    Pv = jax.vmap(solve_discrete_are)(As, Bs, Qs, Rs)
    for i in range(3):
        P_ref = sla.solve_discrete_are(As[i], Bs[i], Qs[i], Rs[i])
        assert rel(Pb[i], P_ref) < 1e-10 and rel(Pv[i], P_ref) < 1e-10


def central_fd(f, x, rel_step=1e-5):
    g = np.zeros_like(x)
    for i in range(x.size):
        h = rel_step * max(abs(x[i]), 1.0)
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (float(f(x + e)) - float(f(x - e))) / (2 * h)
    return g


@pytest.mark.parametrize("mode", ["grad", "jacfwd"])
def test_dare_derivatives_match_central_differences(mode):
    A, B, _, _ = random_system(4, 2, 0)
    rng = np.random.default_rng(5)
    W = rng.normal(size=(2, 4))
    dA = rng.normal(size=A.shape)

    @jax.jit
    def cost(qd, rd, t):
        K, _ = dlqr_gain(A + t * dA, B, jnp.diag(qd), jnp.diag(rd))
        return jnp.sum(K * W)

    qd0, rd0, t0 = np.logspace(-1, 1, 4), np.array([0.3, 2.0]), 0.0
    d = jax.grad if mode == "grad" else jax.jacfwd
    gq, gr, gt = jax.jit(d(cost, argnums=(0, 1, 2)))(qd0, rd0, t0)
    fd_q = central_fd(lambda q: cost(q, rd0, t0), qd0)
    fd_r = central_fd(lambda r: cost(qd0, r, t0), rd0)
    fd_t = central_fd(lambda t: cost(qd0, rd0, t[0]), np.array([t0]))[0]
    assert np.abs(fd_q).max() > 1e-3 and np.abs(fd_r).max() > 1e-3 and abs(fd_t) > 1e-3  # non-trivial
    assert rel(gq, fd_q) < 1e-6
    assert rel(gr, fd_r) < 1e-6
    assert abs(float(gt) - fd_t) < 1e-6 * abs(fd_t)


def test_dare_gradient_wrt_a_and_b_is_the_jvp():
    A, B, Q, R = random_system(12, 6, 1)
    rng = np.random.default_rng(3)
    dA, dB, W = rng.normal(size=A.shape), rng.normal(size=B.shape), rng.normal(size=A.shape)

    def f(a, b):
        return jnp.sum(solve_discrete_are(a, b, Q, R) * W)

    gA, gB = jax.grad(f, argnums=(0, 1))(A, B)
    _, jvp = jax.jvp(f, (A, B), (dA, dB))
    h = 1e-6
    fd = (float(f(A + h * dA, B + h * dB)) - float(f(A - h * dA, B - h * dB))) / (2 * h)
    assert abs(float(jvp) - fd) < 1e-6 * abs(fd)
    assert abs(float(jnp.sum(gA * dA) + jnp.sum(gB * dB)) - fd) < 1e-6 * abs(fd)


# ---------------------------------------------------------------- zero-order hold and design


@pytest.mark.parametrize("singular", [False, True])
def test_zoh_matches_scipy(singular):
    rng = np.random.default_rng(11)
    if singular:  # double integrators: A singular, B_d from the integral of e^(A s)
        A, B = chain(3)
        A[3:, :] = 0.0
    else:
        A, B = rng.normal(size=(5, 5)), rng.normal(size=(5, 3))
    dt = 0.01
    A_d, B_d = D.zoh(A, B, dt)
    A_ref, B_ref, *_ = sig.cont2discrete((A, B, np.eye(A.shape[0]), np.zeros_like(B)), dt, method="zoh")
    np.testing.assert_allclose(A_d, A_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(B_d, B_ref, rtol=1e-12, atol=1e-16)


def test_discrete_gain_converges_to_the_continuous_gain_linearly_in_dt():
    A, B = chain(2)
    lin = L.Linearization(jnp.asarray(A), jnp.asarray(B), jnp.zeros(2), jnp.array([1.0, -2.0]))
    q11, q22, r = np.array([100.0, 50.0]), np.array([2.0, 1.0]), np.array([0.1, 0.2])
    K_c = L.design_lqr(lin, q11, q22, r).K
    errs = []
    for dt in (1e-2, 1e-3, 1e-4):
        d = D.design_dlqr(lin, q11, q22, r, dt)
        np.testing.assert_array_equal(d.u_op, lin.u_op)
        errs.append(rel(d.K, K_c))
    assert 0.05 < errs[1] / errs[0] < 0.2 and 0.05 < errs[2] / errs[1] < 0.2  # O(dt)
    assert errs[2] < 2e-3


def test_design_dlqr_refuses_bad_input():
    A, B = chain(2)
    lin = L.Linearization(jnp.asarray(A), jnp.asarray(B), jnp.zeros(2), jnp.zeros(2))
    w = (np.ones(2), np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match="weight R"):
        D.design_dlqr(lin, w[0], w[1], np.array([1.0, 0.0]), 1e-3)
    with pytest.raises(ValueError, match="dt"):
        D.design_dlqr(lin, *w, 0.0)
    with pytest.raises(ValueError, match="no stabilising solution"):
        D.design_dlqr(lin._replace(B=jnp.zeros_like(lin.B)), *w, 1e-3)  # unstable and uncontrollable


# ---------------------------------------------------------------- time-varying recursion


def test_recursion_tends_to_the_stationary_gain():
    A, B = chain(2)
    dt = 1e-2
    A_d, B_d = D.zoh(A, B, dt)
    Q, R = np.diag([100.0, 50.0, 2.0, 1.0]) * dt, np.diag([0.1, 0.2]) * dt
    K_inf, P_inf = dlqr_gain(A_d, B_d, Q, R)
    N = 600
    A_seq, B_seq = jnp.broadcast_to(A_d, (N, 4, 4)), jnp.broadcast_to(B_d, (N, 4, 2))
    K, P = D.riccati_recursion(A_seq, B_seq, Q, R, np.zeros((4, 4)))
    assert K.shape == (N, 2, 4) and P.shape == (N, 4, 4)
    assert rel(K[0], K_inf) < 1e-10 and rel(P[0], P_inf) < 1e-10
    assert rel(K[-1], K_inf) > 0.1  # the horizon's end is far from stationary
    K, P = D.riccati_recursion(A_seq, B_seq, Q, R, P_inf)  # started at the fixed point, it stays there
    assert max(rel(k, K_inf) for k in K[::50]) < 1e-10


def test_discrete_tvlqr_is_a_swap_in_for_the_continuous_one():
    from sts_jax.controllers import tvlqr

    n_s, dt = 301, 1e-3
    t = np.arange(n_s) * dt
    A0, B0 = chain(1)
    # A pendulum whose stiffness changes along the horizon (time-varying A and B).
    A = np.stack([A0 + np.array([[0.0, 0.0], [3.0 * np.sin(8 * s), 0.0]]) for s in t])
    B = np.stack([B0 * (1.0 + 0.3 * s) for s in t])
    u_ff = np.zeros((n_s, 1))
    w = (np.array([100.0]), np.array([2.0]), np.array([0.1]))
    c, P_c, _ = tvlqr.design_from(t, A, B, u_ff, *w)
    d, P_d, steps = D.design_dtvlqr_from(t, A, B, u_ff, *w)
    assert d.K.shape == c.K.shape and P_d.shape == P_c.shape and int(steps) == n_s
    np.testing.assert_array_equal(d.u_ff, u_ff)
    err = max(rel(kd, kc) for kd, kc in zip(d.K, c.K))
    assert err < 2e-2  # O(dt): the hold the discrete design accounts for
    # End of horizon: the stationary DARE gain of the last sample.
    A_d, B_d = D.zoh(A[-1], B[-1], dt)
    Q, R = L.lqr_weights(*map(jnp.asarray, w))
    assert rel(d.K[-1], dlqr_gain(A_d, B_d, Q * dt, R * dt)[0]) < 1e-10


# ---------------------------------------------------------------- the real plant


def test_plant_discrete_lqr_at_1khz(planar_scenario):
    from sts_jax.controllers import presets

    scn = planar_scenario
    lin = L.linearize(scn.sim, scn.plant_params, scn.q_op)
    w = presets.paper_lqr_weights()
    dt = 1e-3
    K_c = L.design_lqr(lin, *w).K
    d = D.design_dlqr(lin, *w, dt)
    A_d, B_d = D.zoh(lin.A, lin.B, dt)
    assert bool(is_schur(A_d - B_d @ d.K))
    np.testing.assert_array_equal(d.u_op, lin.u_op)
    diff = rel(d.K, K_c)
    print(f"plant: ||K_d - K_c|| / ||K_c|| = {diff:.4%} at dt = {dt:g} s")
    assert diff < 0.03
