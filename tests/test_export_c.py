"""The C export: each law's C99 source compiled by the system compiler (strict: -std=c99 -pedantic -Wall
-Wextra -Werror) computes what the NumPy runtime computes over a whole rollout's inputs, to 1e-12 relative,
faults and trips included, and its start and trunk-lean trigger do what the runtime's do.

The inputs are the states of a whole 4 s rollout of the NumPy runtime around native ``mujoco.mj_step`` on the
shipped MJCF (the committed paper and TVLQR exports, given the ``[hardware]`` defaults' limits), with a NaN,
a sensor spike and a run of out-of-range readings written into them. Skipped, saying so, where there is no
C compiler.
"""

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sts_jax.config.sections import Hardware
from sts_jax.export import c_runtime, c_source, limits, runtime

ROOT = Path(__file__).resolve().parents[1]
EXPORTS = {
    "PID": ROOT / "results" / "paper" / "controllers" / "PID.json",
    "LQR": ROOT / "results" / "paper" / "controllers" / "LQR.json",
    "Hybrid": ROOT / "results" / "paper" / "controllers" / "Hybrid.json",
    "TVLQR_paper": ROOT / "results" / "tvlqr" / "controllers" / "TVLQR_paper.json",
}
RTOL = 1e-12

pytestmark = pytest.mark.skipif(
    c_runtime.compiler() is None, reason="no C compiler (cc or $CC) on this machine: the C export is not compiled"
)


def hardened(src: Path, dst: Path, hardware: Hardware | None = None) -> Path:
    """A copy of the export ``src`` in ``dst`` with the hardware's safety and start blocks."""
    doc = json.loads(src.read_text())
    with np.load(src.with_name(doc["arrays"]["file"])) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    doc = limits.harden(doc, arrays["q_ref"], hardware)
    dst.mkdir(parents=True, exist_ok=True)
    np.savez(dst / doc["arrays"]["file"], **arrays)
    (dst / src.name).write_text(json.dumps(doc, default=lambda a: np.asarray(a).tolist()))
    return dst / src.name


def rollout_inputs(ctrl: runtime.ExportedController) -> tuple[np.ndarray, np.ndarray]:
    """The readings (q, qd; (N, 6)) of the runtime's own closed loop on native MuJoCo, joints by name."""
    m = mujoco.MjModel.from_xml_path(str(ROOT / "mjcf" / "human_exo.xml"))
    jq = m.jnt_qposadr[runtime.joint_permutation(ctrl.joints, [m.joint(i).name for i in range(m.njnt)])]
    act = runtime.joint_permutation(ctrl.joints, [m.actuator(i).name for i in range(m.nu)])
    d = mujoco.MjData(m)
    d.qpos[jq], d.qvel[jq] = ctrl.q_ref[0], ctrl.qd_ref[0]
    ctrl.reset()
    Q, QD = np.empty((ctrl.samples, 6)), np.empty((ctrl.samples, 6))
    for k in range(ctrl.samples):
        Q[k], QD[k] = d.qpos[jq], d.qvel[jq]
        d.ctrl[act] = ctrl.torque(k, Q[k], QD[k])
        mujoco.mj_step(m, d)
    return Q, QD


def compare(ctrl: runtime.ExportedController, law: c_runtime.CLaw, q: np.ndarray, qd: np.ndarray) -> dict:
    ctrl.reset()
    law.reset()
    k = np.arange(q.shape[0])
    tau_c, codes = law.run(k, q, qd)
    tau_np, kinds = np.empty_like(q), []
    for i in k:
        tau_np[i] = ctrl.torque(int(i), q[i], qd[i])
        kinds.append(ctrl.fault_kind)
    scale = np.abs(tau_np).max()
    err = float(np.abs(tau_c - tau_np).max() / scale)
    assert err <= RTOL, err
    np.testing.assert_allclose(tau_c, tau_np, rtol=RTOL, atol=RTOL * scale)
    assert [c_runtime.CODES.get(int(c)) for c in codes] == kinds
    assert law.fault_counts == ctrl.fault_counts and (law.tripped is None) == (ctrl.tripped is None)
    np.testing.assert_allclose(law.integral, ctrl.integral, rtol=RTOL, atol=1e-15)
    return {"relative_error": err, "faults": int(np.count_nonzero(codes)), "tripped": ctrl.tripped}


