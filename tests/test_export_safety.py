"""The runtime enforces what its export declares: the hardware's joint range, speed and torque-rate limits
(a fault per sample, a trip into the safe state after several in a row), the start trigger and the phase that
follows time from it, and joints mapped to a model by name.

Fast: the committed paper export (results/paper/controllers/Hybrid.json) given the ``[hardware]`` defaults'
blocks by ``limits.harden``; no JAX, no rollout.
"""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
from doc_edit import set_at

from sts_jax.config import ConfigError
from sts_jax.config.sections import Hardware
from sts_jax.export import limits, runtime

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "results" / "paper" / "controllers" / "Hybrid.json"


def _write(tmp: Path, hardware: Hardware | None = None, edit=None) -> Path:
    doc = json.loads(SOURCE.read_text())
    with np.load(SOURCE.with_name(doc["arrays"]["file"])) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    doc = limits.harden(doc, arrays["q_ref"], hardware)
    if edit:
        edit(doc)
    np.savez(tmp / doc["arrays"]["file"], **arrays)
    path = tmp / SOURCE.name
    path.write_text(json.dumps(doc, default=lambda a: np.asarray(a).tolist()))
    return path


@pytest.fixture
def path(tmp_path):
    return _write(tmp_path)


def _good(ctrl, k):
    """A reading near the reference at sample k (rad, rad/s)."""
    return ctrl.q_ref[k] + 0.002, ctrl.qd_ref[k] - 0.01


def test_the_safety_block_is_the_hardware_spec(path):
    ctrl = runtime.load(path)
    s = ctrl.safety
    mjcf = mujoco.MjModel.from_xml_path(str(ROOT / "mjcf" / "human_exo.xml"))
    by_name = {mjcf.joint(i).name: mjcf.jnt_range[i] for i in range(mjcf.njnt)}
    rng = np.array([by_name[j] for j in ctrl.joints])
    np.testing.assert_allclose(s["joint_range_rad"], rng + np.deg2rad(5.0) * np.array([1.0, -1.0]), atol=1e-12)
    assert s["max_speed_rad_s"] == pytest.approx(np.deg2rad(360.0)) and s["max_torque_rate_Nm_per_s"] == 5000.0
    assert s["safe_state"] == "hold" and s["trip_after_samples"] == 5
    assert s["fall_criterion"]["max_speed_rad_s"] == 50.0
    assert ctrl.start_info == {**ctrl.start_info, "trigger": "command", "event_sample": 0}


@pytest.mark.parametrize(
    ("change", "kind", "message"),
    [
        (lambda q, qd: (q + np.eye(6)[1] * (np.deg2rad(-7.0) - q), qd), "joint_range", "knee_r at -0.1222 rad"),
        (lambda q, qd: (q, qd + np.eye(6)[5] * 7.0), "speed", "ankle_l at"),
        (lambda q, qd: (q + np.eye(6)[1] * 0.2, qd), "torque_rate", "past the torque-rate limit 5000"),
    ],
)
def test_a_limit_past_for_one_sample_costs_one_sample(path, change, kind, message):
    """A knee inside the MJCF's range but past the margin, an ankle faster than the hardware allows, a 0.2 rad
    sensor spike on the knee (a torque jump): that sample holds the last good command, says why, leaves the
    integrator alone; the next sample computes exactly what it would have without it."""
    ctrl, twin = runtime.load(path), runtime.load(path)
    for k in range(10):
        np.testing.assert_array_equal(ctrl.torque(k, *_good(ctrl, k)), twin.torque(k, *_good(ctrl, k)))
    held = ctrl.last_torque.copy()
    tau = ctrl.torque(10, *change(*_good(ctrl, 10)))
    np.testing.assert_array_equal(tau, held)
    assert message in ctrl.fault and ctrl.fault_counts == {kind: 1} and ctrl.tripped is None
    np.testing.assert_array_equal(ctrl.integral, twin.integral)
    for k in range(11, 20):
        np.testing.assert_array_equal(ctrl.torque(k, *_good(ctrl, k)), twin.torque(k, *_good(ctrl, k)))
    assert ctrl.fault is None


