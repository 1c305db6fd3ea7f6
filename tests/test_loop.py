"""The loop's stages with known answers: control rate vs physics step, delay, encoder, motor, seeds.

The loop, not the backend, is under test here: every rollout runs on the closed-form planar backend (its
dynamics equal MJX's to ~1e-10, tests/test_planar.py), whose programs compile in a fraction of MJX's time."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers import linearize, presets
from sts_jax.controllers.pid_lqr import Controller, HybridParams
from sts_jax.loop import actuation, sensing
from sts_jax.loop.rollout import Loop, LoopParams, Trajectory, rollout_closed_loop
from sts_jax.plant import simulator
from sts_jax.plant.model import default_params, load

DT = 1e-3


@pytest.fixture(scope="module")
def human():
    plant = load("human_exo")
    return plant, simulator.make(plant, "planar"), default_params(plant)


def _hold_reference(q0, n, dt):
    t = jnp.arange(n) * dt
    q = jnp.broadcast_to(jnp.asarray(q0), (n, 6))
    return Trajectory(t, q, jnp.zeros((n, 6)), jnp.asarray(float(t[-1])))


def _recorder(fn):
    """A stateless controller emitting fn(obs) (N m)."""
    return Controller(lambda p: (), lambda p, s, obs: (fn(obs), s))


def _standing():
    return jnp.deg2rad(jnp.array([5.0, 5.0, 2.0, 5.0, 5.0, 2.0]))


def test_substeps_hold_the_command_and_sample_the_controller_at_the_control_rate(human):
    plant, _, params = human
    fine = simulator.make(plant, "planar", timestep=DT / 10)
    ref = _hold_reference(_standing(), 400, DT / 10)
    u_hold = linearize.holding_torque(fine, params, _standing())
    law = _recorder(lambda obs: u_hold + 5.0 * jnp.sin(obs.t * 20.0))  # a law of time only
    out10 = rollout_closed_loop(fine, law, (), params, ref, loop=Loop(physics_substeps=10))
    assert out10.q.shape == (40, 6)
    np.testing.assert_allclose(np.diff(np.asarray(out10.t)), DT, rtol=1e-9)  # one control sample per 1 ms
    # The same law sampled every 1 ms and held (zero-order hold) over 10 physics steps, written out.
    held = jnp.repeat(jnp.asarray(out10.tau), 10, axis=0)
    open_loop = _recorder(lambda obs: held[obs.step])
    out1 = rollout_closed_loop(fine, open_loop, (), params, ref)  # physics and "control" both at 10 kHz
    np.testing.assert_array_equal(np.asarray(out10.q), np.asarray(out1.q)[::10])
    np.testing.assert_array_equal(np.asarray(out10.effort), np.asarray(out1.effort))


def test_fine_physics_stays_close_to_the_1khz_loop(human):
    plant, sim, params = human
    scn = scenario.build(config.from_dict({"scenario": {"backend": "planar"}}))
    lin = linearize.linearize(sim, params, scn.q_op)
    gains = HybridParams(
        jnp.asarray(0.65), presets.paper_pid("hybrid_pid"), linearize.design_lqr(lin, *presets.paper_lqr_weights())
    )
    cfg10 = dataclasses.replace(scn.config, loop=dataclasses.replace(scn.config.loop, physics_substeps=10))
    scn10 = scenario.build(cfg10)
    assert scn10.sim.dt == pytest.approx(1e-4) and scn10.trajectory.q.shape == (40000, 6)
    from sts_jax.controllers import pid_lqr as controllers

    a = rollout_closed_loop(scn.sim, controllers.hybrid(), gains, params, scn.trajectory, decimation=1)
    b = rollout_closed_loop(scn10.sim, controllers.hybrid(), gains, params, scn10.trajectory, loop=scn10.loop)
    assert not bool(a.diverged) and not bool(b.diverged)
    assert np.max(np.abs(np.rad2deg(np.asarray(a.q) - np.asarray(b.q)))) < 1.0  # O(dt) Euler difference
    assert float(b.rmse_total) == pytest.approx(float(a.rmse_total), rel=0.05)


def test_exo_alone_presets_are_stable_at_10khz_and_not_at_1khz():
    base = config.load(scenario_dir() / "paper_exo.toml")
    short = {"scenario": {"hold_s": 0.0}}
    for hz, expect_diverged in ((1000.0, True), (10000.0, False)):
        cfg = dataclasses.replace(
            base,
            loop=dataclasses.replace(base.loop, control_hz=hz),
            scenario=dataclasses.replace(base.scenario, hold_s=short["scenario"]["hold_s"], backend="planar"),
        )
        scn = scenario.build(cfg)
        n = int(round(0.5 * hz))  # the first 0.5 s of the motion
        traj = Trajectory(
            scn.trajectory.t[:n], scn.trajectory.q[:n], scn.trajectory.qd[:n], scn.trajectory.t_motion_end
        )
        lin = linearize.linearize(scn.sim, scn.plant_params, scn.q_op)
        lqr = linearize.design_lqr(lin, *presets.paper_lqr_weights())
        from sts_jax.controllers import pid_lqr as controllers

        # one compile per rate for the three controllers (gains traced)
        run = jax.jit(
            lambda g, scn=scn, traj=traj: rollout_closed_loop(
                scn.sim, controllers.hybrid(), g, scn.plant_params, traj, loop=scn.loop
            )
        )
        for gains in (
            HybridParams(jnp.asarray(0.0), presets.paper_pid("pid"), lqr),
            HybridParams(jnp.asarray(1.0), presets.paper_pid("pid"), lqr),
            HybridParams(jnp.asarray(0.65), presets.paper_pid("hybrid_pid"), lqr),
        ):
            out = run(gains)
            assert bool(out.diverged) == expect_diverged, (hz, float(gains.alpha))
            if not expect_diverged:
                assert np.isfinite(np.asarray(out.q)).all() and float(np.rad2deg(out.rmse_total)) < 5.0


def scenario_dir():
    from sts_jax import job

    return job.config_dir()


def test_delay_shifts_a_torque_step_by_whole_samples(human):
    plant, sim, params = human
    ref = _hold_reference(_standing(), 60, DT)
    u = linearize.holding_torque(sim, params, _standing())
    step = _recorder(lambda obs: u + jnp.where(obs.step >= 20, 3.0, 0.0))
    base = rollout_closed_loop(sim, step, (), params, ref)
    delayed = jax.jit(  # one compile for every delay (traced)
        lambda k: rollout_closed_loop(
            sim, step, (), params, ref, loop=Loop(max_delay=5), loop_params=LoopParams(delay_steps=k)
        )
    )
    for k in (0, 1, 4):
        out = delayed(jnp.asarray(k))
        tau = np.asarray(out.tau)[:, 0]
        first = int(np.argmax(tau > float(u[0]) + 1.0))
        assert first == 20 + k
        np.testing.assert_array_equal(tau[20 + k :], np.asarray(base.tau)[20 : 60 - k, 0])


def test_quantisation_error_is_within_half_a_count():
    q = jnp.linspace(-2.0, 2.0, 10001)
    for counts in (4096.0, 16384.0):
        err = np.asarray(sensing.quantize(q, jnp.asarray(counts)) - q)
        assert np.max(np.abs(err)) <= 0.5 * 2 * np.pi / counts + 1e-15
        assert np.max(np.abs(err)) > 0.4 * 2 * np.pi / counts  # it does quantise
    np.testing.assert_array_equal(np.asarray(sensing.quantize(q, jnp.asarray(0.0))), np.asarray(q))


def _noisy_rollout(human, key, std=0.01):
    plant, sim, params = human
    ref = _hold_reference(_standing(), 50, DT)
    seen = _recorder(lambda obs: obs.q - obs.q_ref)  # emits the measurement error (rad) as "torque"
    zero_gain = sensing.ideal_params()._replace(noise_std_rad=jnp.full(6, std))
    # The plant is held by nothing and falls a little in 50 ms; what matters is what the controller saw.
    return rollout_closed_loop(
        sim, seen, (), params, ref, loop=Loop(sensing=sensing.ENCODER), loop_params=LoopParams(zero_gain), key=key
    )


def test_same_seed_same_noise_other_seed_other_noise(human):
    a = np.asarray(_noisy_rollout(human, jax.random.key(0)).tau)
    b = np.asarray(_noisy_rollout(human, jax.random.key(0)).tau)
    c = np.asarray(_noisy_rollout(human, jax.random.key(1)).tau)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-4
    assert 0.005 < np.std(a[:5]) < 0.02  # the noise the controller saw at the start has the stated size


def test_seed_from_the_config_reaches_the_loop():
    cfg = config.from_dict({"run": {"seed": 7}})
    assert jnp.array_equal(jax.random.key_data(scenario.build(cfg).key), jax.random.key_data(jax.random.key(7)))


def test_velocity_estimate_is_the_filtered_difference():
    p = sensing.ideal_params()._replace(estimate_velocity=jnp.asarray(1.0), velocity_cutoff_hz=jnp.full(6, 50.0))
    s = sensing.ENCODER.init(p, jnp.zeros(6), jnp.zeros(6))
    a = 1.0 - np.exp(-2 * np.pi * 50.0 * DT)
    v = 0.0
    for k in range(1, 30):  # a ramp of 1 rad/s
        q = jnp.full(6, k * DT)
        _, qd, s = sensing.ENCODER.measure(p, s, q, jnp.zeros(6), jax.random.key(0), jnp.asarray(DT))
        v = v + a * (1.0 - v)
        np.testing.assert_allclose(np.asarray(qd), v, rtol=1e-9)


def test_motor_lag_and_rate_limit_have_their_textbook_responses():
    m = actuation.MOTOR
    lim = jnp.full(6, 1e3)
    T = 0.0025
    p = actuation.ideal_params()._replace(time_constant_s=jnp.full(6, T))
    s = m.init(p, jnp.zeros(6))
    dt = 1e-4
    for _ in range(50):
        tau, s = m.apply(p, s, jnp.full(6, 10.0), lim, jnp.asarray(dt))
    np.testing.assert_allclose(np.asarray(tau), 10.0 * (1 - np.exp(-50 * dt / T)), rtol=1e-12)  # first order
    p = actuation.ideal_params()._replace(rate_limit_Nm_per_s=jnp.full(6, 1000.0))
    s = m.init(p, jnp.zeros(6))
    out = []
    for _ in range(15):
        tau, s = m.apply(p, s, jnp.full(6, 1.0), lim, jnp.asarray(dt))
        out.append(float(tau[0]))
    np.testing.assert_allclose(out[:9], 0.1 * np.arange(1, 10), rtol=1e-12)  # a 1000 N m/s ramp
    assert out[-1] == 1.0
    # Both: the rate limiter ramps on its own state and the lag follows it (the lag does not slow the ramp).
    p = actuation.ideal_params()._replace(rate_limit_Nm_per_s=jnp.full(6, 1000.0), time_constant_s=jnp.full(6, T))
    s = m.init(p, jnp.zeros(6))
    for _ in range(5):
        tau, s = m.apply(p, s, jnp.full(6, 1.0), lim, jnp.asarray(dt))
    np.testing.assert_allclose(np.asarray(s.u), 0.5, rtol=1e-12)
    assert 0.0 < float(tau[0]) < 0.5


def test_reflected_rotor_inertia_enters_the_mass_matrix(human):
    plant, sim, params = human
    q = _standing()
    mass_matrix = jax.jit(lambda pp: sim.mass_matrix(sim.prepare(pp), q))  # one compile, not op by op
    p = actuation.ideal_params()._replace(gear_ratio=jnp.full(6, 100.0), rotor_inertia_kgm2=jnp.full(6, 1.81e-5))
    arm = actuation.reflected_inertia(p)
    M0, M1 = np.asarray(mass_matrix(params)), np.asarray(mass_matrix(params._replace(armature=arm)))
    np.testing.assert_allclose(M1 - M0, np.diag(np.full(6, 0.181)), atol=1e-12)


@pytest.mark.parametrize(
    "section,key,value",
    [
        ("loop", "control_hz", 0.0),
        ("loop", "physics_substeps", 0),
        ("loop", "delay_samples", -1),
        ("sensing", "model", "camera"),
        ("sensing", "noise_std_deg", -0.1),
        ("sensing", "velocity_cutoff_hz", 0.0),
        ("actuation", "model", "hydraulic"),
        ("actuation", "time_constant_s", float("nan")),
        ("actuation", "gear_ratio", 0.0),
        ("realism", "delay_samples", [1.5]),
        ("realism", "alpha_step", 0.3),
        ("pid_tuning", "enabled", "yes"),
        ("hybrid", "pid_part", "mine"),
        ("scenario", "backend", "bullet"),
    ],
)
def test_config_errors_for_the_new_keys_name_the_key(section, key, value):
    with pytest.raises(config.ConfigError, match=rf"{section}\.{key}"):
        config.from_dict({section: {key: value}})
