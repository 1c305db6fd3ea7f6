"""The closed-form planar backend against MJX (the reference) and native MuJoCo: dynamics, Euler stepping with
implicit damping, closed-loop rollouts and their gradients, and the models it refuses."""

import copy
import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from sts_jax import reference
from sts_jax.controllers import linearize as L
from sts_jax.controllers import pid_lqr as C
from sts_jax.controllers import presets
from sts_jax.loop.rollout import Trajectory, composite_cost, rollout_closed_loop
from sts_jax.plant import simulator
from sts_jax.plant.mjx import MjxSimulator
from sts_jax.plant.model import default_params, load
from sts_jax.plant.planar import PlanarSimulator, PlanarState, check_model

W1, W2 = 1.0, 1e-6
N_STATES = 24
ROLLOUT_STEPS = {"human_exo": 4000, "exo": 4000}
GRAD_STEPS = {"human_exo": 500, "exo": 500}
# The paper's gains are for the worn exoskeleton: on the 3.6 kg exo alone (joint inertias down to 0.003 kg m^2)
# they are unstable at the 1 ms step and every rollout falls (+inf cost, zero gradient); a tenth of them is stable.
GAIN_SCALE = {"human_exo": 1.0, "exo": 0.1}


def _rel(a, b) -> float:
    """Max abs difference relative to the reference's largest entry."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.fixture(scope="module", params=["human_exo", "exo"])
def sims(request):
    plant = load(request.param)
    return plant, simulator.make(plant, "mjx"), simulator.make(plant, "planar")


def _param_sets(plant):
    nominal = default_params(plant)
    other = nominal._replace(
        body_mass=jnp.asarray(95.0),
        height_scale=jnp.asarray(1.1),
        joint_damping=jnp.full(6, 2.0),
        armature=jnp.full(6, 0.05),
    )
    strong = functools.partial(jax.tree.map, lambda x: jnp.asarray(np.asarray(x)))  # no weak types: one compile
    return {"nominal": strong(nominal), "95kg_1.1h_damped": strong(other)}


def _random_states(plant, n=N_STATES, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = plant.joint_range[:, 0], plant.joint_range[:, 1]
    q = lo + (hi - lo) * rng.uniform(0.05, 0.95, (n, 6))
    qd = rng.normal(0.0, 3.0, (n, 6))
    limit = np.asarray(default_params(plant).torque_limit)
    tau = limit * rng.uniform(-1.2, 1.2, (n, 6))  # some beyond the motor limits: both clamp the control
    return jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau)


@functools.partial(jax.jit, static_argnums=0)
def _batched(sim, params, q, qd, tau):
    """q'', M(q), holding torque and one step at a batch of states: one compile per simulator, whatever the
    parameter set (traced)."""

    def one(q, qd, tau):
        model = sim.prepare(params)
        q1, qd1 = sim.joint_state(sim.step(model, sim.init(model, q, qd), tau))
        return (
            sim.forward_dynamics(model, q, qd, tau),
            sim.mass_matrix(model, q),
            sim.holding_torque(model, q),
            q1,
            qd1,
        )

    return jax.vmap(one)(q, qd, tau)


def test_make_selects_the_planar_backend(sims):
    plant, mjx_sim, planar = sims
    assert "planar" in simulator.BACKENDS
    assert isinstance(planar, PlanarSimulator) and isinstance(mjx_sim, MjxSimulator)
    assert planar.dt == mjx_sim.dt == plant.dt
    assert simulator.make(plant, "planar", timestep=0.002).dt == 0.002


@pytest.mark.parametrize("which", ["nominal", "95kg_1.1h_damped"])
def test_dynamics_match_mjx(sims, which):
    """q'' (forward dynamics), M(q), holding torques and one Euler step at random states and torques."""
    plant, mjx_sim, planar = sims
    params = _param_sets(plant)[which]
    q, qd, tau = _random_states(plant)
    ref = _batched(mjx_sim, params, q, qd, tau)
    out = _batched(planar, params, q, qd, tau)
    for label, a, b in zip(("qacc", "mass matrix", "holding torque", "q after step", "qd after step"), out, ref):
        assert _rel(a, b) < 1e-10, label
        # also per state (a large state must not hide a wrong small one)
        for i in range(N_STATES):
            assert _rel(a[i], b[i]) < 1e-10, (label, i)


@pytest.mark.parametrize("model", ["human_exo", "exo"])
def test_step_is_mujoco_euler_with_implicit_damping(model):
    """Against native ``mj_step``: (M + dt D) a = tau - bias - D q', q' += dt a, q += dt q' (the new q')."""
    plant = load(model)
    j = plant.joints
    m = copy.copy(plant.sim_model)
    m.dof_damping[:] = 5.0
    m.dof_armature[:] = 0.05
    params = default_params(plant)._replace(joint_damping=jnp.full(6, 5.0), armature=jnp.full(6, 0.05))
    sim = simulator.make(plant, "planar")
    model_ = sim.prepare(params)
    rng = np.random.default_rng(1)
    q, qd, tau = rng.uniform(-0.5, 0.5, 6), rng.normal(size=6), rng.normal(size=6) * 20.0
    d = mujoco.MjData(m)
    d.qpos[j.qpos], d.qvel[j.qvel], d.ctrl[j.actuator] = q * j.sign, qd * j.sign, tau * j.sign
    step = jax.jit(lambda s: sim.step(model_, s, jnp.asarray(tau)))
    fwd = jax.jit(lambda q, qd: sim.forward_dynamics(model_, q, qd, jnp.asarray(tau)))
    s = sim.init(model_, jnp.asarray(q), jnp.asarray(qd))
    q_exp, qd_exp = jnp.asarray(q), jnp.asarray(qd)
    for _ in range(200):
        mujoco.mj_step(m, d)
        s = step(s)
        qd_exp = qd_exp + sim.dt * fwd(q_exp, qd_exp)  # explicit damping: what MuJoCo's Euler does not do
        q_exp = q_exp + sim.dt * qd_exp
    q_mj, qd_mj = d.qpos[j.qpos] * j.sign, d.qvel[j.qvel] * j.sign
    assert _rel(s.q, q_mj) < 1e-10 and _rel(s.qd, qd_mj) < 1e-10
    assert np.abs(np.asarray(q_exp) - q_mj).max() > 1e-5  # the implicit damping term is not negligible


def _hybrid_gains(mjx_sim, params):
    """The paper's Hybrid presets: PID gains, LQR from the MJX linearisation at the final pose, alpha 0.65."""
    lin = L.linearize(mjx_sim, params, _reference(None).q[-1])
    lqr = L.design_lqr(lin, *presets.paper_lqr_weights())
    pid = presets.paper_pid("hybrid_pid")
    k = GAIN_SCALE[mjx_sim.plant.name]
    return C.HybridParams(
        jnp.asarray(presets.PAPER_ALPHA), C.PIDParams(pid.kp * k, pid.ki * k, pid.kd * k), lqr._replace(K=lqr.K * k)
    )