@pytest.mark.parametrize("safe_state", ["hold", "zero"])
def test_faults_in_a_row_trip_the_safe_state_until_reset(tmp_path, safe_state):
    ctrl = runtime.load(_write(tmp_path, Hardware(safe_state=safe_state, trip_after_samples=3)))
    for k in range(5):
        ctrl.torque(k, *_good(ctrl, k))
    good = ctrl.last_torque.copy()
    assert np.abs(good).max() > 1.0
    q, qd = _good(ctrl, 5)
    q[0] = 3.0  # the hip far past its range
    for k in range(5, 8):
        ctrl.torque(k, q, qd)
    assert ctrl.tripped is not None and "hip_r" in ctrl.tripped and "3 faulty samples in a row" in ctrl.tripped
    assert ctrl.phase == "tripped"
    # good readings again: the safe state stays
    want = good if safe_state == "hold" else np.zeros(6)
    for k in range(8, 12):
        np.testing.assert_array_equal(ctrl.torque(k, *_good(ctrl, k)), want)
        assert "in the safe state since" in ctrl.fault
    assert ctrl.fault_counts == {"joint_range": 3, "safe_state": 4}
    ctrl.reset()
    assert ctrl.tripped is None and ctrl.phase == "waiting"
    assert np.abs(ctrl.torque(0, *_good(ctrl, 0))).max() > 0 and ctrl.fault is None


def test_the_rate_limit_is_not_checked_on_the_first_sample_and_allows_a_gap(path):
    """5000 N m/s at 1 kHz: 5 N m a sample. A 7 N m step is refused one sample after the last good command,
    accepted two samples after it (a dropped sample between); the first sample after the start is free."""
    ctrl = runtime.load(path)
    ctrl.last_torque = np.full(6, 100.0)  # far from the first command: not checked (the start)
    ctrl.torque(0, *_good(ctrl, 0))
    assert ctrl.fault is None
    for k, refused in ((1, True), (2, False)):
        probe = runtime.load(path)
        probe.torque(0, *_good(ctrl, 0))
        twin = runtime.load(path)
        twin.torque(0, *_good(ctrl, 0))
        want = twin.torque(k, *_good(ctrl, k))
        probe.last_torque = want - np.array([0.0, 7.0, 0.0, 0.0, 0.0, 0.0])
        tau = probe.torque(k, *_good(ctrl, k))
        assert (probe.fault is not None and "knee_r's command jumps 7 N m" in probe.fault) == refused
        np.testing.assert_array_equal(tau, probe.last_torque if refused else want)


def test_start_command_and_phase_follow_time(path):
    ctrl, twin = runtime.load(path), runtime.load(path)
    t0 = 12.345  # any monotonic clock
    q, qd = _good(ctrl, 0)
    np.testing.assert_array_equal(ctrl.step(t0 - 0.5, q, qd), np.zeros(6))
    assert ctrl.phase == "waiting"
    with pytest.raises(ValueError, match="has not started"):
        ctrl.phase_index(t0)
    ctrl.start(t0)
    for k in (0, 1, 2, 3, 5, 6):  # sample 4 dropped: the index follows time, not the call count
        t = t0 + k * ctrl.dt + 1e-7  # a little clock jitter
        np.testing.assert_array_equal(ctrl.step(t, *_good(ctrl, k)), twin.torque(k, *_good(ctrl, k)))
    assert ctrl.phase == "running"
    # past the end: the last row, held
    n = ctrl.samples
    late = ctrl.step(t0 + (n + 100) * ctrl.dt, ctrl.q_ref[-1], ctrl.qd_ref[-1])
    assert ctrl.phase == "past_end" and ctrl.fault is None
    fresh = runtime.load(path)
    fresh.integral = ctrl.integral.copy()
    # the same reading at the last sample gives the same command: the last row is held
    again = ctrl.step(t0 + (n + 101) * ctrl.dt, ctrl.q_ref[-1], ctrl.qd_ref[-1])
    np.testing.assert_array_equal(again, fresh.torque(n - 1, ctrl.q_ref[-1], ctrl.qd_ref[-1]))
    assert np.isfinite(late).all()


