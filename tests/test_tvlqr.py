"""Time-varying LQR: the fixed LQR as its special case, the Riccati ODE against independent solutions, the
inverse-dynamics feed-forward against native MuJoCo, and its tracking on a short horizon."""

import copy
import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers import linearize as L
from sts_jax.controllers import pid_lqr as controllers
from sts_jax.controllers import presets
from sts_jax.controllers import tvlqr as TV
from sts_jax.controllers.riccati import lqr_gain
from sts_jax.loop.rollout import Trajectory, rollout_closed_loop
from sts_jax.plant import model, simulator

ROOT = Path(__file__).resolve().parents[1]
N = 400  # physics (= control) samples of the short scenario: 0.4 s of the rise


def _short(scn, n):
    full = scn.trajectory
    tw = None if full.tau_wearer is None else full.tau_wearer[:n]
    return dataclasses.replace(scn, trajectory=Trajectory(full.t[:n], full.q[:n], full.qd[:n], full.t_motion_end, tw))


def _planar_cfg(**wearer):
    cfg = config.load(ROOT / "tuning" / "paper.toml")
    return dataclasses.replace(
        cfg,
        scenario=dataclasses.replace(cfg.scenario, backend="planar"),
        wearer=dataclasses.replace(cfg.wearer, **wearer),
    )


@pytest.fixture(scope="module")
def scn():
    return _short(scenario.build(_planar_cfg()), N)


@pytest.fixture(scope="module")
def lqr(scn):
    return L.design_lqr(scn.linearization(), *presets.paper_lqr_weights())


def _inputs(scn):
    """What a TVLQR design reads from a scenario: (sim, plant parameters, trajectory, q'' at its samples)."""
    return scn.sim, scn.plant_params, scn.trajectory, scn.reference_qdd()


def _rollout(scn, ctrl, params):
    return jax.jit(lambda p: rollout_closed_loop(scn.sim, ctrl, p, scn.plant_params, scn.trajectory))(params)


def _assert_same_rollout(a, b, rel):
    """q, q' and tau of two rollouts agree to ``rel`` of each signal's largest magnitude."""
    for x, y in ((a.q, b.q), (a.qd, b.qd), (a.tau, b.tau)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=rel * float(np.abs(np.asarray(y)).max()))


# ---- the fixed LQR as a special case ------------------------------------------------------------------


def test_constant_gains_and_feedforward_equal_the_fixed_lqr_and_hybrid(scn, lqr):
    """K(t) = K, u_ff(t) = u_op: TVLQR is lqr() and TVLQR-Hybrid is hybrid(), rollout for rollout."""
    tv = TV.constant(lqr, N)
    _assert_same_rollout(_rollout(scn, TV.tvlqr(), tv), _rollout(scn, controllers.lqr(), lqr), 1e-13)
    pid = presets.paper_pid("hybrid_pid")
    fixed = controllers.HybridParams(jnp.asarray(0.57), pid, lqr)
    varying = TV.TVLQRHybridParams(jnp.asarray(0.57), pid, tv)
    a, b = _rollout(scn, TV.tvlqr_hybrid(), varying), _rollout(scn, controllers.hybrid(), fixed)
    _assert_same_rollout(a, b, 1e-13)
    # The comparison is not vacuous: the PID part changes the torques by more than a newton metre.
    assert float(np.abs(np.asarray(a.tau) - np.asarray(_rollout(scn, controllers.lqr(), lqr).tau)).max()) > 1.0


