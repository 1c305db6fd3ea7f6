"""Taking a controller to hardware: exported laws run by the NumPy reference implementation on native MuJoCo
reproduce the package's own rollouts; the export's schema is pinned by a golden file; the time series files
round-trip through the package's reader (and OpenSim's, where it is installed).

Short horizon (0.4 s of the rise) so the file runs fast: the package's rollouts compile once per law. The
LQR gain and the TVLQR gains K(t) are the test's own, made with scipy on native MuJoCo's finite-difference
linearisation (no JAX design to compile): what is under test is the export and the law, not the design
(``tests/test_tvlqr.py`` and ``tests/test_lqr*.py`` test those).
"""

import copy
import dataclasses
import json
import subprocess
import sys
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import scipy.linalg
from doc_edit import set_at
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers import pid_lqr as C
from sts_jax.controllers import presets
from sts_jax.controllers import tvlqr as TV
from sts_jax.controllers.base import Observation
from sts_jax.export import controller as export
from sts_jax.export import runtime, schema, timeseries
from sts_jax.loop.rollout import Rollout, Trajectory, rollout_closed_loop
from sts_jax.plant import simulator
from sts_jax.reference import io
from sts_jax.tuning import evaluator as tuning

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).resolve().parent / "data" / "controller_schema_golden.json"
N = 400  # control (= physics) samples: 0.4 s of the rise at 1 kHz
TOL_RAD = 1e-9
KINDS = {"PID": "pid", "LQR": "lqr", "Hybrid": "hybrid", "TVLQR": "tvlqr"}
METHOD = "the test's own: scipy CARE on native MuJoCo's finite-difference linearisation"


@pytest.fixture(scope="module")
def scn():
    """The paper protocol's scenario (MJX, ideal 1 kHz loop) cut to its first N samples."""
    s = scenario.build(config.load(ROOT / "tuning" / "paper.toml"))
    full = s.trajectory
    return dataclasses.replace(s, trajectory=Trajectory(full.t[:N], full.q[:N], full.qd[:N], full.t_motion_end))


@pytest.fixture(scope="module")
def native(scn):
    """The native model the package's backends integrate (the fused MJCF) with the scenario's damping,
    armature, torque limits and time step written in (the wearer is the MJCF's own)."""
    m = copy.copy(scn.plant.sim_model)
    j, p = scn.plant.joints, scn.plant_params
    lim = np.asarray(p.torque_limit, float)
    m.dof_damping[j.qvel] = np.asarray(p.joint_damping, float)
    m.dof_armature[j.qvel] = np.asarray(p.armature, float)
    m.actuator_ctrlrange[j.actuator] = np.stack([-lim, lim], -1)
    m.opt.timestep = scn.sim.dt
    return m


def _data(m, joints, q, qd):
    d = mujoco.MjData(m)
    d.qpos[joints.qpos], d.qvel[joints.qvel] = q * joints.sign, qd * joints.sign
    return d


def _dynamics(m, joints, q, qd, tau):
    """q'' (rad/s^2) of the native model at (q, qd) under tau (canonical order)."""
    d = _data(m, joints, q, qd)
    d.ctrl[joints.actuator] = tau * joints.sign
    mujoco.mj_forward(m, d)
    return d.qacc[joints.qvel] * joints.sign


def _linearization(m, joints, q, qd, u, h=1e-6):
    """Continuous A (12, 12), B (12, 6) of x' = [qd, q''(q, qd, u)] by central differences."""
    n = joints.n
    A, B = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, n))
    A[:n, n:] = np.eye(n)
    for i in range(n):
        e = np.eye(n)[i] * h
        A[n:, i] = (_dynamics(m, joints, q + e, qd, u) - _dynamics(m, joints, q - e, qd, u)) / (2 * h)
        A[n:, n + i] = (_dynamics(m, joints, q, qd + e, u) - _dynamics(m, joints, q, qd - e, u)) / (2 * h)
        B[n:, i] = (_dynamics(m, joints, q, qd, u + e) - _dynamics(m, joints, q, qd, u - e)) / (2 * h)
    return A, B


