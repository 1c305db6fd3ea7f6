"""Foundation checks: the MJCF models against the link table and de Leva, and MJX against native MuJoCo."""

import copy
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from sts_jax.plant import anthropometry as anth
from sts_jax.plant import mjcf_build
from sts_jax.plant.mjx import apply_params
from sts_jax.plant.model import JOINTS, MJCF_REQUIREMENTS, SEGMENTS, MJCFError, default_params, load, mjcf_path

SEATED_DEG = {"hip": 88.0, "knee": 98.0, "ankle": 15.0}


@pytest.fixture(scope="module", params=["exo", "human_exo"])
def plant(request):
    return load(request.param)


@pytest.fixture(scope="module")
def human():
    return load("human_exo")


def _body(m, name):
    return m.body(name).id


def test_committed_mjcf_equals_generator(tmp_path):
    mjcf_build.main(["--out", str(tmp_path)])
    repo = Path(mjcf_build.MJCF_DIR)
    for name in mjcf_build.MODELS:
        assert (tmp_path / f"{name}.xml").read_text() == (repo / f"{name}.xml").read_text(), (
            f"mjcf/{name}.xml is stale: run `python -m sts_jax.plant.mjcf_build`"
        )


@pytest.mark.parametrize("model", ["exo", "human_exo"])
def test_exo_links_match_link_table(model):
    m = load(model).mj_model
    for link in anth.EXO_LINKS:
        sides = ["_r", "_l"] if (link.bilateral or model == "human_exo") else [""]
        share = 0.5 if (model == "human_exo" and not link.bilateral) else 1.0
        for s in sides:
            b = _body(m, link.name + s)
            assert m.body_mass[b] == pytest.approx(share * link.mass, abs=1e-6), link.name + s
            np.testing.assert_allclose(m.body_ipos[b], link.com, atol=1e-6, err_msg=link.name + s)
            # inertia: the documented solid box at rho = 2700 with the listed mass
            dims = anth.exo_box_dimensions(link)
            assert np.prod(dims) * anth.RHO_ALUMINIUM_6061 == pytest.approx(link.mass, rel=1e-9)
            np.testing.assert_allclose(m.body_inertia[b], anth.box_inertia(share * link.mass, dims), rtol=1e-6)
    exo_bodies = [b for b in range(m.nbody) if m.body(b).name.startswith("exo_")]
    assert m.body_mass[exo_bodies].sum() == pytest.approx(3.582, abs=1e-6)


def test_exo_link_lengths_are_the_tables():
    plant = load("exo")
    m, d = plant.mj_model, mujoco.MjData(plant.mj_model)
    mujoco.mj_forward(m, d)  # standing pose: joints stacked vertically
    z = {n: d.xanchor[m.joint(n).id][2] for n in ("hip_r", "knee_r", "ankle_r")}
    assert z["hip_r"] - z["knee_r"] == pytest.approx(0.395, abs=1e-9)
    assert z["knee_r"] - z["ankle_r"] == pytest.approx(0.330, abs=1e-9)
    assert np.all(m.dof_damping == 0) and m.nv == 6


def test_wearer_segments_are_de_leva(human):
    m = human.mj_model
    for part in anth.sagittal_parts():
        for s in ("r", "l"):
            b = _body(m, f"human_{part.segment}_{s}")
            expected = part.share * anth.DE_LEVA_MALE[part.segment].mass_fraction * 75.0
            assert m.body_mass[b] == pytest.approx(expected, rel=1e-9)
            cx, cz = part.com()
            np.testing.assert_allclose(m.body_ipos[b], [cx, 0.0, cz], atol=1e-9)
    wearer = [b for b in range(m.nbody) if m.body(b).name.startswith("human_")]
    assert m.body_mass[wearer].sum() == pytest.approx(75.0, abs=1e-9)
    assert m.body_mass.sum() == pytest.approx(75.0 + 3.582, abs=1e-6)  # plant mass: 78.582 kg
    # segment lengths: de Leva scaled to 1.75 m
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    z = {n: d.xanchor[m.joint(n).id][2] for n in ("ankle_r", "knee_r", "hip_r")}
    assert z["knee_r"] - z["ankle_r"] == pytest.approx(0.4340 * 1.75 / 1.741, rel=1e-9)
    assert z["hip_r"] - z["knee_r"] == pytest.approx(0.4222 * 1.75 / 1.741, rel=1e-9)


