"""The architecture's seams: the loop's stages, controller-generic tuning, and the scoring window and plant
mass that come from the scenario (two bugs of the first release, each with a test that failed on it)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from sts_jax import controllers, reference, scenario
from sts_jax.config import loader as config
from sts_jax.controllers import linearize as L
from sts_jax.controllers import lqg_law, presets, registry
from sts_jax.controllers.base import Controller, Observation
from sts_jax.loop import actuation, sensing
from sts_jax.loop.rollout import Loop, LoopParams, Trajectory, rollout_closed_loop
from sts_jax.plant import model
from sts_jax.plant.mjx import apply_params
from sts_jax.tuning import descent
from sts_jax.tuning import evaluator as tuning

N = 600  # steps: enough for every stage to act, short enough to compile fast


def _short(s):
    full = s.trajectory
    return dataclasses.replace(s, trajectory=Trajectory(full.t[:N], full.q[:N], full.qd[:N], full.t_motion_end))


def _paper_hybrid(s):
    lqr = L.design_lqr(L.linearize(s.sim, s.plant_params, s.q_op), *presets.paper_lqr_weights())
    return controllers.HybridParams(jnp.asarray(0.65), presets.paper_pid("hybrid_pid"), lqr)


@pytest.fixture(scope="module")
def scn(planar_scenario):
    """The default scenario's first N steps on the planar backend: the seams here do not depend on it."""
    return _short(planar_scenario)


@pytest.fixture(scope="module")
def hybrid_gains(scn):
    return _paper_hybrid(scn)


@pytest.fixture(scope="module")
def mjx_scn():
    """The same on MJX, for what is about MJX: its first release's loop, and the model it refuses."""
    return _short(scenario.build())


def _plain_loop(plant, controller, cp, params, ref):
    """The first release's loop, written out: controller on the exact state, then ``mjx.step``."""
    mx, j = apply_params(plant, params), plant.joints
    dt = jnp.asarray(plant.dt)
    d0 = mjx.make_data(mx)
    d0 = d0.replace(qpos=d0.qpos.at[j.qpos].set(ref.q[0] * j.sign), qvel=d0.qvel.at[j.qvel].set(ref.qd[0] * j.sign))

    def step(carry, inputs):
        d, c = carry
        k, q_ref, qd_ref = inputs
        q, qd = d.qpos[j.qpos] * j.sign, d.qvel[j.qvel] * j.sign
        obs = Observation(k * dt, k, q, qd, q_ref, qd_ref, params.torque_limit, dt)
        tau, c = controller.torque(cp, c, obs)
        d = mjx.step(mx, d.replace(ctrl=d.ctrl.at[j.actuator].set(tau * j.sign)))
        return (d, c), (q, qd, tau)

    _, out = jax.lax.scan(step, (d0, controller.init(cp)), (jnp.arange(ref.q.shape[0]), ref.q, ref.qd))
    return out


def test_ideal_stages_equal_the_plain_loop_bit_for_bit(mjx_scn):
    scn, hybrid_gains = mjx_scn, _paper_hybrid(mjx_scn)
    ctrl = controllers.hybrid()
    q, qd, tau = jax.jit(lambda cp: _plain_loop(scn.plant, ctrl, cp, scn.plant_params, scn.trajectory))(hybrid_gains)
    ideal = jax.jit(lambda cp: rollout_closed_loop(scn.sim, ctrl, cp, scn.plant_params, scn.trajectory))(hybrid_gains)
    # The realistic stages at their ideal values are the same loop too.
    loop = Loop(sensing=sensing.encoder(), actuation=actuation.motor(), max_delay=3)
    lp = LoopParams(sensing.ideal_params(), actuation.ideal_params(), jnp.asarray(0))
    real = jax.jit(
        lambda cp: rollout_closed_loop(scn.sim, ctrl, cp, scn.plant_params, scn.trajectory, loop=loop, loop_params=lp)
    )(hybrid_gains)
    for out in (ideal, real):
        np.testing.assert_array_equal(np.asarray(out.q), np.asarray(q))
        np.testing.assert_array_equal(np.asarray(out.qd), np.asarray(qd))
        np.testing.assert_array_equal(np.asarray(out.tau), np.asarray(tau))
    assert not bool(ideal.diverged)


def gravity_pd(u_ff: jax.Array) -> Controller:
    """A law written outside the package: PD on the error plus a constant feed-forward; stateless."""

    def init(params):
        return ()

    def torque(params, state, obs: Observation):
        kp, kd = params
        tau = u_ff + kp * (obs.q_ref - obs.q) + kd * (obs.qd_ref - obs.qd)
        return jnp.clip(tau, -obs.tau_limit, obs.tau_limit), state

    return Controller(init, torque)


