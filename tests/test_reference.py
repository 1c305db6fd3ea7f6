"""Tests of the sit-to-stand reference: the shipped file, the loader, its errors, processing and the figure.

Everything except the last section runs without OpenSim. The generator test needs the ``opensim`` extra
(CI installs it) and runs ``python -m sts_jax.reference.generate --coarse`` (about 20-60 s here).
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from sts_jax import reference
from sts_jax.reference import ReferenceFileError, io, load, load_file, processing
from sts_jax.reference.io import read_reference

DEG = math.pi / 180.0
REPO = Path(__file__).resolve().parents[1]
SHIPPED = Path(reference.__file__).parent / "data" / "default.csv"


@pytest.fixture(scope="module")
def ref() -> reference.Reference:
    return load()


# ----------------------------------------------------------------------------------------------------
# The shipped reference


def test_default_grid_and_hold(ref):
    assert ref.name == "default"
    assert ref.joint_names == ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l")
    assert ref.q.shape == ref.qd.shape == ref.qdd.shape == (4000, 6)
    np.testing.assert_allclose(ref.t, np.arange(4000) / 1000.0, atol=1e-12)
    assert ref.fs == pytest.approx(1000.0)
    assert ref.t_motion_end == pytest.approx(3.0)
    assert ref.motion.sum() == 3001  # 0 .. 3.000 s inclusive; the hold is 3.001 .. 3.999 s
    assert ref.phase_times == pytest.approx((0.99, 1.98))
    hold = ~ref.motion
    np.testing.assert_array_equal(ref.q[hold], np.broadcast_to(ref.q[3000], (999, 6)))
    assert not ref.qd[hold].any() and not ref.qdd[hold].any()


def test_symmetric_and_readonly(ref):
    np.testing.assert_array_equal(ref.q[:, :3], ref.q[:, 3:])
    np.testing.assert_array_equal(ref.qd[:, :3], ref.qd[:, 3:])
    with pytest.raises(ValueError):
        ref.q[0, 0] = 0.0


def test_initial_pose(ref):
    hip, knee, ankle = ref.q[0, :3] / DEG
    assert hip == pytest.approx(88.0, abs=2.0)
    assert knee == pytest.approx(98.0, abs=2.0)
    assert ankle == pytest.approx(15.0, abs=2.0)


def test_ankle_peak(ref):
    ankle = ref.q[:, 2] / DEG
    assert ankle.max() == pytest.approx(18.0, abs=3.0)
    # the peak falls in the motion, around the flexion-momentum / momentum-transfer boundary (seat-off)
    assert 0.2 < ref.t[np.argmax(ankle)] / ref.t_motion_end < 0.5


def test_final_residual_flexion(ref):
    final = ref.q[ref.motion][-1, :3] / DEG
    assert np.all(final >= 0.0) and np.all(final <= 5.0)
    assert np.all(ref.q[:, :3] / DEG >= -0.5)  # no hyperextension anywhere


def test_three_phases_visible(ref):
    q = ref.q[ref.motion, :3] / DEG
    pct = ref.percent[ref.motion]
    p1, p2, p3 = (pct <= 33.0), (pct > 33.0) & (pct <= 66.0), pct > 66.0
    # flexion momentum: the trunk leans forward (hip flexion rises) while the knee stays flexed
    assert q[p1, 0].max() > q[0, 0] + 2.0
    assert q[p1, 1].min() > 75.0
    # momentum transfer carries the bulk of the extension; extension finishes it
    drop = [q[m, 1].max() - q[m, 1].min() for m in (p1, p2, p3)]
    assert drop[1] > drop[0] and drop[1] > drop[2] > 5.0


def test_end_velocities_small(ref):
    motion = ref.motion
    for k in (0, int(np.flatnonzero(motion)[-1])):
        assert np.all(np.abs(ref.qd[k, :3]) / DEG < 1.0), (k, ref.qd[k, :3] / DEG)


def test_little_energy_above_6hz(ref):
    qd = ref.qd[ref.motion, :3]  # velocities start and end near zero, so the FFT sees no end jumps
    power = np.abs(np.fft.rfft(qd - qd.mean(axis=0), axis=0)) ** 2
    freq = np.fft.rfftfreq(qd.shape[0], ref.dt)
    assert np.all(power[freq > 6.0].sum(axis=0) / power.sum(axis=0) < 1e-4)


def test_derivatives_consistent_with_q(ref):
    m = ref.motion
    dt = ref.dt
    np.testing.assert_allclose(ref.qd[m], np.gradient(ref.q[m], dt, axis=0, edge_order=2), atol=0.01 * DEG)
    np.testing.assert_allclose(ref.qdd[m], np.gradient(ref.qd[m], dt, axis=0, edge_order=2), atol=0.1 * DEG)
    # and integrating q' gives back q (trapezoid over the 3 s motion)
    steps = 0.5 * (ref.qd[m][1:] + ref.qd[m][:-1]) * dt
    q_int = ref.q[0] + np.concatenate([np.zeros((1, 6)), np.cumsum(steps, axis=0)])
    np.testing.assert_allclose(q_int, ref.q[m], atol=0.01 * DEG)


def test_metadata_states_provenance(ref):
    meta = ref.meta
    assert "4.6" in meta["opensim_version"]
    for key in ("date_utc", "solver", "problem", "processing", "peak_torque_nm_two_sided"):
        assert key in meta
    assert meta["solver"]["success"] is True
    assert meta["processing"]["duration_s"] == 3.0
    peaks, limits = meta["peak_torque_nm_two_sided"], meta["peak_torque_nm_two_sided"]["limits"]
    for joint in ("hip", "knee", "ankle"):
        assert peaks["moco_solution"][joint] <= limits[joint] + 1e-6
        assert peaks["inverse_dynamics_of_3s_reference"][joint] <= limits[joint]
    assert "opensim" in SHIPPED.read_text().splitlines()[0].lower()


def test_hold_length_and_validation():
    assert load(hold_s=0.0).q.shape == (3000, 6)
    r = load(hold_s=0.5)
    assert r.q.shape == (3500, 6) and r.t[-1] == pytest.approx(3.499)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="hold_s must be a finite number >= 0"):
            load(hold_s=bad)


def test_unknown_name_lists_available():
    assert {"default", "balance"} <= set(reference.available())
    with pytest.raises(ValueError, match=r"unknown reference 'nope'; available: .*default"):
        load("nope")


def test_balance_reference_starts_seated_ends_standing_and_rises_after_a_third(ref):
    bal = load("balance")
    assert bal.q.shape == ref.q.shape and bal.symmetric
    np.testing.assert_allclose(bal.q_deg[0, :3], [88.0, 98.0, 15.0], atol=0.05)
    np.testing.assert_allclose(bal.q_deg[bal.motion][-1, :3], ref.q_deg[ref.motion][-1, :3], atol=0.05)
    meta = bal.meta["problem"]["balance"]
    assert meta["from_fraction"] == pytest.approx(0.33) and meta["margin_m"] > 0.0
    # the trunk leans forward while the pelvis stays on the seat: the hip flexes further before the knee opens
    third = int(0.33 * (bal.motion.sum() - 1))
    assert bal.q_deg[third // 2, 0] > 100.0 > ref.q_deg[third // 2, 0]


# ----------------------------------------------------------------------------------------------------
# User files


def _write_sto(path: Path, t, columns: dict[str, np.ndarray], in_degrees: bool) -> Path:
    lines = [
        path.stem,
        "version=1",
        f"nRows={len(t)}",
        f"nColumns={len(columns) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        "endheader",
        "\t".join(["time", *columns]),
    ]
    lines += ["\t".join(f"{v:.10g}" for v in row) for row in np.column_stack([t, *columns.values()])]
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_csv(path: Path, header: list[str], rows) -> Path:
    path.write_text(
        "# a user trajectory\n" + ",".join(header) + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n"
    )
    return path


def test_user_sto_round_trip(ref, tmp_path):
    # An OpenSim-style .sto: state paths, radians, flexion-NEGATIVE coordinates (like sitToStand_3dof9musc),
    # 100 Hz over 1.5 s: stretching, resampling and the sign option must give the shipped motion back.
    m = ref.motion
    t = np.linspace(0.0, 1.5, 151)
    q = np.stack([np.interp(t * 2.0, ref.t[m], ref.q[m, i]) for i in range(3)], axis=1)
    coords = (("hip", "hip_flexion_r"), ("knee", "knee_angle_r"), ("ankle", "ankle_angle_r"))
    cols = {f"/jointset/{j}_r/{c}/value": -q[:, i] for i, (j, c) in enumerate(coords)}
    cols["/jointset/knee_r/knee_angle_r/speed"] = np.zeros_like(t)  # ignored
    path = _write_sto(tmp_path / "user.sto", t, cols, in_degrees=False)
    with pytest.raises(ReferenceFileError, match="negative throughout"):
        load_file(path)
    user = load(path=path, signs={"hip": -1, "knee": -1, "ankle": -1}, duration=3.0)
    assert user.name == "user" and user.q.shape == (4000, 6)
    assert user.t_motion_end == pytest.approx(3.0)
    np.testing.assert_allclose(user.q[m], ref.q[m], atol=0.1 * DEG)
    qd_num = np.gradient(user.q[m], user.dt, axis=0, edge_order=2)
    np.testing.assert_allclose(user.qd[m], qd_num, atol=0.01 * DEG)
    np.testing.assert_array_equal(user.q[:, :3], user.q[:, 3:])  # right side only -> both legs


def test_user_csv_sides_units_and_duration(tmp_path):
    t = np.linspace(0.0, 2.0, 41)
    s = 0.5 * (1.0 + np.cos(np.pi * t / 2.0))  # 1 -> 0, at rest at both ends
    header = [
        "time",
        "hip_flexion_r",
        "knee_angle_r",
        "ankle_angle_r",
        "hip_flexion_l",
        "knee_angle_l",
        "ankle_angle_l",
        "pelvis_tilt",
    ]
    rows = np.column_stack([t, 90 * s, 100 * s, 15 * s, 80 * s, 95 * s, 10 * s, 0 * s])
    path = _write_csv(tmp_path / "two_sides.csv", header, rows)
    with pytest.raises(ReferenceFileError, match="cannot tell the units of column 'hip_flexion_r'"):
        load_file(path)
    user = load_file(path, in_degrees=True, duration=None, hold_s=0.25, cutoff_hz=None)
    assert user.t_motion_end == pytest.approx(2.0) and user.q.shape == (2250, 6)
    assert user.phase_times == pytest.approx((0.66, 1.32))
    np.testing.assert_allclose(user.q[0] / DEG, [90, 100, 15, 80, 95, 10], atol=1e-9)
    np.testing.assert_allclose(user.q[user.motion][-1], 0.0, atol=1e-9)


def test_user_csv_unit_suffix(tmp_path):
    t = np.linspace(0.0, 3.0, 31)
    s = 0.5 * (1.0 + np.cos(np.pi * t / 3.0))
    path = _write_csv(
        tmp_path / "deg.csv",
        ["time_s", "hip_flex_deg", "knee_flex_deg", "ankle_dorsi_deg"],
        np.column_stack([t, 88 * s, 98 * s, 15 * s]),
    )
    user = load_file(path)
    assert user.q[0, 1] / DEG == pytest.approx(98.0, abs=0.05)


# ----------------------------------------------------------------------------------------------------
# Bad files: each error names the problem


def _good_rows(n: int = 10):
    t = np.linspace(0.0, 1.0, n)
    return np.column_stack([t, np.linspace(88, 0, n), np.linspace(98, 0, n), np.linspace(15, 0, n)])


def test_error_missing_column(tmp_path):
    path = _write_csv(tmp_path / "f.csv", ["time", "hip_deg", "knee_deg"], _good_rows()[:, :3])
    with pytest.raises(ReferenceFileError, match=r"f\.csv: missing column\(s\) for ankle\. Accepted names"):
        load_file(path)
    path = _write_csv(tmp_path / "g.csv", ["hip_deg", "knee_deg", "ankle_deg"], _good_rows()[:, 1:])
    with pytest.raises(ReferenceFileError, match=r"missing column\(s\) for time"):
        load_file(path)


def test_error_nan(tmp_path):
    rows = _good_rows().astype(object)
    rows[4, 2] = "nan"
    path = _write_csv(tmp_path / "f.csv", ["time", "hip_deg", "knee_deg", "ankle_deg"], rows)
    # line 1 is the comment, line 2 the header, so data row 4 (0-based) is line 7
    with pytest.raises(ReferenceFileError, match=r"NaN in column 'knee_deg' at line 7"):
        load_file(path)


def test_error_non_monotonic_time(tmp_path):
    rows = _good_rows()
    rows[6, 0] = rows[5, 0]
    path = _write_csv(tmp_path / "f.csv", ["time", "hip_deg", "knee_deg", "ankle_deg"], rows)
    with pytest.raises(ReferenceFileError, match=r"time is not strictly increasing at line 9 \(t = 0\.5+\d* s after"):
        load_file(path)


def test_error_degrees_but_in_degrees_no(tmp_path):
    rows = _good_rows()
    cols = {"hip_flexion_r": rows[:, 1], "knee_angle_r": rows[:, 2], "ankle_angle_r": rows[:, 3]}
    path = _write_sto(tmp_path / "f.sto", rows[:, 0], cols, in_degrees=False)
    with pytest.raises(ReferenceFileError, match=r"values look like degrees but inDegrees=no: column 'hip_flexion_r'"):
        load_file(path)
    assert load_file(path, in_degrees=True, cutoff_hz=None).q[0, 0] / DEG == pytest.approx(88.0, abs=1e-9)


def test_error_radians_but_in_degrees_yes(tmp_path):
    rows = _good_rows()
    rows[:, 1:] = np.radians(rows[:, 1:])
    path = _write_sto(
        tmp_path / "f.sto",
        rows[:, 0],
        {"hip_flexion": rows[:, 1], "knee_angle": rows[:, 2], "ankle_angle": rows[:, 3]},
        in_degrees=True,
    )
    with pytest.raises(ReferenceFileError, match="values look like radians but the units say degrees"):
        load_file(path)


def test_error_format_problems(tmp_path):
    no_end = tmp_path / "f.sto"
    no_end.write_text("inDegrees=yes\ntime\thip\n0\t1\n")
    with pytest.raises(ReferenceFileError, match="no 'endheader' line"):
        load_file(no_end)
    rows = _good_rows().astype(object)
    rows[2, 1] = "abc"
    bad = _write_csv(tmp_path / "g.csv", ["time", "hip_deg", "knee_deg", "ankle_deg"], rows)
    with pytest.raises(ReferenceFileError, match=r"line 5, column 'hip_deg': cannot read 'abc' as a number"):
        load_file(bad)
    short = _write_csv(tmp_path / "h.csv", ["time", "hip_deg", "knee_deg", "ankle_deg"], _good_rows(3))
    with pytest.raises(ReferenceFileError, match="3 data rows; at least 4"):
        load_file(short)
    dup = _write_csv(
        tmp_path / "i.csv",
        ["time", "hip_deg", "hip_flexion_deg", "knee_deg", "ankle_deg"],
        np.column_stack([_good_rows()[:, :2], _good_rows()[:, 1:]]),
    )
    with pytest.raises(ReferenceFileError, match="columns 'hip_deg' and 'hip_flexion_deg' both give hip"):
        load_file(dup)
    with pytest.raises(ValueError, match=r"signs: unknown joint\(s\) \['toe'\]"):
        load_file(
            _write_csv(tmp_path / "j.csv", ["time", "hip_deg", "knee_deg", "ankle_deg"], _good_rows()),
            signs={"toe": -1},
        )


@pytest.mark.parametrize("suffix", [".sto", ".csv"])
def test_write_table_round_trips_through_read_table(tmp_path, suffix):
    data = np.column_stack([np.arange(5) * 1e-3, np.linspace(10.0, 90.0, 5), np.full(5, -1.0 / 3.0)])
    path = io.write_table(
        tmp_path / f"t{suffix}",
        ["time", "knee_flexion_r", "x"],
        data,
        name="a table",
        in_degrees=True,
        metadata={"units": "s; deg; 1"},
        fmt="%.17g",
    )
    table = io.read_table(path)
    assert table.columns == ("time", "knee_flexion_r", "x") and table.in_degrees is (True if suffix == ".sto" else None)
    np.testing.assert_array_equal(table.data, data)
    assert "units" in path.read_text()
    with pytest.raises(ValueError, match="cannot hold '='"):
        io.write_table(tmp_path / "u.sto", ["time"], data[:, :1], metadata={"units": "inDegrees=yes"})
    with pytest.raises(ValueError, match="3 columns"):
        io.write_table(tmp_path / "u.csv", ["time", "a", "b"], data[:, :2])


# ----------------------------------------------------------------------------------------------------
# Reliability review: duration, sample rate, joint ranges, units, file types, error types


def _two_second_file(ref, tmp_path, name="two_second_motion.csv") -> Path:
    m = ref.motion
    rows = np.column_stack([ref.t[m] * 2.0 / 3.0, np.degrees(ref.q[m][:, :3])])
    return _write_csv(tmp_path / name, ["time", "hip_flexion_deg", "knee_angle_deg", "ankle_angle_deg"], rows)


def test_user_file_keeps_its_duration_unless_asked(ref, tmp_path):
    """Fix 1: a 2 s motion stayed 2 s only with duration=None; the default stretched it to 3 s."""
    path = _two_second_file(ref, tmp_path)
    own = load_file(path)
    assert own.t_motion_end == pytest.approx(2.0) and own.q.shape == (3000, 6)
    assert own.phase_times == pytest.approx((0.66, 1.32))
    proc = own.meta["processing"]
    assert proc["duration_s"] == pytest.approx(2.0) and proc["original_duration_s"] == pytest.approx(2.0)
    assert proc["stretched"] is False and proc["stretch_factor"] == pytest.approx(1.0)
    np.testing.assert_allclose(own.q[own.motion][::2], ref.q[ref.motion][::3], atol=0.05 * DEG)
    stretched = load_file(path, duration=3.0)
    assert stretched.t_motion_end == pytest.approx(3.0) and stretched.q.shape == (4000, 6)
    proc = stretched.meta["processing"]
    assert proc["stretched"] is True and proc["stretch_factor"] == pytest.approx(1.5)
    assert proc["duration_s"] == pytest.approx(3.0) and proc["original_duration_s"] == pytest.approx(2.0)
    assert load().t_motion_end == pytest.approx(3.0)  # the shipped reference is unchanged
    with pytest.raises(ValueError, match="duration must be a finite number > 0"):
        load_file(path, duration=0.0)


def test_time_column_in_percent_is_refused_unless_stretched(tmp_path):
    t = np.linspace(0.0, 100.0, 21)
    s = 0.5 * (1.0 + np.cos(np.pi * t / 100.0))
    path = _write_csv(
        tmp_path / "pct.csv", ["time", "hip_deg", "knee_deg", "ankle_deg"], np.column_stack([t, 88 * s, 98 * s, 15 * s])
    )
    with pytest.raises(ReferenceFileError, match=r"pct\.csv: the motion lasts 100 s .* pass duration="):
        load_file(path)
    assert load_file(path, duration=3.0).t_motion_end == pytest.approx(3.0)


def test_resample_to_the_physics_rate(ref, tmp_path):
    """Fix 2: a reference at another rate ran the 1 ms plant at the wrong speed; resample() converts it."""
    fine = reference.resample(ref, 10_000.0)
    assert fine.q.shape == fine.qd.shape == fine.qdd.shape == (40000, 6)
    np.testing.assert_allclose(fine.t, np.arange(40000) / 10_000.0, atol=1e-12)
    assert fine.fs == pytest.approx(10_000.0) and fine.motion.sum() == 30001
    assert fine.t_motion_end == ref.t_motion_end and fine.phase_times == ref.phase_times
    assert fine.name == ref.name and fine.joint_names == ref.joint_names
    assert fine.meta["solver"] == ref.meta["solver"]  # the old provenance is kept
    (record,) = fine.meta["resampling"]
    assert record["from_fs_hz"] == pytest.approx(1000.0) and record["to_fs_hz"] == 10_000.0
    assert "cubic Hermite" in record["interpolation"]
    m = fine.motion
    # through the old samples, q' the derivative of q, q'' that of q'
    np.testing.assert_allclose(fine.q[m][::10], ref.q[ref.motion], atol=1e-12)
    np.testing.assert_allclose(fine.qd[m][::10], ref.qd[ref.motion], atol=1e-9)
    np.testing.assert_allclose(fine.qd[m], np.gradient(fine.q[m], fine.dt, axis=0, edge_order=2), atol=1e-3 * DEG)
    np.testing.assert_allclose(fine.qdd[m], np.gradient(fine.qd[m], fine.dt, axis=0, edge_order=2), atol=1e-9)
    np.testing.assert_allclose(fine.qdd[m][::10][2:-2], ref.qdd[ref.motion][2:-2], atol=0.5 * DEG)  # not the edges
    hold = ~m
    np.testing.assert_array_equal(fine.q[hold], np.broadcast_to(ref.q[-1], (hold.sum(), 6)))
    assert not fine.qd[hold].any() and not fine.qdd[hold].any()
    back = reference.resample(fine, 1000.0)
    assert back.q.shape == ref.q.shape and len(back.meta["resampling"]) == 2
    np.testing.assert_allclose(back.q, ref.q, atol=1e-12)
    np.testing.assert_allclose(back.qd, ref.qd, atol=1e-9)
    # the loader still gives the rate asked for; a 2 ms reference is brought to 1 ms
    coarse = load_file(_two_second_file(ref, tmp_path), fs=500.0)
    assert coarse.fs == pytest.approx(500.0) and coarse.t_motion_end == pytest.approx(2.0)
    assert reference.resample(coarse, 1000.0).q.shape == (3000, 6)
    with pytest.raises(ValueError, match=r"cannot resample reference 'default' to 333\.3 Hz: .*not a grid point"):
        reference.resample(ref, 333.3)
    with pytest.raises(ValueError, match="fs must be a finite number > 0"):
        reference.resample(ref, 0.0)


def test_check_ranges_names_joint_value_time_and_range(ref):
    """Fix 3: a reference outside the plant's joint range was not caught before the rollout."""
    wide = np.radians(np.tile([-30.0, 150.0], (6, 1)))
    assert reference.check_ranges(ref, wide) is None
    narrow = wide.copy()
    narrow[4] = np.radians([-5.0, 90.0])  # knee_l
    with pytest.raises(
        ReferenceFileError,
        match=r"reference 'default': knee_l = 9\d\.\d\d deg at t = 0 s is outside the joint range "
        r"\[-5\.00, 90\.00\] deg",
    ):
        reference.check_ranges(ref, narrow)
    with pytest.raises(ValueError, match=r"joint_range_rad must have shape \(6, 2\)"):
        reference.check_ranges(ref, wide[:3])