def _random_states(plant, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.5, 1.8, size=(n, 6))
    qd = rng.uniform(-3.0, 3.0, size=(n, 6))
    tau = rng.uniform(-100.0, 100.0, size=(n, 6))
    return q, qd, tau


def test_mjx_forward_matches_native(plant):
    """The fused MJX model with parameters applied against native MuJoCo on the detailed MJCF."""
    m, j = plant.mj_model, plant.joints
    mx = apply_params(plant, default_params(plant))
    d = mujoco.MjData(m)
    forward = jax.jit(mjx.forward)
    q, qd, tau = _random_states(plant, 50, seed=0)
    dx = mjx.make_data(mx)
    for i in range(50):
        d.qpos[j.qpos], d.qvel[j.qvel], d.ctrl[j.actuator] = q[i], qd[i], tau[i]
        mujoco.mj_forward(m, d)
        out = forward(mx, dx.replace(qpos=jnp.asarray(d.qpos), qvel=jnp.asarray(d.qvel), ctrl=jnp.asarray(d.ctrl)))
        np.testing.assert_allclose(np.asarray(out.qacc), d.qacc, rtol=1e-6, atol=1e-6 * np.abs(d.qacc).max())


def _seated(plant):
    return plant.joints.from_degrees([SEATED_DEG[n.split("_")[0]] for n in JOINTS])


def _holding_torques_native(plant):
    m, j = plant.mj_model, plant.joints
    d = mujoco.MjData(m)
    d.qpos[j.qpos] = _seated(plant)
    mujoco.mj_forward(m, d)
    d.qacc[:] = 0.0
    mujoco.mj_inverse(m, d)
    return d.qfrc_inverse[j.qvel].copy()


def test_seated_gravity_torques_are_physiological(human):
    tau = _holding_torques_native(human)
    per_kg = tau / 75.0
    print("\nseated gravity-holding torques per side (N m):", dict(zip(JOINTS[:3], tau[:3].round(2))))
    print("per body mass (N m/kg):", dict(zip(JOINTS[:3], per_kg[:3].round(3))))
    hip, knee, ankle = tau[:3]
    np.testing.assert_allclose(tau[:3], tau[3:], rtol=1e-12)  # bilateral symmetry
    # The wearer's upper-body CoM is behind the knee and the ankle: the knee must extend (negative) and the
    # ankle must dorsiflex (positive, pulling the shank forward); the trunk (leaning 5 deg forward at
    # hip 88 / knee 98 / ankle 15) needs a small hip extension torque.
    assert knee < 0 and 0.5 <= -knee / 75.0 <= 2.0
    assert ankle > 0 and 0.3 <= ankle / 75.0 <= 2.0
    assert hip < 0 and -hip / 75.0 < 0.5
    # within the motors' limits
    lim = human.mj_model.actuator_ctrlrange[human.joints.actuator, 1]
    assert np.all(np.abs(tau) < lim)


def test_flexion_positive_geometry(human):
    """Positive qpos flexes: seated, the hip is behind and below the knee, the knee ahead of the ankle."""
    m, j = human.mj_model, human.joints
    d = mujoco.MjData(m)
    d.qpos[j.qpos] = _seated(human)
    mujoco.mj_forward(m, d)
    hip, knee, ankle = (d.xanchor[m.joint(n).id] for n in ("hip_r", "knee_r", "ankle_r"))
    assert knee[0] > ankle[0] + 0.05  # dorsiflexed shank leans forward
    assert hip[0] < knee[0] - 0.3  # thigh points back from the knee (near horizontal)
    assert abs(hip[2] - knee[2]) < 0.1
    assert 0.45 < hip[2] < 0.65  # a chair-height hip


def test_mjx_inverse_matches_native(human):
    mx = apply_params(human, default_params(human))
    dx = mjx.make_data(mx)
    dx = dx.replace(qpos=dx.qpos.at[human.joints.qpos].set(_seated(human)))
    out = jax.jit(mjx.inverse)(mx, jax.jit(mjx.forward)(mx, dx).replace(qacc=jnp.zeros(6)))
    np.testing.assert_allclose(
        np.asarray(out.qfrc_inverse)[human.joints.qvel], _holding_torques_native(human), rtol=1e-9
    )