def _reference(n):
    full = Trajectory.from_reference(reference.load())
    return Trajectory(full.t[:n], full.q[:n], full.qd[:n], full.t_motion_end)


def test_closed_loop_rollout_matches_mjx(sims):
    plant, mjx_sim, planar = sims
    params = default_params(plant)
    ref = _reference(ROLLOUT_STEPS[plant.name])
    gains = _hybrid_gains(mjx_sim, params)
    assert float(gains.alpha) == 0.65
    outs = [
        jax.jit(lambda cp, s=s: rollout_closed_loop(s, C.hybrid(), cp, params, ref))(gains) for s in (mjx_sim, planar)
    ]
    ref_out, out = outs
    assert out.q.shape == (ROLLOUT_STEPS[plant.name], 6)
    assert not bool(ref_out.diverged) and not bool(out.diverged)
    dq = float(jnp.max(jnp.abs(out.q - ref_out.q)))
    print(f"\n{plant.name}: {out.q.shape[0]}-step rollout, max |q_planar - q_mjx| = {dq:.2e} rad")
    assert dq < 1e-9
    assert float(jnp.max(jnp.abs(out.qd - ref_out.qd))) < 1e-7
    np.testing.assert_allclose(float(composite_cost(out, W1, W2)), float(composite_cost(ref_out, W1, W2)), rtol=1e-9)