def _inverse(m, joints, q, qd, qdd):
    """Joint torques (N m) that give q'' = qdd at (q, qd) (native ``mj_inverse``; gear 1)."""
    d = _data(m, joints, q, qd)
    mujoco.mj_forward(m, d)
    d.qacc[joints.qvel] = qdd * joints.sign
    mujoco.mj_inverse(m, d)
    return d.qfrc_inverse[joints.qvel] * joints.sign


def _care_gain(A, B, q11, q22, r):
    Q, R = np.diag(np.concatenate([q11, q22])), np.diag(r)
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


@pytest.fixture(scope="module")
def params(scn, native):
    """Parameters of the four laws, as the studies hold them: the Hybrid law at alpha = 0 (PID), 1 (LQR) and
    the paper protocol's alpha* (Hybrid); TVLQR as the TVLQR-Hybrid at alpha = 1."""
    j = scn.plant.joints
    q11, q22, r = (np.asarray(w, float) for w in presets.paper_lqr_weights())
    q_op = np.asarray(scn.q_op, float)
    u_op = _inverse(native, j, q_op, np.zeros(6), np.zeros(6))
    lqr = C.LQRParams(jnp.asarray(_care_gain(*_linearization(native, j, q_op, np.zeros(6), u_op), q11, q22, r)), u_op)
    q, qd = np.asarray(scn.trajectory.q, float), np.asarray(scn.trajectory.qd, float)
    qdd = np.asarray(scn.reference_qdd(), float)
    u_ff = np.array([_inverse(native, j, q[k], qd[k], qdd[k]) for k in range(N)])
    # A frozen-time LQR every 20 samples, held in between: a gain that changes along the motion.
    K = np.empty((N, 6, 12))
    for k in range(0, N, 20):
        K[k : k + 20] = _care_gain(*_linearization(native, j, q[k], qd[k], u_ff[k]), q11, q22, r)
    pid, hybrid_pid = presets.paper_pid("pid"), presets.paper_pid("hybrid_pid")
    return {
        "PID": tuning.as_hybrid(0.0, pid, lqr),
        "LQR": tuning.as_hybrid(1.0, pid, lqr),
        "Hybrid": tuning.as_hybrid(0.57, hybrid_pid, lqr),
        "TVLQR": TV.TVLQRHybridParams(jnp.asarray(1.0), hybrid_pid, TV.TVLQRParams(jnp.asarray(K), jnp.asarray(u_ff))),
    }


@pytest.fixture(scope="module")
def package(scn, params):
    """The package's own rollouts, each through the law and backend of the study that exports it: the alpha
    study's Hybrid law on MJX for PID, LQR and Hybrid; the TVLQR study's TVLQR-Hybrid law on the planar
    backend for TVLQR."""
    names = ("PID", "LQR", "Hybrid")
    batch = jax.jit(jax.vmap(lambda p: rollout_closed_loop(scn.sim, C.hybrid(), p, scn.plant_params, scn.trajectory)))(
        tuning.stack([params[n] for n in names])
    )
    out = {n: Rollout(*(np.asarray(x)[i] for x in batch)) for i, n in enumerate(names)}
    planar = simulator.make(scn.plant, "planar")
    tv = jax.jit(lambda p: rollout_closed_loop(planar, TV.tvlqr_hybrid(), p, scn.plant_params, scn.trajectory))(
        params["TVLQR"]
    )
    out["TVLQR"] = Rollout(*(np.asarray(x) for x in tv))
    return out


@pytest.fixture(scope="module")
def exported(scn, params, tmp_path_factory):
    """Every law exported through the files the studies write, into one folder."""
    root = tmp_path_factory.mktemp("export")
    out = {}
    weights = presets.paper_lqr_weights()
    designs = {
        "lqr": export.design_info("paper", *weights, method=METHOD),
        "tvlqr": export.design_info("paper", *weights, method=METHOD, final_cost="care", rtol=1e-10, atol=1e-10),
    }
    for name, p in params.items():
        ex = export.build(name, KINDS[name], p, scn, design=designs["tvlqr" if name == "TVLQR" else "lqr"])
        for rel, render in export.files(ex).items():
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            render(root / rel)
        out[name] = (ex, root / "controllers" / f"{name}.json")
    return out