def _gait2392_like(ref, tmp_path, knee_sign: float, offset_deg: float) -> Path:
    """The shipped motion as a user's CSV (degrees), its knee times ``knee_sign`` plus ``offset_deg``: with an
    offset the knee crosses zero, so the reader's own "negative throughout" check cannot catch a wrong sign."""
    m = ref.motion
    q = np.degrees(ref.q[m][:, :3])
    q[:, 1] = knee_sign * q[:, 1] + offset_deg
    rows = np.column_stack([ref.t[m], q])[::10]
    return _write_csv(tmp_path / "gait2392.csv", ["time", "hip_flexion_deg", "knee_angle_deg", "ankle_angle_deg"], rows)


PLANT_RANGE = np.radians([[-30.0, 140.0], [-10.0, 160.0], [-50.0, 45.0]] * 2)  # human_exo's, canonical order


def test_a_sign_flipped_knee_gets_the_reference_flip_hint(ref, tmp_path):
    """A gait2392-style knee (flexion negative) whose standing end is slightly positive passes the reader and
    leaves the plant's range: the range error says it looks sign-flipped and names the config key."""
    path = _gait2392_like(ref, tmp_path, knee_sign=-1.0, offset_deg=5.0)
    user = load_file(path)
    with pytest.raises(ReferenceFileError) as info:
        reference.check_ranges(user, PLANT_RANGE)
    msg = str(info.value)
    assert "knee_r" in msg and "outside the joint range [-10.00, 160.00] deg" in msg, msg
    assert "looks sign-flipped" in msg and 'set scenario.reference_flip = ["knee"]' in msg, msg
    assert "\n" not in msg
    flipped = load_file(path, signs={"knee": -1})
    assert reference.check_ranges(flipped, PLANT_RANGE) is None  # the hint's fix works
    # A correct file flipped by mistake: the hint says to take the flip out again.
    wrong = load_file(_gait2392_like(ref, tmp_path, knee_sign=1.0, offset_deg=-5.0), signs={"knee": -1})
    with pytest.raises(ReferenceFileError, match='looks sign-flipped.*remove "knee" from scenario.reference_flip'):
        reference.check_ranges(wrong, PLANT_RANGE)
    # A reference merely too large for the range is not called sign-flipped.
    narrow = PLANT_RANGE.copy()
    narrow[[1, 4], 1] = np.radians(60.0)
    with pytest.raises(ReferenceFileError) as info:
        reference.check_ranges(ref, narrow)
    assert "sign-flipped" not in str(info.value)


