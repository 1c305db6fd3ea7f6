"""The delay- and lag-aware LQG pieces (sts_jax.controllers.lqg) against direct simulation and the DARE."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax.controllers import lqg, lqg_law
from sts_jax.controllers.riccati import solve_discrete_are
from sts_jax.loop import actuation


def _system(N: int, nx: int = 4, nu: int = 2, seed: int = 0):
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.05 * rng.standard_normal((N, nx, nx))
    B = 0.1 * rng.standard_normal((N, nx, nu))
    return jnp.asarray(A), jnp.asarray(B), rng


def _deliver(c: np.ndarray, tau0: np.ndarray, delay: int, T: float, dt: float) -> np.ndarray:
    """Torques the package's motor model delivers for commands c issued at each sample, held ``delay``
    samples in a buffer that starts full of c[0] (the loop's delay stage), the lag started at tau0."""
    motor, p = actuation.motor(), actuation.ideal_params(c.shape[1])._replace(time_constant_s=jnp.full(c.shape[1], T))
    st, out = motor.init(p, jnp.asarray(tau0)), []
    for k in range(c.shape[0]):
        tau, st = motor.apply(p, st, jnp.asarray(c[max(k - delay, 0)]), jnp.full(c.shape[1], 1e9), dt)
        out.append(np.asarray(tau))
    return np.array(out)


@pytest.mark.parametrize("delay", [0, 2])
def test_augmented_model_reproduces_the_delayed_lagged_plant(delay):
    """z propagated by (F, G) equals the plant driven through the motor model's lag and a delay buffer."""
    N, dt, T = 30, 1e-3, 2.5e-3
    A, B, rng = _system(N)
    a = lqg.lag_coefficient(dt, T)
    F, G = lqg.augment(A, B, delay, a)
    assert F.shape == (N, lqg.augmented_size(4, 2, delay), lqg.augmented_size(4, 2, delay))
    c = rng.standard_normal((N, 2))
    tau = _deliver(c, np.zeros(2), delay, T, dt)  # commands as deviations; before sample 0 all were c[0]
    x = np.zeros((N + 1, 4))
    for k in range(N):
        x[k + 1] = np.asarray(A[k]) @ x[k] + np.asarray(B[k]) @ tau[k]
    z = np.concatenate([np.zeros(4), np.zeros(2), np.tile(c[0], delay)])
    for k in range(N):
        z = np.asarray(F[k]) @ z + np.asarray(G[k]) @ c[k]
        np.testing.assert_allclose(z[:4], x[k + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(z[4:6], tau[k], rtol=0, atol=1e-12)


def test_feedforward_commands_deliver_the_torque():
    """Through the motor model's lag and a 2-sample delay, the feed-forward commands deliver U exactly (U held
    over the first delay + 1 samples, so that the drive starts in steady state at the first command)."""
    N, delay, dt, T = 40, 2, 1e-3, 2.5e-3
    k = np.maximum(np.arange(N) - delay, 0)
    U = np.stack([np.sin(k * 0.2), np.cos(k * 0.1)], axis=1) * 50.0
    c = np.asarray(lqg.feedforward_commands(jnp.asarray(U), delay, lqg.lag_coefficient(dt, T)))
    np.testing.assert_allclose(c[0], U[0], rtol=0, atol=1e-9)
    assert np.abs(c - U).max() > 10.0  # the commands lead the torque
    np.testing.assert_allclose(_deliver(c, U[0], delay, T, dt), U, rtol=0, atol=1e-9)


def test_lqr_gains_converge_to_the_dare_gain():
    """On a constant model over a long horizon the first gain is the infinite-horizon one, by the package's
    independent DARE solver."""
    A, B, _ = _system(1, seed=3)
    F, G = lqg.augment(A, B, 1, 0.4)
    nz = F.shape[1]
    Q, R = jnp.eye(nz) * jnp.linspace(1.0, 2.0, nz), 0.1 * jnp.eye(2)
    K = lqg.lqr_gains(jnp.repeat(F, 600, 0), jnp.repeat(G, 600, 0), Q, R)
    P = solve_discrete_are(F[0], G[0], Q, R)
    K_inf = jnp.linalg.solve(R + G[0].T @ P @ G[0], G[0].T @ P @ F[0])
    np.testing.assert_allclose(np.asarray(K[0]), np.asarray(K_inf), rtol=1e-8, atol=1e-10)
    assert np.abs(np.asarray(K[-1] - K[0])).max() > 1e-3  # the horizon's end does show in the last gains


def test_kalman_gains_converge_to_the_steady_state_filter():
    A, _, _ = _system(1, seed=4)
    C = jnp.asarray([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    W, V = 1e-3 * jnp.eye(4), jnp.diag(jnp.asarray([1e-2, 4e-2]))
    L = lqg.kalman_gains(jnp.repeat(A, 4000, 0), C, W, V, jnp.eye(4))
    P = solve_discrete_are(A[0].T, C.T, W, V)  # the prior covariance of the steady filter
    L_inf = P @ C.T @ jnp.linalg.inv(C @ P @ C.T + V)
    np.testing.assert_allclose(np.asarray(L[-1]), np.asarray(L_inf), rtol=1e-8, atol=1e-12)


def test_hold_outliers_keeps_the_last_normal_gain():
    K = jnp.ones((8, 2, 3)) * jnp.arange(1.0, 9.0)[:, None, None] * 0.1
    K = K.at[4].set(1e3).at[5].set(2e3)
    held = np.asarray(lqg.hold_outliers(K))
    Kn = np.asarray(K)
    np.testing.assert_array_equal(held[[4, 5]], Kn[[3, 3]])
    np.testing.assert_array_equal(held[[0, 1, 2, 3, 6, 7]], Kn[[0, 1, 2, 3, 6, 7]])


def test_lqg_law_on_its_own_model_is_the_augmented_closed_loop():
    """On a linear plant equal to the law's model, with the measurement noise-free and the estimate started
    right, the law's commands and the plant's states are those of the augmented closed loop
    z_{k+1} = (F_k - G_k K_k) z_k, and its estimate is the true deviation."""
    N, delay, dt, T = 60, 2, 1e-3, 2.5e-3
    A, B, rng = _system(N, seed=5)
    a = lqg.lag_coefficient(dt, T)
    nz = lqg.augmented_size(4, 2, delay)
    X = jnp.asarray(rng.standard_normal((N, 4)))
    U = jnp.asarray(rng.standard_normal((N, 2)))
    C = jnp.eye(4)[:2]
    p = lqg_law.design(
        A, B, X, U, delay=delay, a=a, Q=jnp.eye(nz), R=0.1 * jnp.eye(2), C=C,
        W=1e-4 * jnp.eye(4), V=1e-2 * jnp.eye(2), P0=1e-6 * jnp.eye(4), hold_factor=None,
    )  # fmt: skip
    assert lqg_law.delay_of(p) == delay
    F, G = lqg.augment(A, B, delay, a)
    x0 = np.array([0.05, -0.02, 0.01, 0.03])
    st = lqg_law.init(p)._replace(prior=jnp.asarray(x0))
    z = np.concatenate([x0, np.zeros(2 + 2 * delay)])
    for k in range(N - 1):
        # the plant's true deviation is z[:4]; the law measures C (X_k + dx)
        cmd, st = lqg_law.step(p, st, jnp.asarray(k), C @ (X[k] + z[:4]))
        v = np.asarray(cmd - p.command[min(k + delay, N - 1)])
        np.testing.assert_allclose(v, -np.asarray(p.K[k]) @ z, rtol=0, atol=1e-12)
        z = np.asarray(F[k]) @ z + np.asarray(G[k]) @ v
        np.testing.assert_allclose(np.asarray(st.prior), z[:4], rtol=0, atol=1e-12)