@pytest.fixture(scope="module")
def default_sims():
    """The default plant's simulators (not parametrised over the exo alone: its rollouts are checked against
    MJX's above, and the gradient runs through the same tree code)."""
    plant = load("human_exo")
    return plant, simulator.make(plant, "mjx"), simulator.make(plant, "planar")


def test_alpha_gradient_matches_mjx(default_sims):
    """d J / d alpha through a 0.5 s closed-loop rollout: reverse mode on both backends, forward mode on planar."""
    plant, mjx_sim, planar = default_sims
    params = default_params(plant)
    ref = _reference(GRAD_STEPS[plant.name])
    gains = _hybrid_gains(mjx_sim, params)

    def cost(sim):
        return lambda a: composite_cost(
            rollout_closed_loop(sim, C.hybrid(), gains._replace(alpha=a), params, ref), W1, W2
        )

    g_mjx, g_planar = (float(jax.jit(jax.grad(cost(s)))(jnp.asarray(0.65))) for s in (mjx_sim, planar))
    assert g_mjx != 0.0 and np.isfinite(g_planar)
    rel = abs(g_planar - g_mjx) / abs(g_mjx)
    print(f"\n{plant.name}: dJ/dalpha mjx {g_mjx:.12e}, planar {g_planar:.12e}, relative difference {rel:.1e}")
    assert rel < 1e-8
    # forward mode through the same rollout
    _, t_planar = jax.jit(lambda a: jax.jvp(cost(planar), (a,), (jnp.ones(()),)))(jnp.asarray(0.65))
    assert abs(float(t_planar) - g_mjx) / abs(g_mjx) < 1e-8


def test_linearisation_and_plant_parameter_gradients_match_mjx(sims):
    """jacfwd (linearize) and reverse-mode gradients w.r.t. plant parameters through the planar model."""
    plant, mjx_sim, planar = sims
    params = _param_sets(plant)["95kg_1.1h_damped"]
    q_op = jnp.asarray(np.deg2rad([40.0, 50.0, 10.0, 40.0, 50.0, 10.0]))
    lin_m, lin_p = L.linearize(mjx_sim, params, q_op), L.linearize(planar, params, q_op)
    assert _rel(lin_p.A, lin_m.A) < 1e-9 and _rel(lin_p.B, lin_m.B) < 1e-9
    assert _rel(lin_p.u_op, lin_m.u_op) < 1e-10
    q, qd, tau = (x[0] for x in _random_states(plant))

    def energy(sim):
        def f(p):
            model = sim.prepare(p)
            s = sim.joint_state(sim.step(model, sim.init(model, q, qd), tau))
            return jnp.sum(s[1] ** 2) + jnp.sum(sim.holding_torque(model, q))

        return f

    g_p = jax.jit(jax.grad(energy(planar)))(params)
    # MJX's apply_params scales body_pos with a scatter-multiply over repeated indices, which JAX cannot
    # differentiate (either mode): its reference gradient holds height_scale fixed, which is then checked against
    # central differences of the MJX value.
    fields = ("body_mass", "segment_mass_scale", "joint_damping", "armature")
    sub0 = {f: getattr(params, f) for f in fields}
    g_m = jax.jit(jax.grad(lambda sub: energy(mjx_sim)(params._replace(**sub))))(sub0)
    for field in fields:
        a, b = np.asarray(getattr(g_p, field)), np.asarray(g_m[field])
        if plant.has_wearer or field in ("joint_damping", "armature"):
            assert _rel(a, b) < 1e-9, field
        else:
            np.testing.assert_array_equal(a, 0.0)  # the exo alone has no wearer
            np.testing.assert_array_equal(b, 0.0)
    f_mjx, h = jax.jit(energy(mjx_sim)), 1e-5
    fd = (
        float(f_mjx(params._replace(height_scale=params.height_scale + h)))
        - float(f_mjx(params._replace(height_scale=params.height_scale - h)))
    ) / (2 * h)
    if plant.has_wearer:
        assert abs(float(g_p.height_scale) - fd) / abs(fd) < 1e-6
    else:
        assert float(g_p.height_scale) == 0.0 and fd == 0.0


