"""Integral action (LQI): no integral gain is TVLQR bit for bit, the augmented design against python-control,
and the integral removes the steady error a wrong-model feed-forward leaves."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax.controllers import integral, presets
from sts_jax.controllers import linearize as L
from sts_jax.controllers import tvlqr as TV
from sts_jax.loop.rollout import Trajectory, rollout_closed_loop

control = pytest.importorskip("control")

N = 300  # control samples of the short rise


@pytest.fixture(scope="module")
def lin(planar_scenario):
    return planar_scenario.linearization()


def _rollout(scn, ctrl, params, traj, plant_params=None):
    p = scn.plant_params if plant_params is None else plant_params
    return jax.jit(lambda c: rollout_closed_loop(scn.sim, ctrl, c, p, traj))(params)


def test_no_integral_gain_is_tvlqr_bit_for_bit(planar_scenario, lin):
    scn = planar_scenario
    full = scn.trajectory
    traj = Trajectory(full.t[:N], full.q[:N], full.qd[:N], full.t_motion_end, None)
    lqr = L.design_lqr(lin, *presets.paper_lqr_weights())
    tv = TV.TVLQRParams(TV.constant(lqr, N).K, jnp.asarray(lin.u_op) + jnp.linspace(0.0, 5.0, N)[:, None])
    a = _rollout(scn, TV.tvlqr(), tv, traj)
    b = _rollout(scn, integral.lqi(), integral.from_tvlqr(tv), traj)
    for x, y in ((a.q, b.q), (a.qd, b.qd), (a.tau, b.tau)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_augmented_design_matches_python_control_and_is_stable(lin):
    q11, q22, r = presets.paper_lqr_weights()
    params = integral.design_fixed(lin, q11, q22, r, jnp.zeros((2, 6)), integral_weight=4.0)
    Q, R = L.lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    A_aug, B_aug, Q_aug = (np.asarray(x) for x in integral.augment(lin.A, lin.B, Q, 4.0))
    K_ref, _, _ = control.lqr(A_aug, B_aug, Q_aug, np.asarray(R))
    K_aug = np.concatenate([np.asarray(params.K[0]), np.asarray(params.Kz[0])], axis=-1)
    np.testing.assert_allclose(K_aug, K_ref, rtol=1e-7, atol=1e-7 * np.abs(K_ref).max())
    assert np.linalg.eigvals(A_aug - B_aug @ K_aug).real.max() < 0


def test_integral_action_removes_the_steady_error_of_a_wrong_feedforward(planar_scenario, lin):
    """The standing pose held for 2 s by controllers designed for 75 kg on a 90 kg wearer: the LQR's u_op is
    short by the extra weight and leaves a steady error; the LQI integrates it away."""
    scn = planar_scenario
    n = 2000
    q_op = jnp.asarray(scn.q_op)
    t = jnp.arange(n) * scn.sim.dt
    traj = Trajectory(t, jnp.broadcast_to(q_op, (n, 6)), jnp.zeros((n, 6)), float(t[-1]), None)
    heavy = scn.plant_params._replace(body_mass=jnp.asarray(90.0))
    w = presets.paper_lqr_weights()
    lqr = L.design_lqr(lin, *w)
    u_op = jnp.broadcast_to(jnp.asarray(lin.u_op), (n, 6))
    fixed = _rollout(scn, TV.tvlqr(), TV.TVLQRParams(TV.constant(lqr, n).K, u_op), traj, heavy)
    lqi = _rollout(scn, integral.lqi(), integral.design_fixed(lin, *w, u_op), traj, heavy)
    e_fixed = np.abs(np.asarray(fixed.q[-1]) - np.asarray(q_op)).max()
    e_lqi = np.abs(np.asarray(lqi.q[-1]) - np.asarray(q_op)).max()
    assert not bool(fixed.diverged) and not bool(lqi.diverged)
    assert e_fixed > np.deg2rad(0.01) and e_lqi < 0.1 * e_fixed, (np.rad2deg(e_fixed), np.rad2deg(e_lqi))


def test_time_varying_lqi_ends_at_the_fixed_one(planar_scenario, lin):
    """Along the reference, the TV-LQI's last sample is the augmented CARE gain of the standing pose."""
    scn = planar_scenario
    full = scn.trajectory
    n_tail = 200  # the last 0.2 s of the hold: the standing pose at rest
    sl = slice(full.t.shape[0] - n_tail, None)
    traj = Trajectory(full.t[sl] - full.t[sl][0], full.q[sl], full.qd[sl], 0.0, None)
    w = presets.paper_lqr_weights()
    qdd = np.asarray(scn.reference.qdd)[: full.t.shape[0]][sl]
    design = TV.design_full(scn.sim, scn.plant_params, traj, qdd, *w, physics_substeps=1)
    tv = integral.design_tv(design, *w)
    fixed = integral.design_fixed(lin, *w, design.params.u_ff)
    np.testing.assert_allclose(np.asarray(tv.K[-1]), np.asarray(fixed.K[0]), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(tv.Kz[-1]), np.asarray(fixed.Kz[0]), rtol=1e-6, atol=1e-6)
    assert tv.K.shape == (n_tail, 6, 12) and tv.Kz.shape == (n_tail, 6, 6)
