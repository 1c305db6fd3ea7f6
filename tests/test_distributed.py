"""Two processes on ``jax.distributed`` (localhost, gloo) give one process's results bit for bit, in batch order:
an ensemble evaluation, an ensemble grid and an alpha grid, on a small planar problem.

Every process runs :data:`SCRIPT` (subprocesses: ``jax.distributed`` starts once per process, before any
computation), each with one CPU device, so a batch is split over the two processes' devices. Every process
saves what it got; the test compares each with the single-process run's. Both are killed at a deadline, so a
hung collective fails the test instead of hanging it.
"""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

REFERENCE = Path(__file__).resolve().parents[1] / "sts_jax" / "reference" / "data" / "default.csv"
DEADLINE_S = 240  # every process of a run, together; a run here takes well under a minute

SCRIPT = textwrap.dedent(f"""
    import json, sys
    import jax, numpy as np
    jax.config.update("jax_enable_x64", True)
    from sts_jax.tuning import distributed
    multi = distributed.initialize()
    from sts_jax import scenario
    from sts_jax.config import loader as config
    from sts_jax.controllers import presets
    from sts_jax.controllers.pid_lqr import LQRParams, PIDParams, hybrid
    from sts_jax.tuning import ensemble, evaluator as tuning
    cfg = config.from_dict({{
        "scenario": {{"backend": "planar", "reference": {str(REFERENCE)!r}, "motion_duration_s": 1.5,
                     "hold_s": 0.25}},
        "ensemble": {{"size": 3}},
    }})
    scn = scenario.build(cfg)
    # The Hybrid of ten times the paper's PID gains (which keep this short rise up) and a PD-shaped state
    # feedback of the same gains: no LQR design, whose compile would double the test's time (what is under test
    # is how batches are laid out over processes, not the law).
    p = presets.paper_pid("pid")
    pid = PIDParams(10 * p.kp, 10 * p.ki, 10 * p.kd)
    lqr = LQRParams(np.hstack([np.diag(pid.kp), np.diag(pid.kd)]), np.zeros(6))
    base = tuning.as_hybrid(0.5, pid, lqr)
    ev = tuning.Evaluator(scn, hybrid(), chunk=3)  # 5 alphas: 2 chunks, each padded to 4 rows on 2 devices
    grid = tuning.alpha_grid_search(ev, base, np.linspace(0.0, 1.0, 5))
    members = ensemble.sample(scn, cfg.ensemble, cfg.ensemble.test_seed)  # 3: padded to 4 on 2 devices
    rows = tuning.stack([base._replace(alpha=jax.numpy.asarray(a)) for a in (0.2, 0.8)])
    per_row = ensemble.grid(ev, members, rows)  # ensemble.evaluate of each row
    out = {{f"alpha_{{k}}": np.asarray(v) for k, v in grid._asdict().items()}}
    for i, c in enumerate(per_row):
        out.update({{f"grid{{i}}_{{k}}": np.asarray(v) for k, v in c._asdict().items()}})
    np.savez(sys.argv[1], **out)
    print(json.dumps({{"multi": multi, "processes": jax.process_count(), "process": jax.process_index(),
                      "devices": len(jax.devices()), "chunk": ev.padded_chunk}}))
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


class Run(NamedTuple):
    """One run of :data:`SCRIPT`: its processes and where each saves its arrays."""

    processes: list[subprocess.Popen]
    outputs: list[Path]


def _start(tmp_path: Path, processes: int, devices: int) -> Run:
    """Start :data:`SCRIPT` in ``processes`` processes (1: without ``jax.distributed``) of ``devices`` CPU
    devices each."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    for name in ("STS_JAX_COORDINATOR", "STS_JAX_NUM_PROCESSES", "STS_JAX_PROCESS_ID", "STS_JAX_DISTRIBUTED"):
        env.pop(name, None)
    port = _free_port()
    run = Run([], [])
    for i in range(processes):
        if processes > 1:
            env.update(
                STS_JAX_COORDINATOR=f"localhost:{port}", STS_JAX_NUM_PROCESSES=str(processes), STS_JAX_PROCESS_ID=str(i)
            )
        out = tmp_path / f"{processes}x{devices}-{i}.npz"
        run.outputs.append(out)
        run.processes.append(
            subprocess.Popen(
                [sys.executable, "-c", SCRIPT, str(out)],
                env=dict(env),
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                start_new_session=True,  # a process group of its own: killed whole at the deadline
            )
        )
    return run


def _results(runs: list[Run], deadline: float) -> list[list[tuple[dict, dict]]]:
    """Each run's (info, arrays) per process; every process still running at ``deadline`` (and on any failure,
    every one) is killed."""
    try:
        out = []
        for run in runs:
            got = []
            for p, path in zip(run.processes, run.outputs):
                try:
                    stdout, stderr = p.communicate(timeout=max(deadline - time.monotonic(), 1.0))
                except subprocess.TimeoutExpired:
                    pytest.fail(f"a process of a {len(run.processes)}-process run was still running at the deadline")
                assert p.returncode == 0, stderr[-3000:]
                with np.load(path) as z:
                    got.append((json.loads(stdout.strip().splitlines()[-1]), {k: z[k] for k in z.files}))
            out.append(got)
        return out
    finally:
        for run in runs:
            for p in run.processes:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGKILL)
                p.communicate()