def test_one_compile_for_a_population_of_wearers():
    plant = load("human_exo")
    planar, mjx_sim = simulator.make(plant, "planar"), simulator.make(plant, "mjx")
    base = default_params(plant)
    masses, heights = jnp.array([55.0, 75.0, 95.0, 110.0]), jnp.array([0.9, 1.0, 1.05, 1.15])
    q, qd, tau = (x[:4] for x in _random_states(plant, 4, seed=3))
    traces = 0

    def qacc(sim, count):
        def f(mass, height, q, qd, tau):
            nonlocal traces
            traces += count
            model = sim.prepare(base._replace(body_mass=mass, height_scale=height))
            return sim.forward_dynamics(model, q, qd, tau)

        return jax.jit(jax.vmap(f))

    a = qacc(planar, 1)(masses, heights, q, qd, tau)
    b = qacc(mjx_sim, 0)(masses, heights, q, qd, tau)
    assert traces == 1
    assert _rel(a, b) < 1e-10


TREE_XML = """
<mujoco model="planar_tree">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.002" gravity="1.5 -9.81 -3.0" integrator="Euler"><flag contact="disable"/></option>
  <worldbody>
    <body name="a" pos="0.1 0.2 0.3" quat="0.9238795 0 0 0.3826834">
      <joint name="hip_r" axis="0 0 1" pos="0.05 0.02 0.1"/>
      <inertial pos="0.1 0.3 0.02" mass="2" diaginertia="0.1 0.12 0.05"/>
      <body name="b" pos="0 0.5 0">
        <joint name="knee_r" axis="0 0 -1" ref="0.3" damping="0.4"/>
        <inertial pos="0 0.2 0" mass="1.5" diaginertia="0.03 0.04 0.02"/>
        <body name="b_welded" pos="0.1 0.1 0.05" quat="0.7071068 0 0 0.7071068">
          <inertial pos="0.05 0 0.01" mass="0.5" diaginertia="0.01 0.012 0.008"/>
        </body>
      </body>
      <body name="c" pos="0.2 0 0">
        <joint name="ankle_r" axis="0 0 1" pos="0 0.1 0"/>
        <inertial pos="0.1 0 0" mass="0.8" diaginertia="0.01 0.02 0.015"/>
      </body>
    </body>
    <body name="d" pos="-0.3 0 0">
      <joint name="hip_l" axis="0 0 -1"/>
      <inertial pos="0 -0.2 0" mass="1" diaginertia="0.02 0.02 0.01"/>
      <body name="e" pos="0 -0.4 0.1" quat="0.9659258 0 0 -0.2588190">
        <joint name="knee_l" axis="0 0 1" ref="-0.2" armature="0.01"/>
        <inertial pos="0 -0.15 0" mass="0.7" diaginertia="0.01 0.01 0.005"/>
        <body name="f" pos="0 -0.3 0">
          <joint name="ankle_l" axis="0 0 1"/>
          <inertial pos="0.02 -0.05 0" mass="0.3" diaginertia="0.002 0.002 0.001"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_r" joint="hip_r" gear="2" ctrlrange="-10 10"/>
    <motor name="knee_r" joint="knee_r"/>
    <motor name="ankle_r" joint="ankle_r" ctrlrange="-5 5"/>
    <motor name="hip_l" joint="hip_l" gear="-1.5" ctrlrange="-8 8"/>
    <motor name="knee_l" joint="knee_l" ctrlrange="-8 8"/>
    <motor name="ankle_l" joint="ankle_l" ctrlrange="-3 3"/>
  </actuator>
</mujoco>
"""


