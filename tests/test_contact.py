"""The contact plant (mjcf/human_exo_contact.xml): same bodies as the welded plant, feet on a floor and pelvis on
a seat, seat-off and falls from its forces, MJX against native MuJoCo, and gradients through contact.

Every rollout here is 1.5 s at 1 kHz through ONE compiled function (the ``run`` fixture: same shapes, same
statics), every cost through one more (``cost``) and every gradient through its forward mode (the mode the
contact study checks), so the module compiles a handful of programs in all.
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.config.errors import ConfigError
from sts_jax.controllers.pid_lqr import PIDParams, pid
from sts_jax.loop import contact_outcomes as co
from sts_jax.loop import metrics, outcomes
from sts_jax.loop.rollout import Trajectory, rollout_closed_loop, rollout_observed
from sts_jax.plant import anthropometry as anth
from sts_jax.plant import contact, model, simulator
from sts_jax.plant.contact import ContactSimulator
from sts_jax.plant.model import MJCFError
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning.gradient_check import check_gradient

N = 1500  # samples of every rollout (1 kHz)
SEATED = np.deg2rad([88.0, 98.0, 15.0] * 2)


def _a(x) -> jax.Array:
    """A float64 array that is never weakly typed (so every call of RUN hits one compile)."""
    return jnp.asarray(np.asarray(x, dtype=float))


def _gains(kp, kd, ki=0.0) -> PIDParams:
    return PIDParams(_a(np.broadcast_to(kp, 6)), _a(np.broadcast_to(ki, 6)), _a(np.broadcast_to(kd, 6)))


def _hold(q0, step=None) -> Trajectory:
    """Hold q0 (rad, (6,)), or step to ``step`` after the first sample."""
    q = np.broadcast_to(np.asarray(q0, float), (N, 6)).copy()
    if step is not None:
        q[1:] = step
    t = np.arange(N) * 1e-3
    return Trajectory(_a(t), _a(q), _a(np.zeros((N, 6))), _a(t[-1]))


@pytest.fixture(scope="module")
def world():
    plant = model.load("human_exo_contact")
    sim = simulator.make(plant)
    params = jax.tree.map(_a, model.default_params(plant))  # no weak types: one compile for every wearer
    return plant, sim, params, float(co.weight(sim, params))


@pytest.fixture(scope="module")
def run(world):
    """``run(gains, traj, params=nominal) -> (rollout, observations)``, compiled once."""
    _, sim, nominal, _ = world
    compiled = jax.jit(lambda gains, traj, params: rollout_observed(sim, pid(), gains, params, traj))
    return lambda gains, traj, params=nominal: compiled(gains, traj, params)


def _min_jerk(q0, q1, n: int, duration: float):
    s = np.linspace(0.0, 1.0, n)
    b, db = 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    return q0 + np.outer(b, q1 - q0), np.outer(db, q1 - q0)


@pytest.fixture(scope="module")
def rise():
    """A sit-to-stand the contact plant can do: lean forward until the CoM is over the feet (hip 105, knee 105,
    ankle 35 deg, 0.5 s), then stand up (0.9 s), minimum-jerk, then hold. (The shipped reference cannot be
    stood up on free feet: its CoM stays behind the heels until t = 1.59 s while its hips rise from about
    0.5 s.)"""
    seated, lean, stand = (np.deg2rad(np.array(x * 2, float)) for x in ([88, 98, 15], [105, 105, 35], [2, 3, 1]))
    q1, d1 = _min_jerk(seated, lean, 500, 0.5)
    q2, d2 = _min_jerk(lean, stand, 900, 0.9)
    q = np.vstack([q1, q2, np.tile(stand, (N - 1400, 1))])
    qd = np.vstack([d1, d2, np.zeros((N - 1400, 6))])
    t = np.arange(N) * 1e-3
    return Trajectory(_a(t), _a(q), _a(qd), _a(t[-1]))


PAPER_PID = _gains([120.0, 150.0, 80.0] * 2, [18.0, 22.0, 12.0] * 2, [8.5, 10.2, 5.4] * 2)
RISE_PD = _gains(1500.0, 10.0)


def _summary(world, roll, obs):
    return co.summary(np.asarray(roll.t), jax.tree.map(np.asarray, obs), world[3], bool(roll.diverged))


# ---- the model ------------------------------------------------------------------------------------------


def test_contact_plant_has_the_welded_plants_bodies():
    welded, contact = model.load("human_exo"), model.load("human_exo_contact")
    assert contact.mj_model.body_mass.sum() == pytest.approx(welded.mj_model.body_mass.sum(), rel=1e-14)
    assert contact.mj_model.body_mass.sum() == pytest.approx(78.582, abs=1e-9)
    assert (contact.nominal_mass, contact.nominal_height) == (welded.nominal_mass, welded.nominal_height)
    # Every named part (wearer segment, exo link) has the same mass and principal inertia in both files.
    names = [welded.mj_model.body(b).name for b in range(welded.mj_model.nbody)]
    for name in (n for n in names if n.startswith(("human_", "exo_"))):
        w, c = welded.mj_model.body(name), contact.mj_model.body(name)
        assert c.mass[0] == w.mass[0], name
        np.testing.assert_array_equal(c.inertia, w.inertia, err_msg=name)
    # The merged pelvis is both half-pelvises: its flexion-axis inertia about its CoM is their sum's.
    for params in (model.default_params(welded), _scaled(welded)):
        bw, bc = model.body_properties(welded, params), model.body_properties(contact, params)
        assert float(jnp.sum(bc.mass)) == pytest.approx(float(jnp.sum(bw.mass)) + _welded_feet(welded, params))


def _welded_feet(plant, params) -> float:
    """Mass of the welded plant's feet (fixed bodies: not among its simulated ones)."""
    return float(model.plant_mass(plant, params)) - float(jnp.sum(model.body_properties(plant, params).mass))


