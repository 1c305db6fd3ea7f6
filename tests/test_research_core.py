"""Research features shared by the experiments: left/right asymmetry, partial wearer effort, batches of cases,
phase-scheduled alpha and the sit-to-stand outcome metrics (each checked against an independent computation
or an exact identity)."""

import dataclasses

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers import linearize
from sts_jax.controllers import phase_hybrid as phase_alpha
from sts_jax.controllers import pid_lqr as controllers
from sts_jax.loop import outcomes
from sts_jax.loop import wearer as wearer_mod
from sts_jax.loop.rollout import Trajectory, rollout_closed_loop
from sts_jax.plant import model, simulator
from sts_jax.tuning import descent
from sts_jax.tuning import evaluator as tuning

N = 400  # samples of the short rollouts (0.4 s)


@pytest.fixture(scope="module")
def paper_scn():
    cfg = config.load("tuning/paper.toml")
    cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, backend="planar"))
    scn = scenario.build(cfg)
    f = scn.trajectory
    return dataclasses.replace(scn, trajectory=Trajectory(f.t[:N], f.q[:N], f.qd[:N], f.t_motion_end))


@pytest.fixture(scope="module")
def hybrid_gains(paper_scn):
    lin = paper_scn.linearization()
    lqr = linearize.design_lqr(lin, *paper_scn.presets.lqr_weights)
    return tuning.as_hybrid(0.65, paper_scn.presets.hybrid_pid, lqr)


# ---- left/right asymmetry ----------------------------------------------------------------------------


def test_side_mass_scale_moves_mass_between_sides_and_keeps_the_total():
    plant = model.load("human_exo")
    p0 = model.default_params(plant)
    p = p0._replace(side_mass_scale=jnp.array([1.1, 0.9]))
    assert float(model.plant_mass(plant, p)) == pytest.approx(float(model.plant_mass(plant, p0)), rel=1e-12)
    heavier = p0._replace(side_mass_scale=jnp.array([1.2, 1.0]))
    exo = sum(
        plant.mj_model.body_mass[b]
        for b in range(plant.mj_model.nbody)
        if not (mujoco.mj_id2name(plant.mj_model, mujoco.mjtObj.mjOBJ_BODY, b) or "").startswith("human_")
    )
    wearer_half = (float(model.plant_mass(plant, p0)) - exo) / 2
    assert float(model.plant_mass(plant, heavier)) == pytest.approx(
        float(model.plant_mass(plant, p0)) + 0.2 * wearer_half, rel=1e-9
    )
    q = jnp.array([1.0, 1.3, 0.2, 1.0, 1.3, 0.2])
    for backend in ("mjx", "planar"):
        sim = simulator.make(plant, backend)
        hold = jax.jit(lambda p, sim=sim: linearize.holding_torque(sim, p, q))  # compiled, not op by op
        tau0, tau = np.asarray(hold(p0)), np.asarray(hold(heavier))
        np.testing.assert_allclose(tau[3:], tau0[3:], rtol=1e-12)  # the left chain is unchanged
        # The right chain's wearer gravity torque grows by 20 %; its exo share does not.
        assert np.all(np.abs(tau[:3]) > np.abs(tau0[:3]))
        assert np.all(np.abs(tau[:3]) < 1.2 * np.abs(tau0[:3]) + 1e-9)


def test_side_mass_scale_must_be_positive():
    plant = model.load("human_exo")
    with pytest.raises(ValueError, match="side_mass_scale"):
        model.check_params(model.default_params(plant)._replace(side_mass_scale=jnp.array([1.0, 0.0])))


# ---- inverse dynamics and partial wearer effort ---------------------------------------------------------


def test_inverse_dynamics_matches_native_mujoco():
    plant = model.load("human_exo")
    sim = simulator.make(plant, "mjx")
    params = model.default_params(plant)
    rng = np.random.default_rng(3)
    m = plant.sim_model
    d = mujoco.MjData(m)
    j = plant.joints
    inverse = jax.jit(lambda q, qd, qdd: linearize.inverse_dynamics(sim, params, q, qd, qdd))  # one compile
    for _ in range(5):
        q, qd, qdd = rng.uniform(0.1, 1.2, 6), rng.normal(0, 1, 6), rng.normal(0, 5, 6)
        tau = np.asarray(inverse(q, qd, qdd))
        d.qpos[j.qpos], d.qvel[j.qvel], d.qacc[j.qvel] = q * j.sign, qd * j.sign, qdd * j.sign
        mujoco.mj_inverse(m, d)
        native = d.qfrc_inverse[j.qvel] * j.sign / m.actuator_gear[j.actuator, 0]
        np.testing.assert_allclose(tau, native, rtol=1e-9, atol=1e-9)


