"""Tests for sts_jax.controllers.riccati: accuracy vs scipy, stability, derivatives, batching."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sla

from sts_jax.controllers.riccati import is_hurwitz, lqr_gain, solve_continuous_are

NJ = 6
N = 2 * NJ


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


def double_integrator():
    A = np.block([[np.zeros((NJ, NJ)), np.eye(NJ)], [np.zeros((NJ, NJ)), np.zeros((NJ, NJ))]])
    B = np.vstack([np.zeros((NJ, NJ)), np.eye(NJ)])
    return A, B


def pendulum_chain(seed=0):
    """Linearised chain about an upright (unstable) equilibrium: A = [[0, I], [M^-1 G, -M^-1 D]]."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(NJ, NJ))
    M = X @ X.T + NJ * np.eye(NJ)
    Y = rng.normal(size=(NJ, NJ))
    G = Y @ Y.T + np.eye(NJ)
    Z = rng.normal(size=(NJ, NJ))
    D = 0.1 * (Z @ Z.T) + 0.5 * np.eye(NJ)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((NJ, NJ)), np.eye(NJ)], [Mi @ G, -Mi @ D]])
    B = np.vstack([np.zeros((NJ, NJ)), Mi])
    assert np.linalg.eigvals(A).real.max() > 0.1  # the test case must really be unstable
    return A, B


CASES = {
    "double_integrator": (*double_integrator(), np.diag([200.0] * NJ + [5.0] * NJ), 0.1 * np.eye(NJ)),
    "pendulum_chain": (*pendulum_chain(), np.diag(np.r_[np.full(NJ, 100.0), np.full(NJ, 1.0)]), np.eye(NJ)),
    "ill_conditioned": (*pendulum_chain(1), np.diag(np.logspace(-2, 3, N)), np.diag(np.logspace(-2, 0, NJ))),
}


def care_residual(A, B, Q, R, P):
    res = A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T) @ P + Q
    scale = np.linalg.norm(A.T @ P) + np.linalg.norm(P @ A) + np.linalg.norm(Q)
    scale += np.linalg.norm(P @ B @ np.linalg.solve(R, B.T) @ P)
    return np.linalg.norm(res) / scale


@pytest.mark.parametrize("name", list(CASES))
def test_matches_scipy(name):
    A, B, Q, R = CASES[name]
    K, P = lqr_gain(A, B, Q, R)
    P_ref = sla.solve_continuous_are(A, B, Q, R)
    K_ref = np.linalg.solve(R, B.T @ P_ref)
    assert rel(P, P_ref) < 1e-6
    assert rel(K, K_ref) < 1e-6
    assert np.allclose(P, np.asarray(P).T, rtol=0, atol=1e-12 * np.abs(P).max())
    assert care_residual(A, B, Q, R, np.asarray(P)) < 1e-8
    assert bool(is_hurwitz(A - B @ K))


def test_double_integrator_closed_form():
    A, B, Q, R = CASES["double_integrator"]
    q11, q22, r = 200.0, 5.0, 0.1
    K, _ = lqr_gain(A, B, Q, R)
    kp, kd = np.sqrt(q11 / r), np.sqrt(q22 / r + 2 * np.sqrt(q11 / r))
    K_expected = np.hstack([kp * np.eye(NJ), kd * np.eye(NJ)])
    np.testing.assert_allclose(np.diag(np.asarray(K)[:, :NJ]), np.full(NJ, 44.72135955), rtol=1e-9)
    np.testing.assert_allclose(K, K_expected, rtol=1e-9, atol=1e-9)


def test_is_hurwitz():
    A, _ = pendulum_chain()
    assert not bool(is_hurwitz(A))
    assert bool(is_hurwitz(-np.eye(3)))
    batch = jnp.stack([-jnp.eye(2), jnp.diag(jnp.array([-1.0, 1e-3]))])
    np.testing.assert_array_equal(is_hurwitz(batch), [True, False])


def test_float32():
    A, B, Q, R = CASES["pendulum_chain"]
    f32 = [jnp.asarray(x, jnp.float32) for x in (A, B, Q, R)]
    K, P = lqr_gain(*f32)
    assert P.dtype == jnp.float32
    assert rel(P, sla.solve_continuous_are(A, B, Q, R)) < 1e-4
    assert bool(is_hurwitz(np.asarray(A - B @ np.asarray(K, np.float64))))


# ---------------------------------------------------------------- derivatives