def _scaled(plant) -> model.PlantParams:
    p = model.default_params(plant)
    rng = np.random.default_rng(3)
    return p._replace(
        body_mass=_a(88.0),
        height_scale=_a(1.07),
        segment_mass_scale=_a(rng.uniform(0.9, 1.1, 8)),
        side_mass_scale=_a([1.04, 0.97]),
        segment_length_scale=_a(rng.uniform(0.95, 1.05, 8)),
        segment_com_scale=_a(rng.uniform(0.95, 1.05, 8)),
    )


@pytest.mark.parametrize("scaled", [False, True])
def test_plant_params_move_the_com_as_on_the_welded_plant(world, scaled):
    """The whole-plant CoM at a pose, from the contact plant's own bodies (merged pelvis, moving feet), equals
    the welded plant's (outcomes.com_path), for nominal and for scaled wearers: PlantParams apply alike."""
    plant, sim, _, _ = world
    welded = model.load("human_exo")
    params = jax.tree.map(_a, _scaled(welded) if scaled else model.default_params(welded))
    poses = np.stack([SEATED, np.zeros(6), np.deg2rad([40.0, 60.0, 10.0] * 2)])
    expected = outcomes.com_path(welded, params, poses)

    @jax.jit
    def com(params, q):
        mx = sim.prepare(params)
        d = mjx.com_pos(mx, mjx.kinematics(mx, mjx.make_data(mx).replace(qpos=sim.base_pose(mx, q))))
        return d.subtree_com[0]

    got = np.stack([np.asarray(com(params, _a(q))) for q in poses])
    np.testing.assert_allclose(got[:, [0, 2]], expected[:, [0, 2]], atol=1e-12)
    assert float(model.plant_mass(plant, params)) == pytest.approx(float(model.plant_mass(welded, params)), rel=1e-14)