def test_a_custom_controller_runs_through_tuning(scn):
    u_op = L.holding_torque(scn.sim, scn.plant_params, scn.q_op)
    ev = tuning.Evaluator(scn, gravity_pd(u_op), chunk=4)
    kp = jnp.array([250.0, 500.0, 1000.0, 2000.0])
    batch = (kp[:, None] * jnp.ones(6), 0.1 * kp[:, None] * jnp.ones(6))
    costs, best = tuning.grid_search(ev, batch, *scn.weights)
    assert costs.J(*scn.weights).shape == (4,) and best >= 0
    # gradient descent on log-gains, from two starts at once
    theta0 = jnp.log(jnp.array([[300.0], [600.0]]))
    paths = descent.gradient_descent(
        ev,
        lambda th: (jnp.exp(th) * jnp.ones(6), 0.1 * jnp.exp(th) * jnp.ones(6)),
        theta0,
        *scn.weights,
        learning_rate=0.3,
        steps=3,
    )
    for p in paths:
        assert p.J.shape == (4,) and p.theta.shape == (4, 1)
        assert p.J.min() < p.J[0]


def test_observation_carries_time_and_step(scn):
    def torque(params, state, obs):  # emits what it sees: (t, k) as tiny torques on the hips
        tau = jnp.zeros(6).at[0].set(obs.t).at[3].set(obs.step.astype(obs.t.dtype))
        return tau, state

    traj = scn.trajectory
    short = Trajectory(traj.t[:5], traj.q[:5], traj.qd[:5], traj.t_motion_end)
    out = rollout_closed_loop(scn.sim, Controller(lambda p: (), torque), (), scn.plant_params, short)
    np.testing.assert_allclose(np.asarray(out.tau[:, 0]), np.arange(5) * scn.sim.dt, rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(out.tau[:, 3]), np.arange(5))


def test_scoring_window_comes_from_the_reference(tmp_path, scn, hybrid_gains):
    """Bug 1: J was scored over 0-3.0 s whatever the reference's own motion end."""
    ref = reference.load()
    m = ref.motion
    path = tmp_path / "two_second_motion.csv"
    rows = np.column_stack([ref.t[m] * 2.0 / 3.0, np.rad2deg(ref.q[m][:, :3])])
    np.savetxt(path, rows, delimiter=",", header="time,hip_flexion_deg,knee_angle_deg,ankle_angle_deg", comments="")
    short = reference.load_file(path, duration=None)
    assert short.t_motion_end == pytest.approx(2.0)
    traj = Trajectory.from_reference(short)
    out = jax.jit(lambda cp: rollout_closed_loop(scn.sim, controllers.hybrid(), cp, scn.plant_params, traj))(
        hybrid_gains
    )
    from sts_jax.loop import metrics

    window_2s = metrics.rmse_total(out.q, out.q_ref, t=out.t, t_motion_end=2.0)
    window_3s = metrics.rmse_total(out.q, out.q_ref, t=out.t, t_motion_end=3.0)
    assert float(out.n_error) == 6 * np.sum(np.asarray(out.t) <= 2.0 + 1e-9)
    np.testing.assert_allclose(float(out.rmse_total), float(window_2s), rtol=1e-12)
    assert abs(float(window_2s) - float(window_3s)) > 1e-6


def test_plant_mass_follows_the_wearer():
    """Bug 2: summary.scenario.plant_mass_kg reported the MJCF's mass whatever the wearer's body mass."""
    cfg = config.from_dict({"wearer": {"body_mass_kg": 95.0}})
    scn = scenario.build(cfg)
    assert scn.plant_mass_kg == pytest.approx(95.0 + 3.582, abs=1e-9)
    nominal = model.load("human_exo")
    assert float(model.plant_mass(nominal, model.default_params(nominal))) == pytest.approx(78.582, abs=1e-9)
    exo = model.load("exo")
    assert float(
        model.plant_mass(exo, model.default_params(exo)._replace(body_mass=jnp.asarray(95.0)))
    ) == pytest.approx(3.582, abs=1e-9)


def test_one_registry_of_controller_names():
    from sts_jax.report import figures
    from sts_jax.report import tables as report

    assert controllers.CONTROLLER_NAMES == ("PID", "LQR", "Hybrid")
    assert report.CONTROLLERS == controllers.CONTROLLER_NAMES
    assert set(figures.CONTROLLER_COLORS) == set(controllers.CONTROLLER_NAMES)
    with pytest.raises(ValueError, match="unknown controller 'MPC'"):
        controllers.get("MPC")