@pytest.mark.parametrize("name", list(EXPORTS))
def test_the_c_law_is_the_runtime_over_a_whole_rollout(name, tmp_path):
    path = hardened(EXPORTS[name], tmp_path / "export")
    ctrl = runtime.load(path)
    law = c_runtime.build(path, tmp_path / "c")
    q, qd = rollout_inputs(runtime.load(path))
    clean = compare(ctrl, law, q, qd)
    print(f"\n{name}: max |tau_C - tau_NumPy| / max |tau| = {clean['relative_error']:.1e} over {q.shape[0]} samples")
    if name != "PID":  # the paper's PID preset falls on this plant (the safety layer trips); the rest stand
        assert clean["faults"] == 0 and clean["tripped"] is None
    # faults written into the readings: a NaN, a 0.2 rad knee spike, then six readings past the hip's range
    q, qd = q.copy(), qd.copy()
    q[500, 2] = np.nan
    q[900, 1] += 0.2
    q[1500:1506, 0] = ctrl.safety["joint_range_rad"][0, 1] + 0.01
    faulty = compare(ctrl, law, q, qd)
    assert faulty["faults"] > 7 and faulty["tripped"] is not None


@pytest.mark.parametrize("safe_state", ["hold", "zero"])
def test_the_c_start_trigger_and_safe_state_are_the_runtimes(tmp_path, safe_state):
    hw = Hardware(start_trigger="trunk_lean", start_lean_deg=4.0, safe_state=safe_state)
    path = hardened(EXPORTS["Hybrid"], tmp_path / "export", hw)
    ctrl, law = runtime.load(path), c_runtime.build(path, tmp_path / "c")
    event = ctrl.start_info["event_sample"]
    assert event > 0
    for k in range(event + 300):
        q, qd = ctrl.q_ref[k], ctrl.qd_ref[k]
        if event + 200 <= k < event + 210:
            q = q + np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0])  # the left hip past its range: trips
        t = 7.0 + k * ctrl.dt
        want, got = ctrl.step(t, q, qd), law.step(t, q, qd)
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=1e-12)
        assert (law.fault == c_source.WAITING) == (k < event)
    assert ctrl.tripped is not None and law.fault == c_source.FAULTS["safe_state"]
    if safe_state == "zero":
        np.testing.assert_array_equal(got, np.zeros(6))
    # an explicit start command, the index following time from it
    ctrl.reset()
    law.reset()
    ctrl.start(1.0)
    law.start(1.0)
    for k in (0, 1, 3, 4):
        t = 1.0 + k * ctrl.dt
        np.testing.assert_allclose(
            law.step(t, ctrl.q_ref[k], ctrl.qd_ref[k]), ctrl.step(t, ctrl.q_ref[k], ctrl.qd_ref[k])
        )


def test_the_c_files_are_dependency_free_c99_with_exact_tables(tmp_path):
    path = hardened(EXPORTS["Hybrid"], tmp_path / "export")
    h, c = c_source.write(path, tmp_path / "c")
    text = c.read_text()
    assert re.findall(r"#include\s+\S+", text) == ["#include <math.h>", '#include "Hybrid.h"']
    assert "#include" not in h.read_text().replace("#ifndef", "")
    ctrl = runtime.load(path)
    # the reference's first row, bit for bit, as hexadecimal literals
    first = re.search(r"Q_REF\[\d+\]\[6\] = \{\{([^}]*)\}", text).group(1)
    np.testing.assert_array_equal(np.array([float.fromhex(x) for x in first.split(",")]), ctrl.q_ref[0])
    assert "sts_hybrid_step" in h.read_text() and c_source.prefix_of("TVLQR (paper Q,R)") == "sts_tvlqr__paper_q_r_"


def test_a_bad_export_is_one_line_before_any_c_is_written(tmp_path):
    path = hardened(EXPORTS["LQR"], tmp_path / "export")
    doc = json.loads(path.read_text())
    doc["lqr"]["K"] = [[1.0] * 12] * 5
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"^LQR.json: lqr.K has shape \(5, 12\)"):
        c_source.write(path, tmp_path / "c")
    assert not (tmp_path / "c").exists()


def test_the_bench_times_the_c_law_per_sample(tmp_path):
    """The bench entry runs and records what it says (times are reported, not asserted)."""
    from sts_jax.bench import c_law

    out = tmp_path / "c_law.json"
    assert c_law.main(["--controller", str(EXPORTS["Hybrid"]), "--repeats", "2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    r = res["laws"]["Hybrid"]
    assert res["schema"] == c_law.SCHEMA and r["kind"] == "hybrid" and r["samples"] == 4000 and r["faults"] == 0
    assert 0 < r["c_run_us_per_sample_min"] <= r["c_run_us_per_sample_median"]
    assert r["numpy_runtime_us_per_sample"] > 0 and r["c_ctypes_call_us_per_sample"] > 0