def test_joint_map_allows_only_the_floating_base(tmp_path):
    plant = model.load("human_exo_contact")
    np.testing.assert_array_equal(plant.joints.qpos, np.arange(3, 9))
    np.testing.assert_array_equal(model.base_qpos(plant.mj_model), [0, 1, 2])
    assert plant.floating_base and not model.load("human_exo").floating_base
    assert model.base_qpos(model.load("human_exo").mj_model) is None
    broken = tmp_path / "half_base.xml"
    broken.write_text(model.mjcf_path("human_exo_contact").read_text().replace('name="base_z"', 'name="lift"'))
    with pytest.raises(MJCFError, match="floating base joint 'base_z'"):
        model.load(str(broken))


def test_planar_backend_refuses_the_contact_plant():
    with pytest.raises(ValueError, match="cannot simulate the contact plant") as err:
        simulator.make(model.load("human_exo_contact"), "planar")
    assert "\n" not in str(err.value)


def test_scenario_designs_on_welded_and_simulates_on_contact():
    scn = scenario.build(config.from_dict({"scenario": {"contact": True}}))
    assert isinstance(scn.rollout_sim, ContactSimulator) and scn.rollout_sim.plant.name == "human_exo_contact"
    assert not isinstance(scn.sim, ContactSimulator) and scn.plant.name == "human_exo"
    assert tuning.Evaluator(scn, pid()).static.sim is scn.rollout_sim
    assert scenario.build().contact_sim is None
    for bad in ({"contact": True, "model": "exo"}, {"contact": True, "backend": "planar"}):
        with pytest.raises(ConfigError, match="scenario.contact"):
            config.from_dict({"scenario": bad})
    with pytest.raises(NotImplementedError, match="welded plant"):
        scn.rollout_sim.holding_torque(scn.rollout_sim.nominal, jnp.zeros(6))
    with pytest.raises(ValueError, match="no observe"):  # the welded plant has nothing to observe
        rollout_observed(scn.sim, pid(), PAPER_PID, scn.plant_params, scn.trajectory)


# ---- seated and standing ----------------------------------------------------------------------------------


def test_seat_carries_the_seated_weight(world, run):
    plant, sim, params, W = world
    roll, obs = run(_gains(0.0, 0.0), _hold(SEATED))
    seat, feet = np.asarray(obs.seat_normal_N), np.asarray(obs.foot_normal_N).sum(-1)
    assert (seat[0] + feet[0]) / W == pytest.approx(1.0, abs=0.01)  # at t = 0
    assert seat[0] > 0.85 * W and feet[0] > 0.05 * W  # the seat takes most of it, the feet the rest
    np.testing.assert_allclose((seat + feet) / W, 1.0, atol=0.01)  # and keeps doing so, unassisted
    assert np.all(np.asarray(obs.other_floor_N) == 0.0)
    s = _summary(world, roll, obs)
    assert np.isnan(s["seat_off_s"]) and not s["fell"] and not s["stood"]
    # The seat follows the wearer: a shorter wearer's pelvis rests on it too (no start inside the seat).
    short = params._replace(height_scale=_a(0.94))
    roll_s, obs_s = run(_gains(0.0, 0.0), _hold(SEATED), short)
    W_s = float(co.weight(sim, short))
    assert float(obs_s.seat_normal_N[0] + obs_s.foot_normal_N[0].sum()) / W_s == pytest.approx(1.0, abs=0.01)
    assert float(jnp.max(obs_s.seat_normal_N)) < 1.2 * W_s


def test_seat_force_goes_to_zero_after_seat_off(world, run, rise):
    _, _, _, W = world
    roll, obs = run(RISE_PD, rise)
    s = _summary(world, roll, obs)
    t, seat = np.asarray(roll.t), np.asarray(obs.seat_normal_N)
    assert 0.55 < s["seat_off_s"] < 0.85  # the wearer leaves the seat at the end of the lean
    assert np.all(seat[t < 0.3] > 0.5 * W)  # after it carried most of the weight
    assert np.all(seat[t >= s["seat_off_s"]] < co.SEAT_OFF_FRACTION * W)  # and does not come back to it
    after = (t >= s["seat_off_s"]) & (t < s["seat_off_s"] + co.SEAT_OFF_HOLD_S)
    feet = np.asarray(obs.foot_normal_N).sum(-1)
    assert np.median(feet[after]) > 0.9 * W  # the feet take the weight once the seat lets go
    assert not s["reseated"] and s["min_com_margin_m"] > 0.0
    # A single sample of zero seat force while the pelvis still rests on the seat is not seat-off.
    flicker = jax.tree.map(np.asarray, obs)._replace(seat_normal_N=np.where(t < 0.3, 500.0, 0.0))
    flicker.seat_normal_N[200] = 0.0
    assert float(co.outcome(t, flicker, W).seat_off_s) == pytest.approx(0.3)
    # At a standing pose the seat carries nothing from the start: seat-off at t = 0.
    roll, obs = run(_gains(1000.0, 5.0), _hold(np.zeros(6)))
    assert float(jnp.max(obs.seat_normal_N)) == 0.0 and _summary(world, roll, obs)["seat_off_s"] == 0.0


