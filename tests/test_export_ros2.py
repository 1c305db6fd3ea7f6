"""The ros2_control-style parameter file: valid YAML whose numbers are the export's exactly, and the command
lines that write an export's hardware files (the YAML, the C files) from a study's results."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sts_jax.export import c_source, limits, ros2, runtime

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ROOT / "results" / "paper" / "controllers"


@pytest.mark.parametrize(
    "src", [CONTROLLERS / "Hybrid.json", CONTROLLERS / "PID.json", ROOT / "results/tvlqr/controllers/TVLQR_paper.json"]
)
def test_the_yaml_holds_the_export_exactly(src, tmp_path):
    yaml = pytest.importorskip("yaml", reason="PyYAML (to read the file back) is not installed")
    path = limits.harden_file(src, tmp_path)
    ctrl = runtime.load(path)
    doc = yaml.safe_load(ros2.write(path, tmp_path).read_text())
    node = c_source.prefix_of(path.stem)
    assert doc["controller_manager"]["ros__parameters"]["update_rate"] == 1000
    assert doc["controller_manager"]["ros__parameters"][node]["type"] == ros2.CONTROLLER_TYPE
    p = doc[node]["ros__parameters"]
    assert p["joints"] == list(ctrl.joints) and p["kind"] == ctrl.kind and p["samples"] == ctrl.samples
    assert p["command_interfaces"] == ["effort"] and p["state_interfaces"] == ["position", "velocity"]
    np.testing.assert_array_equal(p["torque_limit_Nm"], ctrl.tau_limit)
    s = p["safety"]
    np.testing.assert_array_equal(s["joint_range_lower_rad"], ctrl.safety["joint_range_rad"][:, 0])
    np.testing.assert_array_equal(s["joint_range_upper_rad"], ctrl.safety["joint_range_rad"][:, 1])
    assert s["max_torque_rate_Nm_per_s"] == 5000.0 and s["safe_state"] == "hold" and s["trip_after_samples"] == 5
    assert p["start"] == {"trigger": "command", "event_sample": 0}
    if ctrl.kind == "hybrid":
        K = np.reshape(p["lqr"]["K_row_major"], (p["lqr"]["K_rows"], p["lqr"]["K_cols"]))
        np.testing.assert_array_equal(K, ctrl.K)  # bit for bit
        np.testing.assert_array_equal(p["pid"]["ki_Nm_per_rad_s"], ctrl.ki)
    if ctrl.kind == "tvlqr":
        assert p["arrays"]["K_shape"] == [ctrl.samples, 6, 12] and "lqr" not in p and "pid" not in p
    assert (tmp_path / p["arrays"]["file"]).exists()


def test_the_command_lines_write_the_hardware_files(tmp_path):
    hw = tmp_path / "exo.toml"
    hw.write_text('[hardware]\nsafe_state = "zero"\nmax_speed_deg_s = 200\n')
    out = tmp_path / "hybrid"
    for module, extra in (("sts_jax.export.ros2", []), ("sts_jax.export.c_source", ["--check"])):
        r = subprocess.run(
            [sys.executable, "-m", module, "--controller", str(CONTROLLERS / "Hybrid.json"), "--out", str(out)]
            + ["--hardware", str(hw), *extra],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        if module.endswith("c_source") and r.returncode and "cc" in r.stderr and "No such file" in r.stderr:
            pytest.skip("no C compiler")
        assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} >= {"Hybrid.json", "Hybrid.npz", "Hybrid.yaml", "Hybrid.h", "Hybrid.c"}
    doc = json.loads((out / "Hybrid.json").read_text())
    assert doc["safety"]["safe_state"] == "zero" and doc["safety"]["max_speed_rad_s"] == pytest.approx(np.deg2rad(200))
    assert "#define SAFE_ZERO 1" in (out / "Hybrid.c").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text("[hardware]\nsafe_state = 3\n")
    r = subprocess.run(
        [sys.executable, "-m", "sts_jax.export.ros2", "--controller", str(CONTROLLERS / "Hybrid.json")]
        + ["--out", str(out), "--hardware", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert r.returncode == 2 and r.stderr.strip() == "error: hardware.safe_state must be a string, got 3"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[hardware]\nbrakes = true\n", "unknown key hardware.brakes"),
        ('[hardware]\nsafe_state = "coast"\n', "hardware.safe_state = 'coast' is not one of 'hold', 'zero'"),
        ("[hardware]\ntrip_after_samples = 0\n", "hardware.trip_after_samples must be >= 1"),
        ("[hardware]\ntrip_after_samples = 2.5\n", "hardware.trip_after_samples must be an integer, got 2.5"),
    ],
)
def test_a_bad_hardware_table_is_one_line_naming_the_key(text, message, tmp_path):
    path = tmp_path / "exo.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        limits.load_hardware(path)
    path.write_text("[scenario]\nname = 'x'\n")
    assert limits.load_hardware(path) == limits.Hardware()