def test_two_processes_give_the_one_process_results_bit_for_bit(tmp_path):
    # The reference: one process with two devices, so that each device runs the same rows as in the pair (with
    # one device, a per-joint sum over time can differ in its last bit: XLA reduces a (3, T) batch otherwise
    # than a (2, T) one).
    runs = [_start(tmp_path, 1, 2), _start(tmp_path, 2, 1)]
    [(info1, one)], pair = _results(runs, time.monotonic() + DEADLINE_S)
    assert info1 == {"multi": False, "processes": 1, "process": 0, "devices": 2, "chunk": 4}
    for i, (info, got) in enumerate(pair):
        assert info == {"multi": True, "processes": 2, "process": i, "devices": 2, "chunk": 4}
        assert set(got) == set(one)
        for k in one:
            assert got[k].shape == one[k].shape and got[k].dtype == one[k].dtype, k
            assert np.array_equal(got[k], one[k]), (i, k, got[k], one[k])  # bit for bit, in batch order
    # Rows differ, and some stand, so an order or padding mix-up could not pass unseen.
    assert len(set(one["alpha_rmse_total"].tolist())) == 5 and len(set(one["grid0_rmse_total"].tolist())) == 3
    assert not one["alpha_diverged"].all() and not one["grid0_diverged"].all()


def test_the_environment_says_which_run_a_process_joins():
    from sts_jax.tuning import distributed

    env = {"STS_JAX_COORDINATOR": "host0:1234", "STS_JAX_NUM_PROCESSES": "4", "STS_JAX_PROCESS_ID": "3"}
    assert distributed.requested(env)
    assert distributed.settings(env) == {"coordinator_address": "host0:1234", "num_processes": 4, "process_id": 3}
    assert not distributed.requested({}) and distributed.settings({}) == {}
    assert not distributed.requested({**env, "STS_JAX_DISTRIBUTED": "0"})  # switched off
    assert distributed.requested({"STS_JAX_DISTRIBUTED": "1"})  # JAX detects the rest (SLURM, ...)
    assert distributed.settings({"STS_JAX_DISTRIBUTED": "1", "STS_JAX_PROCESS_ID": "1"}) == {"process_id": 1}
    for bad, says in [
        ({"STS_JAX_COORDINATOR": "host0:1234", "STS_JAX_NUM_PROCESSES": "2"}, "STS_JAX_PROCESS_ID"),
        ({**env, "STS_JAX_COORDINATOR": "host0"}, "host:port"),
        ({**env, "STS_JAX_NUM_PROCESSES": "two"}, "STS_JAX_NUM_PROCESSES='two'"),
        ({**env, "STS_JAX_PROCESS_ID": "4"}, "STS_JAX_PROCESS_ID=4"),
    ]:
        with pytest.raises(ValueError, match=re.escape(says)):
            distributed.settings(bad)
    assert not distributed.initialize({})  # nothing asked: nothing started (one process)


def test_a_process_that_cannot_reach_its_coordinator_stops_in_one_line(tmp_path):
    """Process 1 of a run whose coordinator never answers: one line naming the address, exit 2, within the wait
    STS_JAX_INIT_TIMEOUT_S sets (it used to outlive SIGTERM and die at about 310 s in an abort)."""
    from sts_jax.tuning import distributed

    with pytest.raises(ValueError, match=r"STS_JAX_INIT_TIMEOUT_S='0': must be a finite number"):
        distributed.init_timeout({"STS_JAX_INIT_TIMEOUT_S": "0"})
    assert distributed.init_timeout({}) == distributed.INIT_TIMEOUT_S
    port = _free_port()  # nothing listens there
    env = {
        **os.environ,
        "STS_JAX_COORDINATOR": f"localhost:{port}",
        "STS_JAX_NUM_PROCESSES": "2",
        "STS_JAX_PROCESS_ID": "1",
        "STS_JAX_INIT_TIMEOUT_S": "2",
        "JAX_PLATFORMS": "cpu",
    }
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-m", "sts_jax.tune", "--quick", "--no-video", "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert res.returncode == 2, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: STS_JAX_COORDINATOR=localhost:{port}: nothing answers")
    assert time.monotonic() - t0 < 60 and not (tmp_path / "out").exists()