def _native_closed_loop(ctrl: runtime.ExportedController, m, joints, q0, qd0, n):
    """The exported law (NumPy) around ``mujoco.mj_step``, recorded as the package records: the state at the
    start of each control sample and the torque applied over it."""
    d = _data(m, joints, q0, qd0)
    ctrl.reset()
    Q, QD, TAU = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    for k in range(n):
        q, qd = d.qpos[joints.qpos] * joints.sign, d.qvel[joints.qvel] * joints.sign
        tau = ctrl.torque(k, q, qd)
        Q[k], QD[k], TAU[k] = q, qd, tau
        d.ctrl[joints.actuator] = tau * joints.sign
        mujoco.mj_step(m, d)
    return Q, QD, TAU


@pytest.mark.parametrize("name", list(KINDS))
def test_exported_law_on_native_mujoco_reproduces_the_package(name, scn, native, package, exported):
    ro = package[name]
    assert not bool(ro.diverged)
    ctrl = runtime.load(exported[name][1])
    assert ctrl.kind == KINDS[name] and ctrl.samples == N and ctrl.dt == pytest.approx(1e-3, rel=1e-12)
    traj = scn.trajectory
    q, qd, tau = _native_closed_loop(ctrl, native, scn.plant.joints, np.asarray(traj.q[0]), np.asarray(traj.qd[0]), N)
    dq, dqd, dtau = (float(np.max(np.abs(a - b))) for a, b in ((q, ro.q), (qd, ro.qd), (tau, ro.tau)))
    print(f"\n{name}: max |dq| {dq:.1e} rad, |dqd| {dqd:.1e} rad/s, |dtau| {dtau:.1e} N m over {N} samples")
    assert dq < TOL_RAD
    assert dqd < 1e3 * TOL_RAD
    assert dtau < 1e-5
    # the law did something: the torques move, and the PID part's integrator (where there is one) filled
    assert np.ptp(tau, axis=0).min() > 1.0
    assert (np.abs(ctrl.integral).max() > 0) == (KINDS[name] in ("pid", "hybrid"))