def test_trunk_lean_trigger_starts_the_law_at_the_references_own_sample(tmp_path):
    """Fed the reference itself, the trigger fires where the reference's lean reaches the threshold, and from
    there the law runs at the reference's own sample index."""
    path = _write(tmp_path, Hardware(start_trigger="trunk_lean", start_lean_deg=4.0))
    ctrl, twin = runtime.load(path), runtime.load(path)
    info = ctrl.start_info
    lean = np.array([runtime.trunk_lean(q) for q in ctrl.q_ref])
    event = info["event_sample"]
    assert 0 < event < ctrl.samples and lean[event] >= info["lean_threshold_rad"] > lean[event - 1]
    assert info["lean_threshold_rad"] == pytest.approx(lean[0] + np.deg2rad(4.0))
    for k in range(event + 50):
        tau = ctrl.step(100.0 + k * ctrl.dt, ctrl.q_ref[k], ctrl.qd_ref[k])
        if k < event:
            np.testing.assert_array_equal(tau, np.zeros(6))
        else:
            np.testing.assert_array_equal(tau, twin.torque(k, ctrl.q_ref[k], ctrl.qd_ref[k]))
    assert ctrl.t_start == pytest.approx(100.0 + event * ctrl.dt)
    with pytest.raises(ValueError, match="hardware.start_lean_deg = 40: the reference's trunk never leans"):
        limits.start_block(Hardware(start_trigger="trunk_lean", start_lean_deg=40.0), ctrl.q_ref)


def test_joints_map_to_a_mujoco_model_by_name(path):
    ctrl = runtime.load(path)
    m = mujoco.MjModel.from_xml_path(str(ROOT / "mjcf" / "human_exo.xml"))
    joints = [m.joint(i).name for i in range(m.njnt)]
    actuators = [m.actuator(i).name for i in range(m.nu)]
    pj, pa = runtime.joint_permutation(ctrl.joints, joints), runtime.joint_permutation(ctrl.joints, actuators)
    assert joints[:3] == ["ankle_r", "knee_r", "hip_r"]  # the MJCF's order differs from the export's
    assert [joints[i] for i in pj] == list(ctrl.joints) == [actuators[i] for i in pa]
    np.testing.assert_array_equal(pj, [2, 1, 0, 5, 4, 3])
    x_model = np.zeros(6)
    x_model[pj] = np.arange(6.0)
    assert [joints[i] for i in np.argsort(x_model)] == list(ctrl.joints)
    with pytest.raises(ValueError, match="the model has no joint 'hip_r' of the export") as err:
        runtime.joint_permutation(ctrl.joints, [n.replace("hip_r", "hip_right") for n in joints])
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (set_at("safety", "safe_state", value="brake"), "safety.safe_state must be one of hold, zero, got 'brake'"),
        (set_at("safety", "trip_after_samples", value=0), "safety.trip_after_samples must be a whole number >= 1"),
        (set_at("safety", "max_torque_rate_Nm_per_s", value=0.0), "safety.max_torque_rate_Nm_per_s must be > 0"),
        (set_at("start", "trigger", value="voice"), "start.trigger must be one of command, trunk_lean, got 'voice'"),
        (set_at("start", "event_sample", value=99999), "start.event_sample must be a whole number in \\[0, 4000\\)"),
    ],
)
def test_a_bad_safety_or_start_block_is_one_line(tmp_path, edit, message):
    path = _write(tmp_path, edit=edit)
    with pytest.raises(ValueError, match=message) as err:
        runtime.load(path)
    assert str(err.value).startswith("Hybrid.json: ") and "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"joint_range_margin_deg": -1.0}, "hardware.joint_range_margin_deg must lie in \\[0, 45\\)"),
        ({"max_speed_deg_s": 0.0}, "hardware.max_speed_deg_s must be > 0"),
        ({"torque_rate_limit_Nm_per_s": -5.0}, "hardware.torque_rate_limit_Nm_per_s must be > 0"),
        ({"trip_after_samples": 0}, "hardware.trip_after_samples must be >= 1"),
    ],
)
def test_the_hardware_section_checks_itself(values, message):
    with pytest.raises(ConfigError, match=message):
        Hardware(**values).check()
    Hardware().check()
    with pytest.raises(ValueError, match="hardware.joint_range_margin_deg = 44 leaves a joint no range"):
        limits.safety_block(Hardware(joint_range_margin_deg=44.0), np.tile([-0.17, 0.5], (6, 1)))