def test_a_stiff_pd_holds_a_standing_wearer(world, run):
    roll, obs = run(_gains(1000.0, 5.0), _hold(np.zeros(6)))
    s = _summary(world, roll, obs)
    assert s["stood"] and not s["fell"] and not s["diverged"]
    assert np.all(np.asarray(obs.foot_normal_N) > 0.4 * world[3])  # both feet stay loaded
    assert abs(np.rad2deg(float(obs.base_pitch_rad[-1]))) < 3.0
    assert s["min_com_margin_m"] > 0.03


def test_zero_torque_falls(world, run):
    """Standing with no torque, the wearer folds up (and lands on the seat); leaning back past the heels,
    held rigid, he topples backwards (the feet lift, the CoM leaves the support, the trunk meets the floor)."""
    roll, obs = run(_gains(0.0, 0.0), _hold(np.zeros(6)))
    s = _summary(world, roll, obs)
    assert s["fell"] and not s["stood"] and s["reseated"]
    lean = np.deg2rad([0.0, 0.0, -8.0] * 2)
    roll, obs = run(_gains(1000.0, 5.0), _hold(lean))
    s = _summary(world, roll, obs)
    assert s["fell"] and s["foot_lift"] and s["com_outside"] and s["body_on_floor"]
    assert 0.05 < s["fall_s"] < 1.0
    assert float(co.contact_cost(roll, obs, world[3], 1.0, 1e-6)) == np.inf


def test_fall_criterion_on_synthetic_records():
    """Each criterion fires on records made to trip it, and only after its stated time."""
    W, T = 100.0, 1000
    t = np.arange(T) * 1e-3
    base = dict(
        seat_normal_N=np.where(t < 0.2, 90.0, 0.0),
        foot_normal_N=np.full((T, 2), 50.0),
        foot_tangential_N=np.zeros((T, 2)),
        foot_cop_x_m=np.zeros((T, 2)),
        cop_x_m=np.zeros(T),
        other_floor_N=np.zeros(T),
        com_m=np.tile([0.05, 1.0], (T, 1)),
        support_m=np.tile([-0.05, 0.2], (T, 1)),
        base_pitch_rad=np.zeros(T),
    )
    obs = co.ContactObservation(**base)
    ok = co.outcome(t, obs, W)
    assert float(ok.seat_off_s) == pytest.approx(0.2) and bool(ok.stood) and not bool(ok.fell)
    lift = base["foot_normal_N"].copy()
    lift[500:590, 0] = 0.0  # 90 ms: not yet a fall
    assert not bool(co.outcome(t, obs._replace(foot_normal_N=lift), W).fell)
    lift[500:620, 0] = 0.0  # 120 ms: a fall, once lifted for more than 0.1 s (101 samples: at t = 0.6 s)
    o = co.outcome(t, obs._replace(foot_normal_N=lift), W)
    assert bool(o.fell) and bool(o.foot_lift) and float(o.fall_s) == pytest.approx(0.6)
    lift_before = base["foot_normal_N"].copy()
    lift_before[:190, 0] = 0.0  # a lifted foot while seated is no fall
    assert not bool(co.outcome(t, obs._replace(foot_normal_N=lift_before), W).fell)
    com = base["com_m"].copy()
    com[300:550, 0] = 0.25  # ahead of the toes for 250 ms
    assert bool(co.outcome(t, obs._replace(com_m=com), W).com_outside)
    assert bool(co.outcome(t, obs._replace(other_floor_N=np.where(t > 0.7, 5.0, 0.0)), W).body_on_floor)
    assert bool(co.outcome(t, obs._replace(base_pitch_rad=np.where(t > 0.7, -0.6, 0.0)), W).pitch_out)
    assert bool(co.outcome(t, obs, W, diverged=True).fell)
    back = np.where((t < 0.2) | (t > 0.6), 90.0, 0.0)
    o = co.outcome(t, obs._replace(seat_normal_N=back), W)
    assert bool(o.reseated) and not bool(o.stood) and not bool(o.fell)