def test_wearer_fraction_zero_is_todays_plant_exactly(paper_scn, hybrid_gains):
    cfg = paper_scn.config
    assert cfg.wearer.effort_fraction == 0.0 and scenario.build(cfg).trajectory.tau_wearer is None
    sim, pp = paper_scn.sim, paper_scn.plant_params
    ref = paper_scn.trajectory
    a = rollout_closed_loop(sim, controllers.hybrid(), hybrid_gains, pp, ref)
    zeros = ref._replace(tau_wearer=jnp.zeros_like(ref.q))
    b = rollout_closed_loop(sim, controllers.hybrid(), hybrid_gains, pp, zeros)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_a_wearer_who_does_all_the_work_follows_the_reference_without_the_exo(paper_scn):
    """f = 1 and no exoskeleton torque: the wearer's inverse-dynamics torque alone reproduces the motion
    (open loop, so the error stays small only over a short horizon); f = 0 and no torque: the wearer falls."""
    sim, pp, ref = paper_scn.sim, paper_scn.plant_params, paper_scn.trajectory
    qdd = jnp.asarray(paper_scn.reference.qdd[:N])
    zero_ctrl = controllers.Controller(lambda p: (), lambda p, s, obs: (jnp.zeros(6), s))
    tau_w = wearer_mod.wearer_torque(sim, pp, ref.q, ref.qd, qdd, 1.0)
    helped = rollout_closed_loop(sim, zero_ctrl, (), pp, ref._replace(tau_wearer=tau_w))
    passive = rollout_closed_loop(sim, zero_ctrl, (), pp, ref)
    err_helped = np.abs(np.asarray(helped.q) - np.asarray(ref.q)).max()
    err_passive = np.abs(np.asarray(passive.q) - np.asarray(ref.q)).max()
    assert not bool(helped.diverged) and err_helped < np.deg2rad(1.0)
    assert err_passive > 20 * err_helped
    assert float(helped.effort) == 0.0  # the wearer's torque is not the exoskeleton's effort


def test_wearer_torque_is_the_fraction_of_inverse_dynamics_and_the_exo_holds_the_rest(paper_scn):
    cfg = dataclasses.replace(
        paper_scn.config, wearer=dataclasses.replace(paper_scn.config.wearer, effort_fraction=0.4)
    )
    scn = scenario.build(cfg)
    ref = scn.reference
    inverse = jax.jit(lambda q, qd, qdd: linearize.inverse_dynamics(scn.sim, scn.plant_params, q, qd, qdd))
    tau_id = inverse(ref.q[:50], ref.qd[:50], ref.qdd[:50])
    np.testing.assert_allclose(np.asarray(scn.trajectory.tau_wearer)[:50], 0.4 * np.asarray(tau_id), rtol=1e-12)
    full = linearize.linearize(scn.sim, scn.plant_params, scn.q_op)
    np.testing.assert_allclose(np.asarray(scn.linearization().u_op), 0.6 * np.asarray(full.u_op), rtol=1e-12)
    with pytest.raises(config.ConfigError, match="wearer.effort_fraction"):
        config.from_dict({"wearer": {"effort_fraction": 1.5}})


def test_case_batches_equal_separate_rollouts(paper_scn, hybrid_gains):
    plant = paper_scn.plant
    heavy = paper_scn.plant_params._replace(body_mass=jnp.asarray(95.0), side_mass_scale=jnp.array([1.1, 0.9]))
    ev = tuning.Evaluator(paper_scn, controllers.hybrid(), chunk=2)
    batch = tuning.stack(
        [tuning.Case(hybrid_gains, plant=paper_scn.plant_params), tuning.Case(hybrid_gains, plant=heavy)]
    )
    costs = ev.costs(batch)
    one = jax.jit(  # one compile for both wearers (traced)
        lambda pp: rollout_closed_loop(paper_scn.sim, controllers.hybrid(), hybrid_gains, pp, paper_scn.trajectory)
    )
    for i, pp in enumerate((paper_scn.plant_params, heavy)):
        r = one(pp)
        assert costs.rmse_total[i] == pytest.approx(float(r.rmse_total), rel=1e-12)
    assert costs.rmse_total[0] != pytest.approx(costs.rmse_total[1], rel=1e-6)
    assert model.plant_mass(plant, heavy) > model.plant_mass(plant, paper_scn.plant_params)


# ---- phase-scheduled alpha ------------------------------------------------------------------------------