def test_a_knee_flipped_by_mistake_is_told_to_remove_the_flip(ref, tmp_path):
    path = _gait2392_like(ref, tmp_path, knee_sign=1.0, offset_deg=0.0)  # flexion positive already
    with pytest.raises(ReferenceFileError, match="negative throughout.*remove 'knee' from scenario.reference_flip"):
        load_file(path, signs={"knee": -1})


def test_the_config_sets_a_reference_files_units_signs_and_cut_off(ref, tmp_path):
    """``scenario.reference_units``, ``reference_flip`` and ``reference_cutoff_hz`` reach the file reader; on the
    shipped (already processed) reference they are refused rather than ignored."""
    from sts_jax import scenario
    from sts_jax.config import loader as config

    m = ref.motion
    q = np.degrees(ref.q[m][:, :3]) * [1.0, -1.0, 1.0]  # knee flexion negative, no unit suffix
    path = _write_csv(tmp_path / "walk.csv", ["time", "hip", "knee", "ankle"], np.column_stack([ref.t[m], q])[::5])
    keys = {"reference": str(path), "reference_units": "deg", "reference_flip": ["knee"]}
    soft, sharp = (
        scenario.load_reference(config.from_dict({"scenario": {**keys, "reference_cutoff_hz": hz}}))
        for hz in (2.0, 12.0)
    )
    np.testing.assert_array_equal(soft.q, load_file(path, in_degrees=True, signs={"knee": -1}, cutoff_hz=2.0).q)
    assert soft.q[:, 1].max() > 80 * DEG and np.abs(soft.qdd).max() < np.abs(sharp.qdd).max()
    with pytest.raises(ReferenceFileError, match="cannot tell the units"):
        scenario.load_reference(config.from_dict({"scenario": {"reference": str(path)}}))
    for key, value in (("reference_flip", ["knee"]), ("reference_units", "rad"), ("reference_cutoff_hz", 3.0)):
        with pytest.raises(ValueError, match=f"scenario.{key} applies to a reference file"):
            scenario.load_reference(config.from_dict({"scenario": {key: value}}))