def test_vmap_over_wearer_mass_compiles_once_and_scales(human):
    traces = 0

    def holding(mass):
        nonlocal traces
        traces += 1
        params = default_params(human)._replace(body_mass=mass)
        mx = apply_params(human, params)
        dx = mjx.make_data(mx)
        dx = dx.replace(qpos=dx.qpos.at[human.joints.qpos].set(_seated(human)))
        dx = mjx.forward(mx, dx).replace(qacc=jnp.zeros(mx.nv))
        return mjx.inverse(mx, dx).qfrc_inverse[human.joints.qvel]

    f = jax.jit(jax.vmap(holding))
    masses = jnp.linspace(50.0, 110.0, 16)
    tau = np.asarray(f(masses))
    tau2 = np.asarray(f(masses + 1.0))
    assert traces == 1 and tau2.shape == tau.shape  # a second batch of the same shape: no retrace
    # gravity torque = exo part + (m / 75) x wearer part: exactly affine in body mass
    np.testing.assert_allclose(np.diff(tau, 2, axis=0), 0.0, atol=1e-9)
    nominal = _holding_torques_native(human)
    exo_only = np.asarray(jax.jit(holding)(jnp.asarray(0.0)))
    expected = exo_only + (nominal - exo_only) * np.asarray(masses)[:, None] / 75.0
    np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)
    assert abs(tau[-1, 1]) > abs(tau[0, 1]) * 1.8


def test_height_and_segment_scaling(human):
    params = default_params(human)
    mx = apply_params(human, params._replace(height_scale=jnp.asarray(1.1)))
    # lengths scale: the knee sits 10 % higher above the ankle
    dx = mjx.kinematics(mx, mjx.make_data(mx))
    m = human.mj_model
    k, a = m.joint("knee_r").id, m.joint("ankle_r").id
    assert float(dx.xanchor[k, 2] - dx.xanchor[a, 2]) == pytest.approx(1.1 * 0.4340 * 1.75 / 1.741, rel=1e-9)
    # moving mass (feet and their exo links are welded to the floor) unchanged by height; a segment
    # scale changes only its segment
    moving = 75.0 * (1 - 2 * anth.DE_LEVA_MALE["foot"].mass_fraction) + 3.582 - 2 * (0.366 + 0.068)
    assert float(mx.body_mass.sum()) == pytest.approx(moving, abs=1e-9)
    scale = jnp.ones(len(SEGMENTS)).at[SEGMENTS.index("trunk")].set(2.0)
    mx2 = apply_params(human, params._replace(segment_mass_scale=scale))
    trunk = 75.0 * anth.DE_LEVA_MALE["trunk"].mass_fraction
    assert float(mx2.body_mass.sum()) == pytest.approx(moving + trunk, abs=1e-6)


def _native_scaled(plant, length: dict, com: dict):
    """The detailed native model with segment lengths and CoM offsets scaled by hand: a segment's CoM offset,
    its inertia (x length^2) and every body it carries at its far joint (the next segment, the exo parts)."""
    m = copy.deepcopy(plant.mj_model)
    for side in ("r", "l"):
        for seg, f in length.items():
            carrier = m.body(f"{seg}_{side}").id
            for b in range(m.nbody):
                if m.body_parentid[b] == carrier and b != carrier:
                    m.body_pos[b] *= f
            part = m.body(f"human_{seg}_{side}").id
            m.body_ipos[part] *= f
            m.body_inertia[part] *= f**2
        for seg, c in com.items():
            m.body_ipos[m.body(f"human_{seg}_{side}").id] *= c
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return m


