"""Software in the loop: the exported controller in its own process against native MuJoCo on the wall clock.

A short rise (0.3 s at 1 kHz, two runs) on the default scheduler: what is checked is behaviour, not timing
(this machine's timing is the report's business). The clean run is the offline rollout exactly up to its first
deadline miss (and all through when there is none); the injected late reply and dropped sample are deadline
misses the plant answers by holding its last command; the sensor spike is the safety layer's torque-rate fault;
the stuck encoder trips it into its safe state.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sts_jax.export import sil

ROOT = Path(__file__).resolve().parents[1]
HYBRID = ROOT / "results" / "paper" / "controllers" / "Hybrid.json"
INJECT = {"late": 100, "drop": 150, "spike": 200, "stuck": 250}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sil")
    res = sil.report(HYBRID, out, "numpy", 0.3, INJECT, realtime=False)
    return out, res


def test_the_report_is_written_with_every_section(run):
    out, res = run
    assert json.loads((out / "sil_report.json").read_text()) == res
    md = (out / "sil_report.md").read_text()
    assert "## Timing" in md and "## Injected faults" in md and "deadline misses" in md
    assert res["samples"] == 300 and res["control_hz"] == pytest.approx(1000.0)
    for run_name in ("clean", "faults"):
        t = res[run_name]["timing"] if run_name == "clean" else res["faults"]["timing"]
        assert t["latency"]["samples"] + t["deadline_misses"] >= 300 - 1
        assert set(t["latency"]) == {"samples", "median_us", "p99_us", "p99_9_us", "max_us"}
    # the export it ran carries the hardware's limits (the committed file predates them)
    ran = json.loads((out / "Hybrid.json").read_text())
    assert ran["safety"]["max_torque_rate_Nm_per_s"] == 5000.0 and ran["start"]["trigger"] == "command"
    assert res["machine"]["cores"] >= 1 and "shared" in res["machine"]["note"]


def test_the_clean_run_is_the_offline_rollout(run):
    out, res = run
    v = res["clean"]["vs_offline"]
    assert v["identical_up_to_first_miss"]
    if v["first_deadline_miss"] is None:
        assert v["identical"] and v["max_abs_dq_rad"] == 0.0
    assert res["clean"]["faults"] == 0
    assert res["clean"]["vs_study_rollout"]["max_abs_dq_rad"] < 1e-6 or v["first_deadline_miss"] is not None


def test_injected_faults_and_the_safety_layers_response(run):
    out, res = run
    with np.load(out / "sil_faults.npz") as z:
        tau, miss, codes = z["tau"], z["miss"], z["codes"]
    resp = res["faults"]["response"]
    for kind in ("late", "drop"):
        k = INJECT[kind]
        assert resp[kind]["deadline_missed"] and miss[k]
        np.testing.assert_array_equal(tau[k], tau[k - 1])  # the plant held its last command
    k = INJECT["spike"]
    if not miss[k]:
        assert resp["spike"]["safety_layer"] == "torque_rate" and codes[k] == 5
        if not miss[k - 1]:
            np.testing.assert_array_equal(tau[k], tau[k - 1])  # the law's last good command
    # the controller's own count, whatever the plant's deadlines did: the spike, one torque-rate fault; the
    # stuck encoder, a joint-range fault every sample from 250 on, tripping the safe state (hold) at the fifth
    after = resp["after_all"]
    assert after["fault_counts"] == {"torque_rate": 1, "joint_range": 50}
    assert "knee_r" in after["tripped"] and "5 faulty samples in a row" in after["tripped"]
    # every reply from 250 on is the last good command (sample 249's), held to the end
    assert len({tuple(t) for t, m in zip(tau[250:], miss[250:]) if not m}) == 1
    assert res["faults"]["timing"]["stale_replies_discarded"] >= 1  # the late reply, thrown away


def test_bad_input_is_one_line(tmp_path):
    with pytest.raises(ValueError, match="--inject: 'jam:5' is not late:K, drop:K, spike:K or stuck:K"):
        sil.parse_inject("late:3,jam:5")
    bad = tmp_path / "Hybrid.json"
    bad.write_text("{}")
    out = subprocess.run(
        [sys.executable, "-m", "sts_jax.export.sil", "--controller", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0
    assert out.stderr.startswith("error: Hybrid.json: schema None")