def test_units_consistent_across_the_file(tmp_path):
    """Fix 4: an ankle in degrees labelled _rad (peak under 2 pi) passed next to degree hip/knee columns."""
    rows = _good_rows()
    rows[:, 3] = np.linspace(5.0, 0.0, rows.shape[0])  # a 5 deg ankle: under 2 pi, but 5 rad is 286 deg
    odd = _write_csv(tmp_path / "odd.csv", ["time", "hip_deg", "knee_deg", "ankle_rad"], rows)
    with pytest.raises(ReferenceFileError, match=r"odd\.csv: .*column 'ankle_rad' spans 5 rad"):
        load_file(odd)
    rows[:, 3] = np.linspace(1.0, 0.0, rows.shape[0])  # 1 "rad": plausible alone, but the file is in degrees
    mixed = _write_csv(tmp_path / "mixed.csv", ["time", "hip_deg", "knee_deg", "ankle_rad"], rows)
    with pytest.raises(
        ReferenceFileError,
        match=r"mixed\.csv: columns disagree in units: 'ankle_rad' in radians .* but 'hip_deg', "
        r"'knee_deg' in degrees .* rename column 'ankle_rad'",
    ):
        load_file(mixed)
    all_rad = _write_csv(tmp_path / "all_rad.csv", ["time", "hip_rad", "knee_rad", "ankle_rad"], rows)
    with pytest.raises(
        ReferenceFileError,
        match=r"values look like degrees but the units say radians: column 'hip_rad' reaches "
        r"\|q\| = 88 \(> 2 pi rad\), so the file's angles are in degrees; also said to be in "
        r"radians: 'knee_rad', 'ankle_rad'",
    ):
        load_file(all_rad)
    big_knee = _good_rows()
    big_knee[:, 1:] = np.radians(big_knee[:, 1:])
    big_knee[:, 2] = np.linspace(2.8, 0.0, big_knee.shape[0])  # 160 deg of knee travel: implausible
    path = _write_csv(tmp_path / "knee.csv", ["time", "hip_rad", "knee_rad", "ankle_rad"], big_knee)
    with pytest.raises(
        ReferenceFileError,
        match=r"column 'knee_rad' spans 2\.8 rad \(> 2\.5 rad = 143 deg, "
        r"implausible for a sit-to-stand\)",
    ):
        load_file(path)
    over = _good_rows()
    over[:, 2] *= 5.0  # 490 "deg"
    path = _write_csv(tmp_path / "over.csv", ["time", "hip_deg", "knee_deg", "ankle_deg"], over)
    with pytest.raises(ReferenceFileError, match=r"column 'knee_deg' reaches \|q\| = 490 deg \(> 360\)"):
        load_file(path)