def test_constant_linearisation_keeps_the_care_gain(scn, lqr):
    """With A(t), B(t) constant and P(T) the CARE solution, P(t) stays at it: K(t) = K, and the closed loop
    with the ODE's K(t) is the fixed LQR's to the solver's tolerance."""
    lin = scn.linearization()
    t = scn.trajectory.t
    A, B = (jnp.broadcast_to(M, (N,) + M.shape) for M in (lin.A, lin.B))
    params, P, _ = TV.design_from(t, A, B, jnp.broadcast_to(lin.u_op, (N, 6)), *presets.paper_lqr_weights())
    K = np.asarray(lqr.K)
    # The CARE residual (~1e-10 of P) and the solver's tolerance (1e-10) bound the drift; B' R^-1 amplifies
    # it in K (P up to 1.5e4, 1/inertia up to ~370).
    assert np.abs(np.asarray(params.K) - K).max() <= 1e-6 * np.abs(K).max()
    np.testing.assert_allclose(
        np.asarray(P), np.broadcast_to(np.asarray(P[-1]), P.shape), rtol=0, atol=1e-8 * float(np.abs(P).max())
    )
    _assert_same_rollout(_rollout(scn, TV.tvlqr(), params), _rollout(scn, controllers.lqr(), lqr), 1e-6)


def test_design_ends_at_the_fixed_lqr_of_the_held_pose():
    """On the full reference the last sample is the standing pose at rest: u_ff(T) = u_op, K(T) = K_CARE."""
    full = scenario.build(_planar_cfg())
    w = presets.paper_lqr_weights()
    d = TV.design_full(*_inputs(full), *w, physics_substeps=full.loop.physics_substeps)
    lqr = L.design_lqr(full.linearization(), *w)
    np.testing.assert_allclose(np.asarray(d.params.u_ff[-1]), np.asarray(lqr.u_op), rtol=0, atol=1e-9)
    assert np.abs(np.asarray(d.params.K[-1] - lqr.K)).max() <= 1e-7 * np.abs(np.asarray(lqr.K)).max()
    # ... while at the seated start the gains are another design's (the point of time variation).
    assert np.abs(np.asarray(d.params.K[0] - lqr.K)).max() > 0.1 * np.abs(np.asarray(lqr.K)).max()
    assert np.all(np.isfinite(np.asarray(d.params.K)))


# ---- the Riccati ODE against independent solutions ---------------------------------------------------


def test_scalar_riccati_matches_the_closed_form():
    """x' = a x + b u, -p' = 2 a p - (b^2/r) p^2 + q from p(T) = p_T: with p1 > 0 > p2 the roots of the
    right side, (p - p1)/(p - p2) = C exp(-(b^2/r)(p1 - p2)(T - t))."""
    a, b, q, r, p_T, T = 0.7, 1.3, 2.0, 0.5, 0.0, 3.0
    t = np.linspace(0.0, T, 301)
    A, B = np.full((t.size, 1, 1), a), np.full((t.size, 1, 1), b)
    P, _ = TV.riccati_backward(
        jnp.asarray(t),
        jnp.asarray(A),
        jnp.asarray(B),
        jnp.full((1, 1), q),
        jnp.full((1, 1), r),
        jnp.full((1, 1), p_T),
        rtol=1e-11,
        atol=1e-11,
    )
    g = b * b / r
    p1, p2 = np.sort(np.roots([-g, 2 * a, q]))[::-1]
    C = (p_T - p1) / (p_T - p2)
    e = C * np.exp(-g * (p1 - p2) * (T - t))
    exact = (p1 - p2 * e) / (1.0 - e)
    np.testing.assert_allclose(np.asarray(P)[:, 0, 0], exact, rtol=1e-8)
    assert abs(exact[0] - p1) < 1e-6  # a long horizon: the start sits at the CARE solution