# ---- MJX against native MuJoCo -------------------------------------------------------------------------


def test_contact_forces_match_native_mujoco(world):
    """Contact normal forces of the MJX backend (its unrolled Newton iterations) and of native mj_forward /
    mj_contactForce (solver run to convergence) on the same model and state: equal to 1e-6 N (they agree to
    ~1e-11 N), for states 50 steps into a rollout (warm start included) and for a cold, disturbed one."""
    plant, sim, _, _ = world
    m, mx = copy.deepcopy(plant.sim_model), sim.nominal
    m.opt.iterations, m.opt.ls_iterations = 100, 50
    tau = _a([10.0, -20.0, 5.0, 10.0, -20.0, 5.0])

    @jax.jit
    def state(q, kick):
        d = sim.init(mx, q, jnp.zeros(6))
        d = jax.lax.fori_loop(0, 50, lambda _, d: sim.step(mx, d, tau), d)
        cold = jnp.where(kick[0] != 0, 0.0, d.qacc_warmstart)  # a kicked state also starts the solver cold
        d = d.replace(qvel=d.qvel + kick, ctrl=d.ctrl + 5.0 * kick[3:], qacc_warmstart=cold)
        return d, contact.forward(mx, d, sim.solver_iterations)

    kick = np.random.default_rng(0).normal(0.0, 0.05, m.nv)
    for q, k in ((SEATED, np.zeros(m.nv)), (np.zeros(6), np.zeros(m.nv)), (SEATED, kick)):
        d, dj = state(_a(q), _a(k))
        nd = mujoco.MjData(m)
        nd.qpos, nd.qvel, nd.ctrl = np.asarray(d.qpos), np.asarray(d.qvel), np.asarray(d.ctrl)
        nd.qacc_warmstart = np.asarray(d.qacc_warmstart)
        mujoco.mj_forward(m, nd)
        native, f = {}, np.zeros(6)
        for i in range(nd.ncon):
            mujoco.mj_contactForce(m, nd, i, f)
            native[frozenset((nd.contact[i].geom1, nd.contact[i].geom2))] = f[0]
        c, efc = dj._impl.contact, np.asarray(dj._impl.efc_force)
        ours = {
            frozenset(np.asarray(c.geom[i]).tolist()): efc[int(c.efc_address[i]) : int(c.efc_address[i]) + 4].sum()
            for i in range(c.dist.shape[0])
        }
        assert len(native) >= 4 and sum(native.values()) > 100.0
        for pair, fn in ours.items():
            assert abs(fn - native.get(pair, 0.0)) < 1e-6, (pair, fn, native.get(pair))
        np.testing.assert_allclose(np.asarray(dj.qacc), nd.qacc, atol=1e-9)


def _native_contacts(m: mujoco.MjModel, d: mujoco.MjData) -> dict[frozenset, tuple[float, float]]:
    """Per active contact pair of a native state: (normal force N, penetration m)."""
    out, f = {}, np.zeros(6)
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, f)
        out[frozenset((int(d.contact[i].geom1), int(d.contact[i].geom2)))] = (f[0], -d.contact[i].dist)
    return out