@pytest.mark.parametrize("name, sep", [("u.txt", ","), ("u.CSV", ","), ("tabs.txt", "\t"), ("spaces.TXT", " ")])
def test_txt_and_upper_case_extensions(tmp_path, name, sep):
    """Fix 5: .txt (documented) and upper-case extensions were not read."""
    rows = _good_rows()
    path = tmp_path / name
    path.write_text(
        sep.join(["time", "hip_deg", "knee_deg", "ankle_deg"])
        + "\n"
        + "\n".join(sep.join(f"{v:g}" for v in r) for r in rows)
        + "\n"
    )
    user = load_file(path, cutoff_hz=None)
    np.testing.assert_allclose(user.q[0] / DEG, [88, 98, 15, 88, 98, 15], atol=1e-9)


def test_upper_case_sto_and_unknown_extension(tmp_path):
    rows = _good_rows()
    cols = {"hip_flexion": rows[:, 1], "knee_angle": rows[:, 2], "ankle_angle": rows[:, 3]}
    user = load_file(_write_sto(tmp_path / "U.STO", rows[:, 0], cols, in_degrees=True), cutoff_hz=None)
    assert user.q[0, 1] / DEG == pytest.approx(98.0)
    xlsx = tmp_path / "u.xlsx"
    xlsx.write_bytes(b"PK\x03\x04")
    with pytest.raises(
        ReferenceFileError,
        match=r"u\.xlsx: unsupported file type '\.xlsx'; accepted: \.csv, \.txt, "
        r"\.sto, \.mot \(any case\)",
    ):
        load_file(xlsx)
    none = tmp_path / "noext"
    none.write_text("time,hip_deg\n")
    with pytest.raises(ReferenceFileError, match=r"noext: unsupported file type '\(no extension\)'"):
        load_file(none)


