"""Closed loop: linearisation, LQR design, the three controllers and the vmapped MJX rollout."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import scipy.linalg

from sts_jax import reference
from sts_jax.controllers import linearize as L
from sts_jax.controllers import pid_lqr as C
from sts_jax.controllers import presets
from sts_jax.controllers.riccati import is_hurwitz
from sts_jax.loop import metrics
from sts_jax.loop.rollout import Trajectory, composite_cost, rollout_closed_loop
from sts_jax.plant import simulator
from sts_jax.plant.model import default_params, load

W1, W2 = 1.0, 1e-6


@pytest.fixture(scope="module")
def plant():
    return load("human_exo")


@pytest.fixture(scope="module")
def sim(plant):
    return simulator.make(plant)


@pytest.fixture(scope="module")
def params(plant):
    return default_params(plant)


@pytest.fixture(scope="module")
def ref():
    return Trajectory.from_reference(reference.load())


@pytest.fixture(scope="module")
def lin(sim, params, ref):
    return jax.jit(lambda p, q: L.linearize(sim, p, q))(params, ref.q[-1])


@pytest.fixture(scope="module")
def gains(lin):
    lq = L.design_lqr(lin, *presets.paper_lqr_weights())
    return {
        "pid": presets.paper_pid("pid"),
        "lqr": lq,
        "hybrid": C.HybridParams(jnp.asarray(presets.PAPER_ALPHA), presets.paper_pid("hybrid_pid"), lq),
    }


@pytest.fixture(scope="module")
def run(sim, params, ref):
    """Jitted rollout per controller kind (compiled once per kind and batch shape)."""
    laws = {"pid": C.pid(), "lqr": C.lqr(), "hybrid": C.hybrid()}
    return {k: jax.jit(lambda cp, law=law: rollout_closed_loop(sim, law, cp, params, ref)) for k, law in laws.items()}


def _native_qacc(plant, q, qd, u):
    m, j = plant.mj_model, plant.joints
    d = mujoco.MjData(m)
    d.qpos[j.qpos], d.qvel[j.qvel], d.ctrl[j.actuator] = q * j.sign, qd * j.sign, u * j.sign
    mujoco.mj_forward(m, d)
    return d.qacc[j.qvel] * j.sign


@pytest.mark.parametrize("model", ["human_exo", "exo"])
def test_jacfwd_linearisation_matches_native_finite_differences(model):
    plant = load(model)
    q_op = np.deg2rad([20.0, 30.0, 10.0, 20.0, 30.0, 10.0])
    lin = L.linearize(simulator.make(plant), default_params(plant), q_op)
    u_op = np.asarray(lin.u_op)
    # at the operating point the plant is at rest: f(x_op, u_op) = 0
    np.testing.assert_allclose(_native_qacc(plant, q_op, np.zeros(6), u_op), 0.0, atol=1e-9)
    x0, h = np.concatenate([q_op, np.zeros(6)]), 1e-6
    A_fd, B_fd = np.zeros((12, 12)), np.zeros((12, 6))
    for i in range(12):
        dx = np.zeros(12)
        dx[i] = h
        xp, xm = x0 + dx, x0 - dx
        A_fd[6:, i] = (_native_qacc(plant, xp[:6], xp[6:], u_op) - _native_qacc(plant, xm[:6], xm[6:], u_op)) / (2 * h)
    A_fd[:6, 6:] = np.eye(6)
    for i in range(6):
        du = np.zeros(6)
        du[i] = h
        B_fd[6:, i] = (
            _native_qacc(plant, q_op, np.zeros(6), u_op + du) - _native_qacc(plant, q_op, np.zeros(6), u_op - du)
        ) / (2 * h)
    np.testing.assert_allclose(np.asarray(lin.A), A_fd, rtol=1e-5, atol=1e-5 * np.abs(A_fd).max())
    np.testing.assert_allclose(np.asarray(lin.B), B_fd, rtol=1e-5, atol=1e-5 * np.abs(B_fd).max())


def test_lqr_gain_matches_scipy_and_is_stabilising(lin, gains):
    Q, R = L.lqr_weights(*presets.paper_lqr_weights())
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    P = scipy.linalg.solve_continuous_are(A, B, np.asarray(Q), np.asarray(R))
    K_ref = np.linalg.solve(np.asarray(R), B.T @ P)
    K = np.asarray(gains["lqr"].K)
    assert np.linalg.norm(K - K_ref) / np.linalg.norm(K_ref) < 1e-6
    assert bool(is_hurwitz(lin.A - lin.B @ gains["lqr"].K))
    print(
        "\nLQR position gains (diag, N m/rad):", np.round(np.diag(K[:, :6])[:3], 2), "paper 'K':", presets.PAPER_LQR_K
    )


@pytest.mark.parametrize("model", ["human_exo", "exo"])
def test_paper_lqr_presets_are_hurwitz(model):
    plant = load(model)
    params = default_params(plant)
    for q_op in (np.zeros(6), np.deg2rad([88.0, 98.0, 15.0] * 2)):
        lin = L.linearize(simulator.make(plant), params, q_op)
        K = L.design_lqr(lin, *presets.paper_lqr_weights()).K
        assert bool(is_hurwitz(lin.A - lin.B @ K))
        assert not bool(is_hurwitz(lin.A)) or model == "exo"  # the standing wearer alone is unstable


def test_hybrid_endpoints_reproduce_pid_and_lqr_bitwise(run, gains):
    h = gains["hybrid"]
    pid_gains = h.pid
    out_pid = run["pid"](pid_gains)
    out_h0 = run["hybrid"](h._replace(alpha=jnp.asarray(0.0)))
    for a, b in zip(out_pid, out_h0):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    out_lqr = run["lqr"](gains["lqr"])
    out_h1 = run["hybrid"](h._replace(alpha=jnp.asarray(1.0)))
    for a, b in zip(out_lqr, out_h1):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_vmapped_alpha_grid_equals_python_loop(sim, params, ref, gains, run):
    h = gains["hybrid"]
    alphas = jnp.linspace(0.0, 1.0, 101)
    traces = 0

    def cost(a):
        nonlocal traces
        traces += 1
        out = rollout_closed_loop(sim, C.hybrid(), h._replace(alpha=a), params, ref)
        return composite_cost(out, W1, W2), out.rmse_total, out.diverged

    J_grid, rmse_grid, diverged = jax.jit(jax.vmap(cost))(alphas)
    assert traces == 1
    for i in (0, 13, 50, 77, 100):
        out = run["hybrid"](h._replace(alpha=alphas[i]))
        np.testing.assert_allclose(float(rmse_grid[i]), float(out.rmse_total), rtol=1e-10)
        np.testing.assert_allclose(float(J_grid[i]), float(composite_cost(out, W1, W2)), rtol=1e-10)
    # J is finite exactly where the wearer was held (a diverged lane costs +inf, so no search picks it)
    J_grid, diverged = np.asarray(J_grid), np.asarray(diverged)
    assert np.all(np.isfinite(J_grid[~diverged])) and np.all(np.isinf(J_grid[diverged]))
    assert np.all(np.isfinite(np.asarray(rmse_grid)))
    assert (~diverged).sum() > 50  # with the paper's gains the wearer is held from alpha = 0.44 up


def test_rollout_records_and_starts_on_the_reference(run, gains, ref):
    out = run["hybrid"](gains["hybrid"])
    assert out.q.shape == (4000, 6) and out.tau.shape == (4000, 6)
    np.testing.assert_array_equal(np.asarray(out.q[0]), np.asarray(ref.q[0]))
    # the running cost terms equal the metrics computed from the full-rate records
    np.testing.assert_allclose(float(out.rmse_total), float(metrics.rmse_total(out.q, out.q_ref, t=out.t)), rtol=1e-12)
    np.testing.assert_allclose(float(out.effort), float(metrics.effort(out.t, out.tau)), rtol=1e-12)
    assert float(jnp.max(jnp.abs(out.tau))) <= 200.0 + 1e-9  # saturated at the motor limits


def test_gradients_match_central_differences(sim, params, ref, gains):
    h = gains["hybrid"]

    def J(alpha, kp_knee):
        pid = h.pid._replace(kp=h.pid.kp.at[1].set(kp_knee))
        out = rollout_closed_loop(sim, C.hybrid(), h._replace(alpha=alpha, pid=pid), params, ref)
        return composite_cost(out, W1, W2)

    f = jax.jit(J)
    g = jax.jit(jax.grad(J, argnums=(0, 1)))
    a0, k0 = 0.65, float(h.pid.kp[1])
    ga, gk = (float(x) for x in g(a0, k0))
    assert np.isfinite(ga) and np.isfinite(gk) and ga != 0.0 and gk != 0.0
    ea, ek = 1e-5, 1e-3
    fa = (float(f(a0 + ea, k0)) - float(f(a0 - ea, k0))) / (2 * ea)
    fk = (float(f(a0, k0 + ek)) - float(f(a0, k0 - ek))) / (2 * ek)
    assert abs(ga - fa) / abs(fa) < 1e-4
    assert abs(gk - fk) / abs(fk) < 1e-4


def test_higher_pid_gains_track_better(run):
    paper = presets.paper_pid("pid")
    low = C.PIDParams(kp=paper.kp * 16.0, ki=paper.ki * 16.0, kd=paper.kd * 4.0)
    high = C.PIDParams(kp=paper.kp * 32.0, ki=paper.ki * 32.0, kd=paper.kd * 8.0)
    out_paper, out_low, out_high = run["pid"](paper), run["pid"](low), run["pid"](high)
    # The paper's gains cannot hold a 75 kg wearer: the ankle leaves its range of motion (flagged).
    assert bool(out_paper.diverged)
    assert not bool(out_low.diverged) and not bool(out_high.diverged)
    assert float(out_high.rmse_total) < 0.7 * float(out_low.rmse_total)


def test_divergent_lane_is_flagged_and_does_not_poison_the_batch(sim, params, ref):
    good = presets.paper_pid("pid")
    # Second lane: no feedback at all, so the passive wearer falls (negative gains would be an invalid lane,
    # not a divergent one: tests/test_reliability.py).
    gains = jax.tree.map(lambda g: jnp.stack([g * 8.0, g * 0.0]), good)
    out = jax.jit(jax.vmap(lambda cp: rollout_closed_loop(sim, C.pid(), cp, params, ref)))(gains)
    assert not bool(out.diverged[0]) and bool(out.diverged[1]) and not bool(out.invalid.any())
    assert np.all(np.isfinite(np.asarray(out.q))) and np.isfinite(np.asarray(out.effort)).all()
    first = jax.tree.map(lambda g: g[0], gains)
    single = jax.jit(lambda cp: rollout_closed_loop(sim, C.pid(), cp, params, ref))(first)
    np.testing.assert_allclose(np.asarray(out.q[0]), np.asarray(single.q), rtol=1e-10)


def test_anti_windup_holds_the_integrator_when_saturated():
    ctrl = C.pid()
    p = C.PIDParams(kp=jnp.full(6, 1000.0), ki=jnp.full(6, 10.0), kd=jnp.zeros(6))
    s = ctrl.init(p)
    obs = C.Observation(
        t=jnp.asarray(0.0),
        step=jnp.asarray(0),
        q=jnp.zeros(6),
        qd=jnp.zeros(6),
        q_ref=jnp.full(6, 1.0),
        qd_ref=jnp.zeros(6),
        tau_limit=jnp.full(6, 100.0),
        dt=jnp.asarray(1e-3),
    )
    tau, s1 = ctrl.torque(p, s, obs)
    np.testing.assert_array_equal(np.asarray(tau), 100.0)
    np.testing.assert_array_equal(np.asarray(s1.integral), 0.0)  # saturated and winding: held
    tau, s2 = ctrl.torque(p, s, obs._replace(tau_limit=jnp.full(6, 1e4)))
    np.testing.assert_allclose(np.asarray(s2.integral), 1e-3)  # unsaturated: integrates e dt