def test_the_registry_knows_every_law_and_each_one_steps():
    """Eight laws, each with a one-line description, a parameter type and a factory whose Controller computes one
    torque on a zero observation (zero gains: zero torque, the right shape; no rollout); the contact LQG reads
    the exoskeleton's sensors (a Reading), the others the joint-level Observation."""
    from sts_jax.report import figures

    assert registry.names() == ("PID", "LQR", "Hybrid", "TVLQR", "TVLQR-Hybrid", "LQI", "Phase-Hybrid", "Contact-LQG")
    assert registry.CONTROLLER_NAMES == tuple(n for n in registry.names() if registry.entry(n).paper)
    assert set(figures.LAW_COLORS) == set(registry.names())
    z6, z = jnp.zeros(6), jnp.zeros(())
    obs = Observation(z, jnp.asarray(0), z6, z6, z6, z6, jnp.full(6, 100.0), jnp.asarray(1e-3))
    pid = controllers.PIDParams(z6, z6, z6)
    lqr = controllers.LQRParams(jnp.zeros((6, 12)), z6)
    tv = controllers.TVLQRParams(jnp.zeros((2, 6, 12)), jnp.zeros((2, 6)))
    params = {
        "PID": pid,
        "LQR": lqr,
        "Hybrid": controllers.HybridParams(jnp.asarray(0.5), pid, lqr),
        "TVLQR": tv,
        "TVLQR-Hybrid": controllers.TVLQRHybridParams(jnp.asarray(0.5), pid, tv),
        "LQI": controllers.LQIParams(jnp.zeros((2, 6, 12)), jnp.zeros((2, 6, 6)), jnp.zeros((2, 6))),
        "Phase-Hybrid": controllers.PhaseHybridParams(
            jnp.full(3, 0.5), jnp.array([1.0, 2.0]), jnp.asarray(0.1), pid, lqr
        ),
        "Contact-LQG": lqg_law.LQGParams(
            jnp.zeros((2, 6, 24)),
            jnp.zeros((2, 18, 10)),
            jnp.zeros((2, 18, 18)),
            jnp.zeros((2, 18, 6)),
            jnp.zeros((2, 18)),
            jnp.zeros((2, 6)),
            jnp.zeros((2, 6)),
            jnp.zeros((10, 18)),
            jnp.ones(6),
        ),
    }
    reading = lqg_law.Reading(jnp.asarray(0), jnp.zeros(10), jnp.full(6, 100.0))
    for name in registry.names():
        e = registry.entry(name)
        assert e.description and "\n" not in e.description
        p = params[name]
        assert isinstance(p, e.params), name
        ctrl = e.factory()
        assert isinstance(ctrl, Controller) and ctrl is registry.get(name)
        tau, _ = ctrl.torque(p, ctrl.init(p), reading if e.observes == "sensors" else obs)
        np.testing.assert_array_equal(np.asarray(tau), np.zeros(6), err_msg=name)
    with pytest.raises(ValueError, match="already registered"):
        registry.register("PID", controllers.pid, "another PID", controllers.PIDParams)


def test_non_physical_plant_parameters_are_refused_or_flagged(mjx_scn):
    """Concrete values: a clear error where they enter. Traced (a sweep lane): flagged, J = +inf, zero grad."""
    scn, hybrid_gains = mjx_scn, _paper_hybrid(mjx_scn)
    bad = scn.plant_params._replace(height_scale=jnp.asarray(-1.0))
    with pytest.raises(ValueError, match="PlantParams.height_scale must be finite and > 0"):
        rollout_closed_loop(scn.sim, controllers.hybrid(), hybrid_gains, bad, scn.trajectory)

    def J(mass):
        p = scn.plant_params._replace(body_mass=mass)
        from sts_jax.loop.rollout import composite_cost

        return composite_cost(
            rollout_closed_loop(scn.sim, controllers.hybrid(), hybrid_gains, p, scn.trajectory), 1.0, 1e-6
        )

    J_nan, g_nan = jax.jit(jax.value_and_grad(J))(jnp.asarray(float("nan")))
    assert np.isinf(float(J_nan)) and float(g_nan) == 0.0
    assert np.isfinite(float(jax.jit(J)(jnp.asarray(75.0))))
    with pytest.raises(ValueError, match="LQR design failed"):
        L.design_lqr(
            L.linearize(scn.sim, scn.plant_params._replace(body_mass=jnp.asarray(-5.0)), scn.q_op),
            *presets.paper_lqr_weights(),
        )
    st = L.sampled_pd_stability(scn.sim, scn.plant_params, scn.q_op, jnp.full(6, 1e9), jnp.full(6, 22.0), 1e-3)
    assert not st.stable.any()  # Kp = 1e9 makes the 1 kHz loop unstable