def _cost_fns():
    A, B, _, _ = CASES["pendulum_chain"]
    W = np.random.default_rng(42).normal(size=(NJ, N))

    @jax.jit
    def cost(qd, rd):
        K, _ = lqr_gain(A, B, jnp.diag(qd), jnp.diag(rd))
        return jnp.sum(K * W)

    qd0 = np.logspace(-1, 2, N)
    rd0 = np.logspace(-1, 0, NJ)
    return cost, qd0, rd0


def central_fd(f, x, rel_step=1e-5):
    g = np.zeros_like(x)
    for i in range(x.size):
        h = rel_step * max(abs(x[i]), 1.0)
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (float(f(x + e)) - float(f(x - e))) / (2 * h)
    return g


@pytest.mark.parametrize("mode", ["grad", "jacfwd"])
def test_derivative_wrt_q_and_r(mode):
    cost, qd0, rd0 = _cost_fns()
    d = jax.grad if mode == "grad" else jax.jacfwd
    gq, gr = jax.jit(d(cost, argnums=(0, 1)))(qd0, rd0)
    fd_q = central_fd(lambda q: cost(q, rd0), qd0)
    fd_r = central_fd(lambda r: cost(qd0, r), rd0)
    assert np.abs(fd_q).max() > 1e-3 and np.abs(fd_r).max() > 1e-3  # non-trivial gradients
    assert rel(gq, fd_q) < 1e-5
    assert rel(gr, fd_r) < 1e-5


def test_grad_and_jvp_wrt_a_b_match_fd():
    A, B, Q, R = CASES["pendulum_chain"]
    rng = np.random.default_rng(3)
    dA, dB = rng.normal(size=A.shape), rng.normal(size=B.shape)
    W = rng.normal(size=(N, N))

    def f(t):
        return jnp.sum(solve_continuous_are(A + t * dA, B + t * dB, Q, R) * W)

    h = 1e-6
    fd = (float(f(h)) - float(f(-h))) / (2 * h)
    _, jvp = jax.jvp(f, (0.0,), (1.0,))
    gA, gB = jax.grad(lambda a, b: jnp.sum(solve_continuous_are(a, b, Q, R) * W), argnums=(0, 1))(A, B)
    rev = float(jnp.sum(gA * dA) + jnp.sum(gB * dB))
    assert abs(float(jvp) - fd) < 1e-5 * abs(fd)
    assert abs(rev - fd) < 1e-5 * abs(fd)


# ---------------------------------------------------------------- batching


def test_vmap_over_q_matches_loop_and_jit():
    A, B, _, R = CASES["pendulum_chain"]
    qds = np.abs(np.random.default_rng(7).normal(size=(4, N))) * 50 + 0.1
    batched = jax.jit(jax.vmap(lambda qd: lqr_gain(A, B, jnp.diag(qd), R)[0]))(qds)
    loop = np.stack([np.asarray(lqr_gain(A, B, np.diag(qd), R)[0]) for qd in qds])
    assert batched.shape == (4, NJ, N)
    np.testing.assert_allclose(batched, loop, rtol=1e-10, atol=1e-10)
    for qd, K in zip(qds, batched):
        P_ref = sla.solve_continuous_are(A, B, np.diag(qd), R)
        assert rel(K, np.linalg.solve(R, B.T @ P_ref)) < 1e-6


def test_vmap_over_a_b_r_and_broadcasting():
    systems = [pendulum_chain(s) for s in range(3)]
    As = np.stack([s[0] for s in systems])
    Bs = np.stack([s[1] for s in systems])
    Q = np.eye(N)
    Rs = np.stack([r * np.eye(NJ) for r in (0.1, 1.0, 3.0)])
    Pv = jax.vmap(solve_continuous_are)(As, Bs, np.broadcast_to(Q, (3, N, N)), Rs)
    Pb = solve_continuous_are(As, Bs, Q, Rs)  # leading batch dims broadcast
    for i in range(3):
        P_ref = sla.solve_continuous_are(As[i], Bs[i], Q, Rs[i])
        assert rel(Pv[i], P_ref) < 1e-6
        assert rel(Pb[i], P_ref) < 1e-6


def test_grad_under_vmap():
    cost, qd0, rd0 = _cost_fns()
    qds = np.stack([qd0 * s for s in (0.5, 1.0, 2.0)])
    g = jax.vmap(jax.grad(cost), in_axes=(0, None))(qds, rd0)
    for i in range(3):
        np.testing.assert_allclose(g[i], jax.grad(cost)(qds[i], rd0), rtol=1e-9, atol=1e-12)