@pytest.mark.parametrize("name", ["PID", "Hybrid"])
def test_reference_implementation_matches_the_package_law_through_saturation(name, exported, params):
    """Sample by sample against the package's own law on observations far from the reference, with low torque
    limits: the clip and the conditional-integration anti-windup, which the short rollouts do not reach."""
    ctrl = runtime.load(exported[name][1])
    ctrl.tau_limit = np.full(6, 20.0)
    ctrl.safety = {}  # the law itself, not the safety layer (these observations leave the joints' range)
    law, p = C.hybrid(), params[name]
    state = law.init(p)
    rng = np.random.default_rng(0)
    plain, clipped = np.zeros(6), 0
    for k in range(60):
        q = ctrl.q_ref[k] + rng.normal(0.0, 0.3, 6)
        qd = ctrl.qd_ref[k] + rng.normal(0.0, 1.0, 6)
        obs = Observation(
            *(jnp.asarray(x) for x in (ctrl.t[k], k, q, qd, ctrl.q_ref[k], ctrl.qd_ref[k], ctrl.tau_limit, ctrl.dt))
        )
        tau_pkg, state = law.torque(p, state, obs)
        tau = ctrl.torque(k, q, qd)
        np.testing.assert_allclose(tau, np.asarray(tau_pkg), rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(ctrl.integral, np.asarray(state.integral), rtol=1e-12, atol=1e-15)
        plain += (ctrl.q_ref[k] - q) * ctrl.dt
        clipped += int(np.sum(np.abs(tau) == 20.0))
    assert 0 < clipped < 60 * 6
    assert np.abs(ctrl.integral - plain).max() > 1e-4  # the anti-windup held the integrator at times


def test_export_structure_matches_the_golden_file(exported):
    """The schema's keys and the shapes and types of their values (not the numbers) are what the golden file
    says. After a deliberate schema change, regenerate it: ``STS_JAX_WRITE_GOLDEN=1 pytest tests/test_export.py``
    (and bump ``schema.SCHEMA`` if a reader could break)."""
    got = {}
    for name, (_, path) in exported.items():
        doc = json.loads(path.read_text())
        with np.load(path.with_name(doc["arrays"]["file"])) as z:
            arrays = {k: z[k] for k in z.files}
        got[KINDS[name]] = schema.structure(doc, arrays)
        assert doc["schema"] == schema.SCHEMA == runtime.SCHEMA
        absent = {s for s in ("pid", "lqr", "tvlqr") if s not in schema.SECTIONS[doc["kind"]]}
        assert set(doc) == set(schema.KEYS) - absent
        assert set(doc["arrays"]["entries"]) == set(arrays)
        for k, entry in doc["arrays"]["entries"].items():
            assert list(arrays[k].shape) == entry["shape"] and arrays[k].dtype == np.float64
    if __import__("os").environ.get("STS_JAX_WRITE_GOLDEN"):
        GOLDEN.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
    assert got == json.loads(GOLDEN.read_text())


def test_exported_numbers_are_the_parameters_exactly(exported, params, scn):
    doc = json.loads(exported["Hybrid"][1].read_text())
    p = params["Hybrid"]
    np.testing.assert_array_equal(np.asarray(doc["lqr"]["K"]), np.asarray(p.lqr.K))
    np.testing.assert_array_equal(np.asarray(doc["pid"]["kd_Nms_per_rad"]), np.asarray(p.pid.kd))
    assert doc["alpha"] == 0.57 and doc["timing"]["control_hz"] == pytest.approx(1000.0)
    np.testing.assert_array_equal(np.asarray(doc["torque_limit_Nm"]), np.asarray(scn.plant_params.torque_limit))
    ctrl = runtime.load(exported["TVLQR"][1])
    np.testing.assert_array_equal(ctrl.K, np.asarray(params["TVLQR"].tvlqr.K))
    np.testing.assert_array_equal(ctrl.q_ref, np.asarray(scn.trajectory.q))


def test_export_refuses_parameters_of_another_kind(scn, params):
    with pytest.raises(ValueError, match="a pid export needs alpha = 0"):
        export.build("PID", "pid", params["Hybrid"], scn)
    with pytest.raises(ValueError, match="a tvlqr export needs"):
        export.build("TVLQR", "tvlqr", params["LQR"], scn)
    with pytest.raises(ValueError, match="unknown controller kind"):
        export.build("MPC", "mpc", params["LQR"], scn)


def _copy_export(src: Path, dst: Path, edit=None, edit_arrays=None) -> Path:
    """A copy of the export ``src`` in ``dst`` with its JSON document and arrays edited in place."""
    doc = json.loads(src.read_text())
    with np.load(src.with_name(doc["arrays"]["file"])) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    if edit:
        edit(doc)
    if edit_arrays:
        edit_arrays(arrays)
    dst.mkdir(parents=True, exist_ok=True)
    np.savez(dst / doc["arrays"]["file"], **arrays)
    (dst / src.name).write_text(json.dumps(doc))
    return dst / src.name


def _drop(*keys):
    def edit(doc):
        d = doc
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]

    return edit


@pytest.mark.parametrize(
    ("name", "edit", "edit_arrays", "message"),
    [
        ("LQR", set_at("lqr", "K", value=[[float("nan")] * 12] * 6), None, "lqr.K is not finite"),
        ("Hybrid", set_at("alpha", value=5.0), None, "alpha must be in \\[0, 1\\], got 5"),
        ("Hybrid", set_at("alpha", value=float("nan")), None, "alpha is not finite"),
        ("PID", set_at("pid", "kp_Nm_per_rad", value=[-1.0] * 6), None, "pid.kp_Nm_per_rad must be >= 0"),
        ("PID", set_at("timing", "control_dt_s", value=0.0), None, "timing.control_dt_s must be > 0"),
        ("LQR", set_at("torque_limit_Nm", value=[-150.0] * 6), None, "torque_limit_Nm must be > 0"),
        ("PID", None, lambda a: a.update(t=a["t"][:10]), "t has 10 samples, timing.samples says 400"),
        ("Hybrid", _drop("lqr"), None, "missing field 'lqr'"),
        ("PID", _drop("timing"), None, "missing field 'timing'"),
        ("TVLQR", None, lambda a: a.update(K=a["K"][:, :, :6]), "K has shape"),
        ("LQR", set_at("lqr", "u_op_Nm", value=[1.0, 2.0]), None, "lqr.u_op_Nm has shape \\(2,\\)"),
        ("PID", set_at("safety", "max_speed_rad_s", value=-1.0), None, "safety.max_speed_rad_s must be > 0"),
    ],
)
def test_runtime_refuses_a_bad_export_in_one_line(name, edit, edit_arrays, message, exported, tmp_path):
    path = _copy_export(exported[name][1], tmp_path, edit, edit_arrays)
    with pytest.raises(ValueError, match=message) as err:
        runtime.load(path)
    assert str(err.value).startswith(f"{path.name}: ") and "\n" not in str(err.value)