def test_every_bad_input_is_a_reference_file_error(tmp_path):
    """Fix 6: raw FileNotFoundError / UnicodeDecodeError / numpy and scipy errors escaped the loader."""
    missing = tmp_path / "nope.csv"
    with pytest.raises(ReferenceFileError, match=rf"^reference file not found: {re.escape(str(missing))}$"):
        load_file(missing)
    cases = {
        "binary.csv": (b"time,hip_deg\x00\x01\x02\n", r"binary\.csv: line 1 holds a NUL byte: a binary file"),
        "latin1.csv": (b"# angles in \xb0\ntime,hip_deg\n", r"latin1\.csv: line 1: byte 0xb0 is not UTF-8 text"),
        "empty.csv": (b"", r"empty\.csv: no header line"),
        "ragged.csv": (
            b"time,hip_deg,knee_deg,ankle_deg\n0,1,2\n",
            r"ragged\.csv: line 2 has 3 values but the "
            r"header has 4 columns",
        ),
        "short.csv": (
            b"time,hip_deg,knee_deg,ankle_deg\n" + b"".join(b"%g,90,90,10\n" % (k * 1e-4) for k in range(5)),
            r"short\.csv: the motion lasts 0\.0004 s: fewer than 4 samples at 1000 Hz",
        ),
        "close.csv": (
            b"time,hip_deg,knee_deg,ankle_deg\n0,90,90,10\n1e-12,89,89,9\n1,1,1,1\n2,0,0,0\n",
            r"close\.csv: time steps too close together at line 3 \(t = 9\.99\d*e-13 s after 0 s",
        ),
        "inf_time.csv": (
            b"time,hip_deg,knee_deg,ankle_deg\n-1e308,1,2,3\n0,1,2,3\n1e308,1,2,3\n1.5e308,1,2,3\n",
            r"inf_time\.csv: the time column runs from -1e\+308 to 1\.5e\+308 s",
        ),
    }
    for file_name, (content, message) in cases.items():
        path = tmp_path / file_name
        path.write_bytes(content)
        with pytest.raises(ReferenceFileError, match=message) as info:
            load_file(path)
        assert "\n" not in str(info.value), str(info.value)
    directory = tmp_path / "adir.csv"
    directory.mkdir()
    with pytest.raises(ReferenceFileError, match=r"adir\.csv: is a directory"):
        load_file(directory)
    assert issubclass(ReferenceFileError, ValueError)
    with pytest.raises(ValueError, match=r"cutoff_hz = 600 Hz must be below fs / 2 = 500 Hz"):
        load_file(tmp_path / "short.csv", cutoff_hz=600.0)