def test_time_varying_riccati_matches_scipy():
    """A double integrator with a time-varying stiffness and input gain, integrated by scipy's DOP853 on the
    same piecewise-linear interpolation of the samples."""
    t = np.linspace(0.0, 2.0, 201)
    k, beta = 4.0 + 3.0 * np.sin(3.0 * t), 1.0 + 0.5 * np.cos(2.0 * t)
    A = np.zeros((t.size, 2, 2))
    A[:, 0, 1], A[:, 1, 0], A[:, 1, 1] = 1.0, -k, -0.3
    B = np.zeros((t.size, 2, 1))
    B[:, 1, 0] = beta
    Q, R, P_T = np.diag([10.0, 1.0]), np.array([[0.2]]), np.array([[1.0, 0.2], [0.2, 0.5]])

    def rhs(s, p):
        P = p.reshape(2, 2)
        As = np.stack([np.interp(s, t, A[:, i, j]) for i in range(2) for j in range(2)]).reshape(2, 2)
        Bs = np.array([[0.0], [np.interp(s, t, B[:, 1, 0])]])
        return -(As.T @ P + P @ As - P @ Bs @ np.linalg.solve(R, Bs.T) @ P + Q).ravel()

    ref = solve_ivp(rhs, (t[-1], t[0]), P_T.ravel(), method="DOP853", t_eval=t[::-1], rtol=1e-12, atol=1e-12)
    P, steps = TV.riccati_backward(
        jnp.asarray(t),
        jnp.asarray(A),
        jnp.asarray(B),
        jnp.asarray(Q),
        jnp.asarray(R),
        jnp.asarray(P_T),
        rtol=1e-11,
        atol=1e-11,
    )
    np.testing.assert_allclose(np.asarray(P).reshape(t.size, 4), ref.y.T[::-1], rtol=0, atol=1e-7 * np.abs(ref.y).max())
    assert int(steps) > 0


# ---- feed-forward against native MuJoCo ---------------------------------------------------------------


@pytest.mark.parametrize("backend", ["planar", "mjx"])
def test_feedforward_equals_native_inverse_dynamics(backend):
    """u_ff = mj_inverse on the plant's native model at reference samples (damping and armature included),
    through the joint map: qpos = sign x q, and the motor torque is qfrc_inverse x sign / gear."""
    plant = model.load("human_exo")
    params = model.default_params(plant)._replace(joint_damping=jnp.full(6, 2.0), armature=jnp.full(6, 0.05))
    sim = simulator.make(plant, backend)
    ref = scenario.build(_planar_cfg()).reference
    idx = np.array([0, 700, 1500, 2300, 2999])
    u = np.asarray(
        TV.feedforward(sim, params, jnp.asarray(ref.q[idx]), jnp.asarray(ref.qd[idx]), jnp.asarray(ref.qdd[idx]))
    )
    m, j = copy.deepcopy(plant.sim_model), plant.joints  # the loaded plant is cached: never mutate it
    m.dof_damping[j.qvel], m.dof_armature[j.qvel] = 2.0, 0.05
    d = mujoco.MjData(m)
    gear = m.actuator_gear[j.actuator, 0]
    for row, i in enumerate(idx):
        d.qpos[j.qpos], d.qvel[j.qvel], d.qacc[j.qvel] = (x[i] * j.sign for x in (ref.q, ref.qd, ref.qdd))
        mujoco.mj_inverse(m, d)
        native = d.qfrc_inverse[j.qvel] * j.sign / gear
        np.testing.assert_allclose(u[row], native, rtol=1e-6, atol=1e-6 * np.abs(native).max())
    assert np.abs(u).max() > 10.0  # the samples carry real torques (the body is moving and being held)


def test_wearer_effort_leaves_the_exo_the_rest_of_the_torque():
    """With a wearer supplying 40 % of the inverse-dynamics torque, the plant is linearised at the same total
    torque (same A, B, K) and the exoskeleton's feed-forward is the remaining 60 %."""
    w = presets.paper_lqr_weights()
    passive_scn = _short(scenario.build(_planar_cfg()), N)
    passive = TV.design_full(*_inputs(passive_scn), *w, physics_substeps=passive_scn.loop.physics_substeps)
    helped_scn = _short(scenario.build(_planar_cfg(effort_fraction=0.4)), N)
    helped = TV.design_full(*_inputs(helped_scn), *w, physics_substeps=helped_scn.loop.physics_substeps)
    np.testing.assert_allclose(np.asarray(helped.A), np.asarray(passive.A), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(helped.params.K), np.asarray(passive.params.K), rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(helped.params.u_ff), 0.6 * np.asarray(passive.u_id), rtol=1e-12, atol=1e-12)