def test_shipped_file_loaded_natively_is_the_simulated_plant(world):
    """The shipped MJCF as anyone opens it (``mujoco.MjModel.from_xml_path``, no package code) and the package's
    simulator: seated and standing, the same contact normal forces and penetrations per pair from the same state
    (1e-9 relative), and a second of a stiff standing PD hold (Kp 1000 N m/rad, Kd 5 N m s/rad) stepped by
    native ``mj_step`` and by the MJX backend stays up in both, on the same trajectory to 1e-9 rad."""
    plant, sim, params, W = world
    m = mujoco.MjModel.from_xml_path(str(model.mjcf_path("human_exo_contact")))
    np.testing.assert_array_equal(m.body_invweight0, plant.sim_model.body_invweight0)
    assert (m.opt.iterations, m.opt.tolerance) == (sim.solver_iterations, 0.0)
    mx, j, n = sim.prepare(params), sim.joints, 1000
    kp, kd = 1000.0, 5.0

    @jax.jit
    def hold(q):
        d0 = sim.init(mx, q, jnp.zeros(6))

        def step(d, _):
            tau = kp * (q - d.qpos[j.qpos] * j.sign) - kd * d.qvel[j.qvel] * j.sign
            d1 = sim.step(mx, d, tau)
            return d1, d1.qpos

        return d0, jax.lax.scan(step, d0, None, length=n)[1]

    for q in (_a(SEATED), _a(np.zeros(6))):
        d0, qpos = hold(q)
        nd = mujoco.MjData(m)
        nd.qpos, nd.qvel, nd.qacc_warmstart = np.asarray(d0.qpos), np.asarray(d0.qvel), np.asarray(d0.qacc_warmstart)
        mujoco.mj_forward(m, nd)
        native = _native_contacts(m, nd)
        c, efc = d0._impl.contact, np.asarray(d0._impl.efc_force)
        for i in range(c.dist.shape[0]):
            pair, a = frozenset(np.asarray(c.geom[i]).tolist()), int(c.efc_address[i])
            depth = max(-float(c.dist[i]), 0.0)  # MJX lists every pair; native only those in contact
            fn = efc[a : a + 4].sum() if a >= 0 and depth > 0 else 0.0
            want = native.get(pair, (0.0, 0.0))
            assert fn == pytest.approx(want[0], rel=1e-9, abs=1e-9), pair
            assert depth == pytest.approx(want[1], rel=1e-9, abs=1e-12), pair
        # The contacts carry the weight (standing with no torque yet: 0.97 x, the body starting to sink).
        assert 0.95 * W < sum(f for f, _ in native.values()) < 1.01 * W
        assert 0.0 < max(p for _, p in native.values()) < 2e-3  # penetration under 2 mm
        ours = np.asarray(qpos)
        for k in range(n):
            qn = nd.qpos[j.qpos] * j.sign
            nd.ctrl[j.actuator] = (kp * (np.asarray(q) - qn) - kd * nd.qvel[j.qvel] * j.sign) * j.sign
            mujoco.mj_step(m, nd)
            assert np.abs(nd.qpos - ours[k]).max() < 1e-9, k
        base_z = sim.contacts.base[1]
        assert abs(nd.qpos[base_z] - float(d0.qpos[base_z])) < 3e-3  # stands (seated: stays seated)
        assert float(np.abs(nd.qpos[j.qpos] * j.sign - np.asarray(q)).max()) < np.deg2rad(1.0)


# ---- gradients through contact -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cost(world):
    """J = w1 RMSE + w2 effort (paper Eq. 5, w1 = 1/rad, w2 = 1e-6) against a factor on a PD's gains, without
    the +inf of a fall (so finite differences can see where it goes)."""
    _, sim, params, _ = world

    @jax.jit
    def J(theta, traj, base):
        gains = base._replace(kp=base.kp * theta[0], kd=base.kd * theta[0])
        roll = rollout_closed_loop(sim, pid(), gains, params, traj)
        return metrics.composite_index(roll.rmse_total, roll.effort, 1.0, 1e-6)

    return J


