"""The scale-out benchmark (``python -m sts_jax.bench.scaling``) on forced CPU devices: batches sharded over two
devices of one process, and split over two processes on ``jax.distributed``, give the one-device results bit
for bit, in order (a batch of 3 pads to 4 on two devices). Each device count is a worker subprocess (the device
count is fixed when JAX starts); the planar backend, 30-step rollouts and one batch size keep it small: what is
under test is how batches are laid out, and the benchmark's report of it. Speed is not asserted."""

import contextlib
import json
import os
import subprocess
import sys
import time

import pytest

from sts_jax.bench import scaling


def test_two_devices_and_two_processes_give_the_one_device_results_bit_for_bit(tmp_path, capsys):
    out = tmp_path / "scaling.json"
    args = ["--devices", "2", "--total-batch", "3", "--scalings", "strong", "--backends", "planar", "--steps", "30"]
    args += ["--repeats", "1", "--dtype", "float64", "--platform", "cpu", "--out", str(out)]
    assert scaling.main(args) == 0
    doc = json.loads(out.read_text())
    assert doc["schema"] == scaling.SCHEMA and doc["finished"] is True and doc["config"]["devices"] == [1, 2]
    assert doc["machine"]["platform"] == "cpu" and doc["machine"]["device_kind"] == "cpu"
    runs = {(r["mode"], r["devices"]): r for r in doc["runs"]}
    assert set(runs) == {("one_process", 1), ("one_process", 2), ("per_device", 2)}
    assert runs[("per_device", 2)]["processes"] == 2 and runs[("one_process", 2)]["processes"] == 1
    rows = doc["scaling"]
    assert {(r["mode"], r["devices"], r["workload"]) for r in rows} == {
        (m, k, w) for m, k in runs for w in scaling.WORKLOADS
    }
    for r in rows:
        assert r["scaling"] == "strong" and r["batch"] == 3 and r["steps_per_s"] > 0 and r["speedup"] > 0
        if r["devices"] == 1:
            assert r["speedup"] == 1.0 and r["equal_to_one_device"] is None
        else:  # the ensemble's members (each its own wearer and loop) and the alpha grid, every lane bit for bit
            assert r["equal_to_one_device"] is True and r["max_rel_diff"] == 0.0, r
    assert "per_device" in capsys.readouterr().out  # the printed table


def test_weak_scaling_compares_k_devices_with_one_device_at_the_per_device_batch():
    cfg = scaling.ScalingConfig(devices=(2, 4), per_device_batch=8, total_batch=16, backends=("planar",))
    assert cfg.devices == (1, 2, 4) and cfg.all_batches() == [8, 16, 32]

    def run(mode, k, rates):
        cases = [
            {"backend": "planar", "workload": "alpha_grid", "batch": b, "steps_per_s": v} for b, v in rates.items()
        ]
        return {"mode": mode, "devices": k, "cases": cases}

    runs = [run("one_process", 1, {8: 100.0, 16: 150.0, 32: 160.0}), run("one_process", 2, {16: 190.0})]
    runs.append(run("per_device", 4, {16: 300.0, 32: 360.0}))
    got = {(r["mode"], r["devices"], r["scaling"]): r["speedup"] for r in scaling.speedups(cfg, runs)}
    assert got[("one_process", 1, "weak")] == 1.0 and got[("one_process", 1, "strong")] == 1.0
    assert got[("one_process", 2, "weak")] == pytest.approx(1.9)  # 16 on 2 devices against 8 on one
    assert got[("one_process", 2, "strong")] == pytest.approx(190.0 / 150.0)  # 16 against 16
    assert got[("per_device", 4, "weak")] == pytest.approx(3.6) and got[("per_device", 4, "strong")] == 2.0


@pytest.mark.parametrize(
    "args,message",
    [
        (["--devices", "0"], "devices"),
        (["--backends", "bullet"], "backends"),
        (["--steps", "5000"], "steps"),
        (["--modes", "threads"], "modes"),
        (["--scalings", "sideways"], "scalings"),
    ],
)
def test_bad_options_are_one_line_before_any_worker(tmp_path, capsys, args, message):
    out = tmp_path / "scaling.json"
    assert scaling.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err
    assert not out.exists()


def test_a_batch_no_device_can_hold_is_refused_before_any_worker():
    """``--total-batch 1000000000`` took every byte until the kernel killed the worker; now it is one line, exit
    2, by the estimate that matches the measured footprint (1.0 MB per 4000-step float64 rollout)."""
    assert scaling.batch_bytes(1, 4000, "float64") == pytest.approx(1.0e6, rel=0.2)
    scaling.check_memory(scaling.ScalingConfig(), "cpu")  # the defaults fit this machine
    with pytest.raises(ValueError, match=r"^batch 1000000000: 1000-step float32 rollouts need about"):
        scaling.check_memory(scaling.ScalingConfig(total_batch=10**9, steps=1000, dtype="float32"), "cpu")
    assert scaling.main(["--total-batch", str(10**9)]) == 2
    with pytest.raises(ValueError, match="timeout_s: a finite number of seconds > 0"):
        scaling.ScalingConfig(timeout_s=-5.0)


def test_a_worker_dies_with_its_parent_and_a_dead_runs_folder_is_removed(tmp_path, monkeypatch):
    """A benchmark killed with SIGKILL used to leave its workers running as orphans and its folder behind."""
    from sts_jax.report.write import pid_alive

    ready, child_py, parent_py = tmp_path / "ready", tmp_path / "child.py", tmp_path / "parent.py"
    child_py.write_text(
        "import sys, time\nfrom sts_jax.bench import scaling\n"
        "scaling.exit_with_parent(0.1)\nopen(sys.argv[1], 'w').close()\ntime.sleep(60)\n"
    )
    parent_py.write_text(
        "import os, subprocess, sys, time\n"
        "p = subprocess.Popen([sys.executable, sys.argv[1], sys.argv[2]], start_new_session=True)\n"
        "while not os.path.exists(sys.argv[2]):\n    time.sleep(0.05)\n"
        "print(p.pid, flush=True)\ntime.sleep(60)\n"
    )
    code = f"import runpy, sys; sys.argv = ['p', {str(child_py)!r}, {str(ready)!r}]; runpy.run_path({str(parent_py)!r})"
    with subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) as parent:
        child = int(parent.stdout.readline())
        parent.kill()
        parent.wait()
    deadline = time.monotonic() + 10
    while pid_alive(child) and time.monotonic() < deadline:
        with contextlib.suppress(ChildProcessError):
            os.waitpid(child, os.WNOHANG)
        time.sleep(0.1)
    assert not pid_alive(child)
    monkeypatch.setattr(scaling.tempfile, "gettempdir", lambda: str(tmp_path))
    dead, alive = tmp_path / f"{scaling._TMP_PREFIX}{parent.pid}_x", tmp_path / f"{scaling._TMP_PREFIX}{os.getpid()}_y"
    for d in (dead, alive):
        (d / "sub").mkdir(parents=True)
    scaling._remove_stale_folders()
    assert not dead.exists() and alive.exists()