def test_a_branched_tree_about_z_with_offsets_matches_mjx_and_native(tmp_path):
    """Not the shipped chains: a branch, a welded child, anchors off the origin, rotated frames, ``ref`` (qpos0),
    mixed axis signs and gears, an uncontrolled motor range, hinges along z and gravity partly along them."""
    path = tmp_path / "tree.xml"
    path.write_text(TREE_XML)
    plant = load(str(path))
    j = plant.joints
    planar, mjx_sim = simulator.make(plant, "planar"), simulator.make(plant, "mjx")
    np.testing.assert_allclose(np.abs(planar.tree.axis), [0.0, 0.0, 1.0], atol=1e-12)
    params = default_params(plant)
    params = params._replace(
        torque_limit=jnp.where(plant.sim_model.actuator_ctrllimited[j.actuator], params.torque_limit, 0.0)
    )
    rng = np.random.default_rng(2)
    q, qd = jnp.asarray(rng.uniform(-1, 1, (N_STATES, 6))), jnp.asarray(rng.normal(0, 2, (N_STATES, 6)))
    tau = jnp.asarray(rng.uniform(-12, 12, (N_STATES, 6)))
    for a, b in zip(_batched(planar, params, q, qd, tau), _batched(mjx_sim, params, q, qd, tau)):
        assert _rel(a, b) < 1e-10
    # native MuJoCo, 100 Euler steps (damping on knee_r: implicit)
    m = plant.sim_model
    d = mujoco.MjData(m)
    d.qpos[j.qpos], d.qvel[j.qvel], d.ctrl[j.actuator] = q[0] * j.sign, qd[0] * j.sign, tau[0] * j.sign
    model_ = planar.prepare(params)
    s = PlanarState(q[0], qd[0])
    step = jax.jit(lambda s: planar.step(model_, s, tau[0]))
    for _ in range(100):
        mujoco.mj_step(m, d)
        s = step(s)
    assert _rel(s.q, d.qpos[j.qpos] * j.sign) < 1e-10 and _rel(s.qd, d.qvel[j.qvel] * j.sign) < 1e-10


def _two_link(
    joint2: str = 'type="hinge" axis="0 1 0"',
    integrator: str = "Euler",
    extra: str = "",
    geom: str = 'contype="0" conaffinity="0"',
    motor2: bool = True,
) -> mujoco.MjModel:
    xml = f"""
    <mujoco>
      <option integrator="{integrator}"><flag contact="enable"/></option>
      <worldbody>
        <geom name="floor" type="plane" size="1 1 0.1" {geom}/>
        <body name="a" pos="0 0 1">
          <joint name="j1" type="hinge" axis="0 1 0"/>
          <geom name="ga" size="0.05" mass="1" {geom}/>
          <body name="b" pos="0 0 -0.5">
            <joint name="j2" {joint2}/>
            <geom name="gb" size="0.05" mass="1" {geom}/>
          </body>
        </body>
      </worldbody>
      {extra}
      <actuator><motor joint="j1"/>{'<motor joint="j2"/>' if motor2 else ""}</actuator>
    </mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def test_a_planar_two_link_is_accepted():
    tree = check_model(_two_link())
    assert list(tree.dof) == [0, 1] and list(tree.parent) == [-1, 0]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"joint2": 'type="slide" axis="0 0 1"'}, "'j2' is a slide joint"),
        ({"joint2": 'type="ball"', "motor2": False}, "'j2' is a ball joint"),
        ({"joint2": 'type="hinge" axis="1 0 0"'}, "hinge axes are not parallel"),
        ({"integrator": "RK4"}, "integrator mjINT_RK4"),
        ({"geom": 'contype="1" conaffinity="1"'}, "can collide"),
        ({"extra": '<equality><joint joint1="j1" joint2="j2"/></equality>'}, "equality constraint"),
        ({"joint2": 'type="hinge" axis="0 1 0" limited="true" range="-1 1"'}, "enforced range"),
        ({"joint2": 'type="hinge" axis="0 1 0" stiffness="10"'}, "springs"),
        ({"joint2": 'type="hinge" axis="0 1 0" frictionloss="0.5"'}, "dry friction"),
    ],
)
def test_models_it_cannot_represent_are_refused(kwargs, message):
    with pytest.raises(ValueError, match="planar backend cannot represent this model") as err:
        check_model(_two_link(**kwargs))
    assert message in str(err.value)


def test_make_refuses_a_plant_with_a_hinge_about_x():
    plant = load("human_exo")
    m = copy.copy(plant.sim_model)
    knee = plant.joints.qvel[plant.joints.index("knee_r")]
    m.jnt_axis[m.dof_jntid[knee]] = [1.0, 0.0, 0.0]
    odd = dataclasses.replace(plant, sim_model=m)
    with pytest.raises(ValueError, match="hinge axes are not parallel: joint 'knee_r'"):
        simulator.make(odd, "planar")
    with pytest.raises(ValueError, match="unknown simulator backend"):
        simulator.make(plant, "planer")