def test_gradient_matches_central_differences_in_persistent_contact(cost):
    """A standing hold with a 1 deg step: both feet stay down, J and dJ/d(gain factor) are finite and the
    forward-mode gradient (through the unrolled solver) equals central differences."""
    hold, base = _hold(np.zeros(6), np.deg2rad([1.0, 1.0, 0.5] * 2)), _gains(1000.0, 5.0)
    chk = check_gradient(lambda th: cost(th, hold, base), _a([1.0]), mode="forward")
    assert np.isfinite(chk.value) and np.all(np.isfinite(chk.ad)) and chk.ad[0] != 0.0
    assert chk.reliable, chk.reason
    assert chk.rel_error[0] < 1e-6


def test_gradient_where_contacts_make_and_break_is_flagged(cost, rise):
    """Where contacts make and break the gradient is not to be trusted, and the check says so. Seated, a 10 deg
    dorsiflexion step with Kd dt / I_foot = 2.3 makes the lifted foot slap the floor: the gradient blows up
    (~1e37 against a J of 0.15). Through seat-off it stays finite but the differences do not converge."""
    seated = _hold(SEATED, SEATED + np.deg2rad([0.0, 0.0, 10.0] * 2))
    slap = check_gradient(lambda th: cost(th, seated, _gains(300.0, 40.0)), _a([1.0]), mode="forward")
    assert not slap.reliable and slap.reason.startswith("gradient unreliable") and "blew up" in slap.reason
    calm = check_gradient(lambda th: cost(th, seated, _gains(300.0, 20.0)), _a([1.0]), mode="forward")
    assert calm.reliable, calm.reason  # the same step, damped within the foot's bound: the foot stays down
    seat_off = check_gradient(lambda th: cost(th, rise, RISE_PD), _a([1.0]), mode="forward")
    assert not seat_off.reliable and "do not converge" in seat_off.reason


def test_gradient_check_flags_nan():
    chk = check_gradient(lambda th: jnp.sqrt(th[0] - 1.0), _a([1.0]))  # d/dx sqrt at 0: inf
    assert not chk.reliable and "not finite" in chk.reason
    ok = check_gradient(lambda th: jnp.sum(th**3), _a([0.5, 2.0]))
    assert ok.reliable and np.allclose(ok.ad, [0.75, 12.0])


def test_seat_geometry_is_the_seated_pose():
    """The shipped file's seat top lies SEAT_BELOW_HIP under the hip at the seated pose, and its keyframe puts
    the heels and toes on the floor and the pelvis spheres on the seat."""
    m = model.load("human_exo_contact").mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("seated").id)
    mujoco.mj_forward(m, d)
    seat_top = m.geom("seat").pos[2] + m.geom("seat").size[2]
    hip_z = d.xanchor[m.joint("hip_r").id][2]
    assert hip_z - seat_top == pytest.approx(0.08, abs=1e-8)  # the MJCF's 9 digits
    for name in ("heel_r", "toe_r", "heel_l", "toe_l"):
        g = m.geom(name).id
        assert d.geom_xpos[g][2] - m.geom_size[g][0] == pytest.approx(0.0, abs=1e-8)
    for name in ("pelvis_back", "pelvis_front", "thigh_pad_r", "thigh_pad_l"):
        g = m.geom(name).id
        assert d.geom_xpos[g][2] - m.geom_size[g][0] == pytest.approx(seat_top, abs=1e-8)
    np.testing.assert_allclose(np.rad2deg(d.qpos[3:6]), [anth.SEATED_POSE_DEG[j] for j in ("hip", "knee", "ankle")])


def test_init_starts_at_rest_with_the_feet_still(world):
    """init's base velocity keeps the feet still when the joints move (the stance constraint, to first order)."""
    _, sim, params, _ = world
    mx = sim.prepare(params)
    d = jax.jit(sim.init)(mx, _a(SEATED), _a([0.3, -0.2, 0.1, 0.3, -0.2, 0.1]))
    foot = sim.contacts.foot_bodies
    omega, v_com = np.asarray(d.cvel[foot, :3]), np.asarray(d.cvel[foot, 3:])  # at the subtree CoM
    v_ankle = v_com - np.cross(omega, np.asarray(d.subtree_com[0] - d.xpos[foot]))
    np.testing.assert_allclose(omega, 0.0, atol=1e-9)
    np.testing.assert_allclose(v_ankle, 0.0, atol=1e-9)
    assert float(jnp.abs(d.qvel[sim.contacts.base]).max()) > 0.01  # the base does move