@pytest.mark.parametrize("name", list(KINDS))
def test_runtime_never_emits_nan_and_one_bad_sample_costs_one_sample(name, exported):
    """A NaN, inf or absurd reading returns the last good command, sets ``fault`` and leaves the integrator
    alone: the controller then computes exactly what it would have without the bad sample."""
    ctrl, twin = runtime.load(exported[name][1]), runtime.load(exported[name][1])
    q, qd = ctrl.q_ref[5] + 0.01, ctrl.qd_ref[5] - 0.02
    for k in range(5):
        np.testing.assert_array_equal(ctrl.torque(k, q, qd), twin.torque(k, q, qd))
    good = ctrl.last_torque.copy()
    for bad_q, bad_qd in ((np.full(6, np.nan), qd), (q, np.full(6, np.inf)), (q, np.full(6, 1e308))):
        tau = ctrl.torque(5, bad_q, bad_qd)
        assert np.isfinite(tau).all() and ctrl.fault is not None and "sample 5" in ctrl.fault
        np.testing.assert_array_equal(tau, good)
    np.testing.assert_array_equal(ctrl.integral, twin.integral)
    for k in range(5, 10):
        np.testing.assert_array_equal(ctrl.torque(k, q, qd), twin.torque(k, q, qd))
    assert ctrl.fault is None
    assert ctrl.safety["max_speed_rad_s"] > 0 and ctrl.safety["joint_range_rad"].shape == (6, 2)
    with pytest.raises(ValueError, match="must have shape \\(6,\\)"):
        ctrl.torque(0, q[:3], qd)