# ----------------------------------------------------------------------------------------------------
# Processing


def test_butterworth_removes_above_cutoff_keeps_below():
    fs = 1000.0
    t = np.arange(3001) / fs
    slow, fast = np.sin(2 * np.pi * 1.0 * t), np.sin(2 * np.pi * 20.0 * t)
    out = processing.lowpass(slow + fast, fs=fs)
    core = slice(500, 2500)
    np.testing.assert_allclose(out[core], slow[core], atol=2e-3)
    # the cutoff is the -6 dB point of the forward-backward filter
    tone = np.sin(2 * np.pi * 6.0 * t)
    assert np.abs(processing.lowpass(tone, fs=fs)[core]).max() == pytest.approx(0.5, abs=0.02)


def test_stretch_uses_velocities_scaled_by_time_factor():
    t = np.linspace(0.0, 1.0, 11)
    q = np.sin(t)[:, None]
    t_out, q_out = processing.stretch_resample(t, q, np.cos(t)[:, None], duration=3.0)
    assert t_out.size == 3001 and t_out[-1] == pytest.approx(3.0)
    np.testing.assert_allclose(q_out[:, 0], np.sin(t_out / 3.0), atol=1e-5)


# ----------------------------------------------------------------------------------------------------
# Figure


def test_plot_reference(ref, tmp_path):
    from sts_jax.report.figures import plot_reference

    out = tmp_path / "figs" / "reference.png"
    fig = plot_reference(ref, path=out)
    assert isinstance(fig, Figure)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.parent.iterdir()] == ["reference.png"]  # no temp file left behind
    ax = fig.axes[0]
    assert len(ax.lines) == 3 + 2  # three joints, two phase lines
    assert ax.get_xlim() == (0.0, 100.0)
    np.testing.assert_allclose(ax.lines[1].get_ydata()[0], 98.0, atol=2.0)
    fig2 = Figure()
    ax2 = fig2.add_subplot()
    assert plot_reference(ref, ax=ax2) is fig2


# ----------------------------------------------------------------------------------------------------
# The generator (needs OpenSim)

HAS_OPENSIM = importlib.util.find_spec("opensim") is not None
COARSE_TOL_RMS_DEG = 0.3
"""Coarse (25-interval) versus shipped (100-interval) reference: RMS difference per joint, deg."""
COARSE_TOL_MAX_DEG = 0.6


@pytest.mark.skipif(not HAS_OPENSIM, reason="needs the opensim extra (pip install 'sts_jax[opensim]')")
def test_generator_reproduces_shipped_file(tmp_path):
    out = tmp_path / "coarse.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "sts_jax.reference.generate", "--coarse", "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert out.with_suffix(".json").exists() and (tmp_path / "coarse_moco_solution.sto").exists()
    t_new, q_new, qd_new, _, meta = read_reference(out)
    t_ref, q_ref, _, _, meta_ref = read_reference(SHIPPED)
    np.testing.assert_allclose(t_new, t_ref, atol=1e-9)
    diff = (q_new - q_ref) / DEG
    assert np.all(np.sqrt(np.mean(diff**2, axis=0)) < COARSE_TOL_RMS_DEG), np.sqrt(np.mean(diff**2, axis=0))
    assert np.all(np.abs(diff).max(axis=0) < COARSE_TOL_MAX_DEG), np.abs(diff).max(axis=0)
    assert meta["solver"]["success"] and meta["solver"]["mesh_intervals"] == 25
    # the same problem, apart from the mesh
    assert meta["problem"] == meta_ref["problem"] and meta["model"] == meta_ref["model"]
    json.dumps(meta)


def _motion_columns(r: reference.Reference):
    idx = [r.index(j) for j in ("hip_r", "knee_r", "ankle_r")]
    m = r.motion
    return r.t[m], r.q[m][:, idx], r.qd[m][:, idx], r.qdd[m][:, idx]