def test_equal_phase_alphas_equal_the_single_alpha_bit_for_bit(paper_scn, hybrid_gains):
    p = phase_alpha.from_hybrid(hybrid_gains, 0.65, paper_scn.reference.phase_times, 0.05)
    sim, pp, ref = paper_scn.sim, paper_scn.plant_params, paper_scn.trajectory
    a = rollout_closed_loop(sim, controllers.hybrid(), hybrid_gains, pp, ref)
    b = rollout_closed_loop(sim, phase_alpha.phase_hybrid(), p, pp, ref)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_phase_schedule_switches_smoothly_at_the_boundaries(hybrid_gains):
    p = phase_alpha.from_hybrid(hybrid_gains, jnp.array([0.2, 0.6, 0.9]), (1.0, 2.0), 0.05)
    a = np.asarray(phase_alpha.alpha_at(p, jnp.array([0.0, 1.0, 1.5, 2.0, 3.5])))
    np.testing.assert_allclose(a, [0.2, 0.4, 0.6, 0.75, 0.9], atol=1e-4)  # 10 blend times from a boundary: 5e-5
    with pytest.raises(ValueError, match="blend"):
        phase_alpha.from_hybrid(hybrid_gains, 0.5, (1.0, 2.0), 0.0)


def test_phase_alpha_gradient_descent_improves_on_the_single_alpha(paper_scn, hybrid_gains):
    """On the first 0.4 s with a switch at 0.2 s and the next at 2 s, the third alpha has (numerically) no
    effect on J, and tuning the phase alphas lowers J below the single alpha's."""
    p0 = phase_alpha.from_hybrid(hybrid_gains, 0.65, (0.2, 2.0), 0.05)
    ev = tuning.Evaluator(paper_scn, phase_alpha.phase_hybrid(), chunk=1)
    theta0 = jnp.full((1, 3), jnp.log(0.65 / 0.35))
    path = descent.gradient_descent(ev, phase_alpha.with_logits, theta0, 1.0, 0.0, 0.3, 6, extra=p0)[0]
    assert path.J[path.best_index] < path.J[0]

    def J(theta):
        r = ev.rollout(phase_alpha.with_logits(theta, p0))
        return r.rmse_total

    g = np.asarray(jax.grad(J)(theta0[0]))
    assert np.all(np.isfinite(g)) and abs(g[0]) > 0 and abs(g[2]) < 1e-9 * abs(g[0])


# ---- outcome metrics -------------------------------------------------------------------------------------


def test_centre_of_mass_matches_native_mujoco_on_the_detailed_model():
    """The CoM from MJX kinematics of the fused model plus the welded feet equals MuJoCo's own subtree CoM
    of the detailed model (every named body) at random poses."""
    plant = model.load("human_exo")
    params = model.default_params(plant)
    m = plant.mj_model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    q = rng.uniform(0.0, 1.5, (4, 6))
    com, hip = (np.asarray(x) for x in outcomes._com_and_hip(plant, params, jnp.asarray(q)))
    j = plant.joints
    for k in range(len(q)):
        d.qpos[j.qpos] = q[k] * j.sign
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        np.testing.assert_allclose(com[k], d.subtree_com[0], atol=1e-10)
        hips = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hip_{s}") for s in ("r", "l")]
        np.testing.assert_allclose(hip[k], d.xanchor[hips].mean(axis=0), atol=1e-10)


def test_outcomes_of_a_synthetic_record():
    plant = model.load("human_exo")
    params = model.default_params(plant)
    ref = scenario.build().reference
    t, q = ref.t, ref.q
    qd = np.gradient(q, t, axis=0)
    tau = np.ones_like(q)
    o = outcomes.outcomes(plant, params, t, q, qd, tau, q, ref.t_motion_end)
    # The record is the reference itself: no seat-off delay, equal margins.
    assert o["seat_off_delay_s"] == 0.0 and 0.0 < o["seat_off_s"] < ref.t_motion_end
    assert o["com_margin_min_m"] == o["com_margin_min_ref_m"]
    motion = t <= ref.t_motion_end + 1e-9
    power = qd[motion].sum(axis=1)  # tau = 1 N m on every joint
    assert o["peak_power_W"] == pytest.approx(np.abs(power).max())
    assert o["rms_power_W"] == pytest.approx(np.sqrt(np.mean(power**2)))
    heel, toe = o["base_of_support_m"]
    assert toe - heel == pytest.approx(0.2594 * 1.75 / 1.75, rel=0.01)  # de Leva's foot (HEEL-TTIP) at 1.75 m
    assert o["com_rise_m"] > 0.2  # the body stands up