def test_the_reference_implementation_imports_only_numpy():
    code = (
        "import sys; import sts_jax.export.runtime as r; "
        "print(sorted(m for m in ('jax', 'mujoco', 'scipy', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


@pytest.fixture(scope="module")
def series(scn, package):
    from sts_jax.loop import outcomes

    ro = package["Hybrid"]
    return timeseries.series_of(ro, outcomes.com_path(scn.plant, scn.plant_params, ro.q))


@pytest.mark.parametrize("ext", [".sto", ".csv"])
def test_time_series_round_trip_through_the_package_reader(ext, series, tmp_path):
    path = timeseries.write(tmp_path / f"Hybrid{ext}", series, "sts_jax rollout: Hybrid", {"controller": "Hybrid"})
    back = timeseries.read(path)
    for k, v in series.items():
        np.testing.assert_allclose(back[k], v, rtol=1e-9, atol=1e-12, err_msg=k)
    # one row per control sample; the angle columns load as a reference trajectory
    t, q = io.angles_from_table(io.read_table(path))
    np.testing.assert_allclose(q, series["q"], rtol=1e-9, atol=1e-12)
    assert t.size == N and (io.read_table(path).in_degrees is True) == (ext == ".sto")
    text = path.read_text()
    assert "flexion (hip, knee) and dorsiflexion (ankle) positive" in text and "N m" in text


def test_time_series_read_by_opensim(series, tmp_path):
    osim = pytest.importorskip("opensim")
    path = timeseries.write(tmp_path / "Hybrid.sto", series, "sts_jax rollout: Hybrid", {"controller": "Hybrid"})
    table = osim.TimeSeriesTable(str(path))
    labels = list(table.getColumnLabels())
    cols = timeseries.columns()
    assert labels == [c.sto for c in cols[1:]] and table.getNumRows() == N
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    np.testing.assert_allclose(np.asarray(table.getIndependentColumn()), series["t"], atol=1e-12)
    data = table.getMatrix().to_numpy()
    knee = labels.index("knee_flexion_r")
    np.testing.assert_allclose(np.deg2rad(data[:, knee]), series["q"][:, 1], rtol=1e-9, atol=1e-12)


def test_the_studies_list_their_exports(scn, params, package, tmp_path):
    """The alpha study's files table holds the three controllers' exports and time series, the TVLQR study's
    the TVLQR of each Q, R rule; rendering one of each gives readable files."""
    from sts_jax.studies import alpha_report
    from sts_jax.studies import tvlqr_report as tvlqr_study

    res = types.SimpleNamespace(
        scenario=scn,
        controllers={n: params[n] for n in ("PID", "LQR", "Hybrid")},
        rollouts={n: package[n] for n in ("PID", "LQR", "Hybrid")},
        lqr_weights=presets.paper_lqr_weights(),
        lqr_scale=1.0,
    )
    files = alpha_report.export_files(res)
    assert set(files) == {f"controllers/{n}{e}" for n in res.controllers for e in (".json", ".npz")} | {
        f"rollouts/{n}{e}" for n in res.controllers for e in (".sto", ".csv")
    }
    design = types.SimpleNamespace(params=params["TVLQR"].tvlqr)
    results = {"paper": {"params": {"TVLQR": params["TVLQR"]}, "design": design, "weights": res.lqr_weights}}
    tv_files = tvlqr_study.export_files(scn, results, config.load(ROOT / "tuning" / "tvlqr.toml"))
    assert set(tv_files) == {"controllers/TVLQR_paper.json", "controllers/TVLQR_paper.npz"}
    for rel, render in [*files.items(), *tv_files.items()]:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        render(tmp_path / rel)
    assert set(alpha_report.FILES) >= set(files)
    hybrid = runtime.load(tmp_path / "controllers" / "Hybrid.json")
    assert hybrid.name == "Hybrid" and float(hybrid.alpha) == 0.57
    tv = runtime.load(tmp_path / "controllers" / "TVLQR_paper.json")
    assert tv.name == "TVLQR (paper Q,R)" and tv.K.shape == (N, 6, 12)
    back = timeseries.read(tmp_path / "rollouts" / "LQR.csv")
    k = timeseries.stride(package["LQR"].t)  # the files keep one row per 1 / RATE_HZ s
    assert k == 10 and back["t"].shape == package["LQR"].t[::k].shape
    np.testing.assert_allclose(back["tau"], package["LQR"].tau[::k], rtol=1e-9, atol=1e-9)


_READING = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.floats(-3.0, 3.0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.sampled_from(list(KINDS)),
    st.lists(st.tuples(st.integers(-5, N + 5), st.lists(_READING, min_size=12, max_size=12)), min_size=1, max_size=8),
)
def test_runtime_fuzz_every_torque_is_finite_and_within_the_limits(exported, name, samples):
    """Whatever the readings (NaN, inf, 1e308, out of range) and sample indices, every torque is finite and within
    the limits, and a faulty sample leaves the integrator as it was."""
    ctrl = runtime.load(exported[name][1])
    for k, x in samples:
        before = ctrl.integral.copy()
        tau = ctrl.torque(k, np.asarray(x[:6]), np.asarray(x[6:]))
        assert np.isfinite(tau).all() and (np.abs(tau) <= ctrl.tau_limit).all()
        if ctrl.fault is not None:
            np.testing.assert_array_equal(ctrl.integral, before)
    q, qd = ctrl.q_ref[0].copy(), ctrl.qd_ref[0].copy()
    q[1] = ctrl.safety["joint_range_rad"][1, 1] + 0.1  # a knee past its range
    ctrl.torque(0, q, qd)
    assert ctrl.fault is not None and "knee_r" in ctrl.fault and "outside its range" in ctrl.fault