@pytest.mark.skipif(not HAS_OPENSIM, reason="needs the opensim extra (pip install 'sts_jax[opensim]')")
def test_centre_of_pressure_from_newton_euler_equals_the_one_from_the_ankle_torque():
    """Two independent routes to where the floor pushes on a welded foot: the whole body's momentum balance
    (no joint torque in it) and the foot's moment balance about the ankle with the inverse-dynamics torque."""
    from sts_jax.plant import anthropometry as anth
    from sts_jax.reference.moco_model import ground_reaction, inverse_dynamics, mass_kinematics
    from sts_jax.reference.settings import MocoSettings

    settings = MocoSettings()
    t, q, qd, qdd = _motion_columns(load("balance"))
    gr = ground_reaction(settings, t, q)
    tau_ankle = inverse_dynamics(settings, q, qd, qdd)[:, 2]
    kin = mass_kinematics(settings, q[:1])
    foot = int(np.argmin(kin["body_com"][0, :, 1]))  # the welded foot: the lowest body
    m_f, x_f = kin["mass"][foot], kin["body_com"][0, foot, 0]
    fx, fy = gr["force"][:, 0], gr["force"][:, 1]
    cop_from_ankle = (x_f * m_f * anth.G - tau_ankle - anth.ANKLE_HEIGHT * fx) / fy
    inner = slice(10, -10)  # one-sided differences at the ends
    np.testing.assert_allclose(gr["cop_x"][inner], cop_from_ankle[inner], atol=1e-4)
    np.testing.assert_allclose(fy[inner], kin["mass"].sum() * anth.G, rtol=0.15)  # about the weight


@pytest.mark.skipif(not HAS_OPENSIM, reason="needs the opensim extra (pip install 'sts_jax[opensim]')")
def test_balance_reference_keeps_the_com_over_the_feet_after_it_leaves_the_seat():
    from sts_jax.reference.generate import balance_check
    from sts_jax.reference.moco_model import mass_kinematics
    from sts_jax.reference.settings import BalanceSettings, MocoSettings

    bal = BalanceSettings()
    checks = {}
    for name in ("default", "balance"):
        t, q, _, _ = _motion_columns(load(name))
        checks[name] = balance_check(MocoSettings(), t, q, bal)
    ok, old = checks["balance"], checks["default"]
    assert ok["com_inside_support_min_m"] >= bal.margin_m - 1e-3, ok
    assert ok["cop_inside_support_min_m"] > 0.0 and ok["vertical_force_min_n"] > 0.0, ok
    assert ok["friction_ratio_max"] < 0.3, ok
    assert old["com_inside_support_min_m"] < -0.03, old  # the default's CoM is behind the heels: a free foot tips
    assert load("balance").meta["balance_check"] == ok  # the shipped metadata states the same check
    # before a third of the motion, the pelvis stays on the seat (within the clearance, after the 6 Hz filter)
    t, q, _, _ = _motion_columns(load("balance"))
    before = t < bal.from_fraction * t[-1] - 0.1
    hip = mass_kinematics(MocoSettings(), q[before][::20])["hip"][:, 1]
    assert np.ptp(hip) < 2.0 * bal.seat_clearance_m + 0.005, np.ptp(hip)


@pytest.mark.skipif(not HAS_OPENSIM, reason="needs the opensim extra (pip install 'sts_jax[opensim]')")
def test_opensim_model_signs_and_masses():
    import opensim as osim

    from sts_jax.plant.anthropometry import lumped_chain
    from sts_jax.reference.moco_model import build_model, static_torques
    from sts_jax.reference.settings import MocoSettings

    settings = MocoSettings()
    model = build_model(settings)
    state = model.initSystem()
    assert model.getTotalMass(state) == pytest.approx(sum(b.mass for b in lumped_chain().values()))
    model.getCoordinateSet().get("ankle_angle").setValue(state, 15 * DEG)
    model.realizePosition(state)
    knee_in_ground = model.getBodySet().get("thigh").getPositionInGround(state)
    assert knee_in_ground.get(0) > 0.1  # dorsiflexion tilts the shank forward
    model.getCoordinateSet().get("hip_flexion").setValue(state, 30 * DEG)
    model.realizePosition(state)
    trunk_top = model.getBodySet().get("pelvis").findStationLocationInGround(state, osim.Vec3(0, 0.5, 0))
    hip = model.getBodySet().get("pelvis").getPositionInGround(state)
    assert trunk_top.get(0) > hip.get(0)  # hip flexion leans the trunk forward
    seated = static_torques(settings, np.radians([[88.0, 98.0, 15.0]]))[0]
    assert seated[1] < -100.0 and seated[2] > 50.0  # knee extensors and ankle dorsiflexors hold the crouch
    limits = np.array([settings.torque_limits_nm[j] for j in ("hip", "knee", "ankle")])
    assert np.all(np.abs(seated) < limits)


def test_a_trajectory_file_too_large_is_refused_before_it_is_read(tmp_path):
    """A 174 MB file used to be parsed with 2 GB of memory; past the cap it is one line, read from its size."""
    from sts_jax.reference import io as ref_io

    big = tmp_path / "big.csv"
    with big.open("wb") as f:  # sparse: the size is there, the bytes are not
        f.truncate(100 * 2**20)
    with pytest.raises(ref_io.ReferenceFileError, match=r"^big\.csv: 100.0 MiB, more than the 64 MiB a trajectory"):
        ref_io.read_text(big)