def test_segment_length_and_com_scales_match_native_mujoco(human):
    """Inverse dynamics (gravity and inertia) with per-segment length and CoM factors against native MuJoCo on
    the detailed (unfused) model scaled by hand; unit factors are the nominal model exactly."""
    length, com = {"shank": 1.08, "thigh": 0.93}, {"thigh": 1.06, "trunk": 0.95}
    native = _native_scaled(human, length, com)
    d = mujoco.MjData(native)
    j = human.joints
    qacc = np.linspace(-2.0, 3.0, 6)
    d.qpos[j.qpos] = _seated(human)
    mujoco.mj_forward(native, d)
    d.qacc[j.qvel] = qacc
    mujoco.mj_inverse(native, d)
    ls = np.ones(len(SEGMENTS))
    ls[SEGMENTS.index("shank")], ls[SEGMENTS.index("thigh")] = length["shank"], length["thigh"]
    cs = np.ones(len(SEGMENTS))
    cs[SEGMENTS.index("thigh")], cs[SEGMENTS.index("trunk")] = com["thigh"], com["trunk"]
    base = default_params(human)

    def inverse(params):
        mx = apply_params(human, params)
        dx = mjx.make_data(mx)
        dx = mjx.forward(mx, dx.replace(qpos=dx.qpos.at[j.qpos].set(_seated(human))))
        return mjx.inverse(mx, dx.replace(qacc=dx.qacc.at[j.qvel].set(qacc))).qfrc_inverse[j.qvel]

    f = jax.jit(inverse)
    scaled = base._replace(segment_length_scale=jnp.asarray(ls), segment_com_scale=jnp.asarray(cs))
    np.testing.assert_allclose(np.asarray(f(scaled)), d.qfrc_inverse[j.qvel], rtol=1e-9, atol=1e-9)
    # the knee sits 8 % further from the ankle
    mx = apply_params(human, scaled)
    dx = mjx.kinematics(mx, mjx.make_data(mx))
    m = human.mj_model
    k, a = m.joint("knee_r").id, m.joint("ankle_r").id
    assert float(dx.xanchor[k, 2] - dx.xanchor[a, 2]) == pytest.approx(1.08 * 0.4340 * 1.75 / 1.741, rel=1e-9)
    assert np.array_equal(np.asarray(f(base)), np.asarray(f(base._replace(segment_com_scale=jnp.ones(8)))))


def test_fused_simulation_model_equals_detailed(plant):
    """apply_params at nominal values rebuilds the fused bodies MuJoCo's own compiler fuses."""
    mx = apply_params(plant, default_params(plant))
    sm = plant.sim_model
    assert sm.nbody < plant.mj_model.nbody
    mv = plant.parts.moving
    np.testing.assert_allclose(np.asarray(mx.body_mass)[mv], sm.body_mass[mv], rtol=1e-12)
    d = mujoco.MjData(sm)
    mujoco.mj_kinematics(sm, d)
    np.testing.assert_allclose(np.asarray(mx.body_ipos)[mv], sm.body_ipos[mv], atol=1e-12)


def test_damping_and_torque_limits_are_applied(plant):
    params = default_params(plant)
    mx = apply_params(plant, params._replace(joint_damping=jnp.full(6, 2.0), torque_limit=jnp.full(6, 50.0)))
    assert np.all(np.asarray(mx.dof_damping) == 2.0)
    np.testing.assert_array_equal(np.asarray(mx.actuator_ctrlrange)[:, 1], 50.0)
    np.testing.assert_array_equal(np.asarray(params.torque_limit), [150, 200, 150, 150, 200, 150])


def test_unknown_names_are_clear_errors(human):
    with pytest.raises(ValueError, match="unknown model 'humanexo'"):
        load("humanexo")
    with pytest.raises(ValueError, match="unknown joint 'elbow_r'"):
        human.joints.index("elbow_r")


@pytest.mark.parametrize(
    "edit, problem",
    [
        # the joint renamed, its motor not: MuJoCo itself would stop with "unknown transmission target"
        (('name="knee_r" axis', 'name="knee_right" axis'), "has no joint 'knee_r' (its joints: ankle_r, knee_right"),
        (('joint="knee_r"', 'joint="knee_right"'), "actuator 'knee_r' drives joint 'knee_right', which it does not"),
        (('name="human_shank_r"', 'name="human_shin_r"'), "wearer body 'human_shin_r' is not named"),
    ],
)
def test_a_custom_model_with_a_renamed_name_lists_what_it_must_name(tmp_path, edit, problem):
    """A renamed joint, motor target or wearer body: one line naming the problem and every name the package
    needs (joints, motors, feet, wearer bodies), not a raw MuJoCo message."""
    path = tmp_path / "mine.xml"
    path.write_text(mjcf_path("human_exo").read_text().replace(*edit, 1))
    with pytest.raises(MJCFError) as info:
        load(str(path))
    msg = str(info.value)
    assert msg.startswith("mine.xml") and problem in msg, msg
    assert msg.endswith(MJCF_REQUIREMENTS) and "\n" not in msg
    for name in (*JOINTS, '<motor joint="knee_r"/>', '"foot"', "human_<segment>_<side>", *SEGMENTS):
        assert name in MJCF_REQUIREMENTS, name