# ---- tracking ------------------------------------------------------------------------------------------


def test_tvlqr_tracks_better_than_the_fixed_lqr(scn, lqr):
    """The same Q, R on the first 0.4 s: the fixed LQR (u_op of the standing pose) lags the seated start by
    degrees; TVLQR with the inverse-dynamics feed-forward tracks to a small fraction of that, with no more
    effort (the feed-forward does the work the error did)."""
    tv = TV.design(*_inputs(scn), *presets.paper_lqr_weights(), physics_substeps=scn.loop.physics_substeps)
    a, b = _rollout(scn, TV.tvlqr(), tv), _rollout(scn, controllers.lqr(), lqr)
    assert not bool(a.diverged) and not bool(b.diverged)
    assert float(a.rmse_total) < 0.05 * float(b.rmse_total)
    assert float(a.effort) < float(b.effort)


def test_design_rejects_an_unknown_final_cost(scn):
    with pytest.raises(ValueError, match="final cost"):
        TV.design(*_inputs(scn), *presets.paper_lqr_weights(), physics_substeps=scn.loop.physics_substeps, final="zero")


def test_gain_is_differentiable_in_the_weights():
    """d(sum K(t0))/d(Q scale) through the Riccati ODE and the terminal CARE agrees with a central difference."""
    t = np.linspace(0.0, 0.5, 51)
    A = np.zeros((t.size, 2, 2))
    A[:, 0, 1], A[:, 1, 0] = 1.0, -(2.0 + t)
    B = np.zeros((t.size, 2, 1))
    B[:, 1, 0] = 1.0
    A, B = jnp.asarray(A), jnp.asarray(B)

    def k0(s):
        Q, R = s * jnp.diag(jnp.array([5.0, 1.0])), jnp.array([[0.3]])
        P_T = lqr_gain(A[-1], B[-1], Q, R)[1]
        P, _ = TV.riccati_backward(jnp.asarray(t), A, B, Q, R, P_T, rtol=1e-11, atol=1e-11)
        return jnp.sum(TV.gains(B, R, P)[0])

    g = float(jax.grad(k0)(1.5))
    h = 1e-4
    fd = (float(k0(1.5 + h)) - float(k0(1.5 - h))) / (2 * h)
    assert abs(g - fd) <= 1e-5 * abs(fd)


# ---- configuration -------------------------------------------------------------------------------------


def test_config_section_and_its_checks():
    assert config.CHOICES["tvlqr.final_cost"] == TV.FINAL_COSTS
    cfg = config.load(ROOT / "tuning" / "tvlqr.toml")
    assert cfg.experiment.kind == "tvlqr" and cfg.tvlqr.lqr_rules == ("paper", "inertia_scaled")
    assert config.load(ROOT / "tuning" / "tvlqr.toml", quick=True).tvlqr.alpha_step == 0.25
    for bad, match in (
        ({"rtol": 0.0}, "tvlqr.rtol"),
        ({"max_steps": 0}, "tvlqr.max_steps"),
        ({"lqr_rules": ["paper", "lqg"]}, "unknown rule 'lqg'"),
        ({"lqr_rules": ["paper", "paper"]}, "twice"),
        ({"alpha_step": 0.3}, "alpha_step"),
        ({"mismatch_body_mass_kg": [-1.0]}, "mismatch_body_mass_kg"),
        ({"final_cost": "zero"}, "tvlqr.final_cost"),
    ):
        with pytest.raises(config.ConfigError, match=match):
            config.from_dict({"tvlqr": bad})