def test_linearized_step_matches_central_differences(world):
    """ContactSimulator.linearize (jacfwd of one step, floating base and contacts included), through
    linearize_along at two samples, equals central differences of the step itself, A and B: a standing state
    from init at zero torque (its warm start is the solution of its own forward pass, the case where jacfwd of
    the step alone loses the contacts' part) and the same state pushed by 20 N m at the knees."""
    _, sim, params, _ = world
    mx = sim.prepare(params)
    d = jax.jit(sim.init)(mx, _a(np.deg2rad([10.0, 15.0, 5.0] * 2)), _a(np.zeros(6)))
    taus = _a(np.stack([np.zeros(6), [0.0, 20.0, 0.0, 0.0, 20.0, 0.0]]))
    x0 = jnp.concatenate([d.qpos, d.qvel])
    As, Bs = jax.jit(sim.linearize_along)(mx, d, jnp.stack([x0, x0]), jnp.stack([d.qacc_warmstart] * 2), taus)
    nq = mx.nq

    def f(z):
        x, u = z[: 2 * nq], z[2 * nq :]
        out = sim.step(mx, d.replace(qpos=x[:nq], qvel=x[nq:]), u)
        return jnp.concatenate([out.qpos, out.qvel])

    # Steps: 1e-5 in the state; 1e-3 N m in the torque (a torque step of 1e-5 N m or less can stay inside the
    # solver's line-search acceptance threshold, and the step then returns its warm start: no difference).
    h = jnp.concatenate([jnp.full(2 * nq, 1e-5), jnp.full(6, 1e-3)])
    E = jnp.diag(h)
    z0s = jnp.concatenate([jnp.stack([x0, x0]), taus], axis=1)
    fd = jax.jit(jax.vmap(lambda z0: jax.vmap(lambda e, hi: (f(z0 + e) - f(z0 - e)) / (2 * hi))(E, h).T))
    for A, B, J in zip(np.asarray(As), np.asarray(Bs), np.asarray(fd(z0s)), strict=True):
        A_fd, B_fd = J[:, : 2 * nq], J[:, 2 * nq :]
        assert np.abs(A_fd - np.eye(2 * nq)).max() > 1.0  # the contacts do act on the velocities
        np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-4 * np.abs(A_fd - np.eye(2 * nq)).max())
        np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-4 * np.abs(B_fd).max())


def test_base_from_heels_is_the_legs_kinematics(world):
    """The base position from the measured joints and pitch with the heels held where they were: exact at
    the heels' own state, and from a seated state's heels it finds a standing state's base (which lies 0.3 m
    higher) to within the feet's settling into the floor."""
    _, sim, params, _ = world
    mx = sim.prepare(params)
    init = jax.jit(sim.init)
    seated = init(mx, _a(np.deg2rad([88.0, 98.0, 15.0] * 2)), _a(np.zeros(6)))
    standing = init(mx, _a(np.deg2rad([2.0, 3.0, 1.0] * 2)), _a(np.zeros(6)))
    base = np.asarray(sim.contacts.base[:2])
    heels = jax.jit(sim.heel_points)(mx, seated.qpos)
    find = jax.jit(sim.base_from_heels)
    np.testing.assert_allclose(np.asarray(find(mx, seated.qpos, heels)), np.asarray(seated.qpos)[base], atol=1e-12)
    true = np.asarray(standing.qpos)[base]
    assert true[1] - float(seated.qpos[base[1]]) > 0.2
    np.testing.assert_allclose(np.asarray(find(mx, standing.qpos, heels)), true, rtol=0, atol=2e-3)
