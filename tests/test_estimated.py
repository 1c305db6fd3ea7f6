"""The contact plant's loop with measured sensors and an LQG law (sts_jax.loop.estimated): a standing hold
designed by linearize_along + lqg_law.design, replayed noise-free and run with noise, delay and lag."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax.controllers import lqg, lqg_law
from sts_jax.loop import contact_outcomes as co
from sts_jax.loop import estimated
from sts_jax.plant import model, simulator

N, DT, DELAY, LAG_S = 300, 1e-3, 2, 2.5e-3
SENSORS = estimated.Sensors(jnp.deg2rad(0.05), jnp.deg2rad(0.1), jnp.deg2rad(0.5))


@pytest.fixture(scope="module")
def hold():
    """A stiff joint PD's standing hold (the nominal), the LQG law designed about it, and a runner."""
    plant = model.load("human_exo_contact")
    sim = simulator.make(plant)
    params = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), model.default_params(plant))
    mx = sim.prepare(params)
    start = jax.jit(sim.init)(mx, jnp.deg2rad(jnp.array([10.0, 15.0, 5.0] * 2)), jnp.zeros(6))
    q_hold = jnp.deg2rad(jnp.array([8.0, 12.0, 4.0] * 2))

    @jax.jit
    def nominal(d0):
        def body(d, _):
            q, qd = sim.joint_state(d)
            tau = 1000.0 * (q_hold - q) - 5.0 * qd
            return sim.step(mx, d, tau), (jnp.concatenate([d.qpos, d.qvel]), d.qacc_warmstart, tau)

        return jax.lax.scan(body, d0, None, length=N)[1]

    X, WS, U = nominal(start)
    A, B = jax.jit(sim.linearize_along)(mx, start, X, WS, U)
    nx = X.shape[1]
    nz = lqg.augmented_size(nx, 6, DELAY)
    jq, base = np.asarray(sim.joints.qpos), np.asarray(sim.contacts.base)
    q = np.zeros(nz)
    q[jq], q[base[2]], q[mx.nq : nx] = 1e4, 1e3, 1.0
    W = jnp.diag(jnp.zeros(nx).at[mx.nq :].set((0.3 * DT) ** 2))
    a = lqg.lag_coefficient(DT, LAG_S)
    law = lqg_law.design(
        A, B, X, U, delay=DELAY, a=a, Q=jnp.diag(q), R=1e-3 * jnp.eye(6),
        C=jnp.asarray(estimated.measurement_matrix(sim, mx)),
        W=W, V=estimated.measurement_covariance(SENSORS, 1e-3), P0=1e-8 * jnp.eye(nx),
    )  # fmt: skip
    run = jax.jit(
        lambda sensors, seed: estimated.rollout(
            sim, mx, law, start, tau_limit=params.torque_limit, delay=DELAY, a=a, sensors=sensors,
            key=jax.random.key(seed),
        )
    )  # fmt: skip
    return sim, params, X, run


def test_noise_free_replay_is_the_nominal(hold):
    """Without noise the law's feed-forward through the delay and lag delivers the nominal torque and the
    kinematic base is the true one up to the heels' movement: the loop retraces the nominal."""
    _, _, X, run = hold
    rec = run(estimated.noiseless(), 0)
    err = np.abs(np.asarray(rec.x) - np.asarray(X)).max()
    assert err < 1e-10, err


def test_noisy_loop_holds_and_filters(hold):
    """With encoder, IMU noise, 2 ms delay and 2.5 ms lag the wearer stays up, and the filtered joint angles
    are closer to the truth than the encoders' reading."""
    sim, params, X, run = hold
    rec = run(SENSORS, 1)
    out = co.outcome(np.arange(N) * DT, rec.obs, co.weight(sim, params), False)
    assert bool(out.stood) and not bool(out.fell)
    joint_err = np.asarray(rec.estimate_error)[:, np.asarray(sim.joints.qpos)]
    assert np.sqrt(np.mean(joint_err[50:] ** 2)) < 0.5 * float(SENSORS.encoder_rad)
    drift = np.abs(np.asarray(rec.x)[:, np.asarray(sim.joints.qpos)] - np.asarray(X)[:, np.asarray(sim.joints.qpos)])
    assert drift.max() < np.deg2rad(1.0)
