"""Software in the loop, in real time: an exported controller in its own process against native MuJoCo at its
control rate on the wall clock, and a report of what happened.

``python -m sts_jax.export.sil --controller results/paper/controllers/Hybrid.json --out results/hardware/sil``

1. The export is given the ``[hardware]`` defaults' ``safety`` and ``start`` blocks where it has none
   (:func:`sts_jax.export.limits.harden`) and written into ``--out`` as the file both sides run.
2. The controller process (:mod:`sts_jax.export.sil_controller`: the NumPy runtime, or with ``--law c`` the
   compiled C law through ``ctypes``) is started and connected by a Unix socket pair.
3. The plant (this process: ``mujoco.mj_step`` on the export's MJCF, joints and actuators mapped by name) runs
   a real-time loop: at each tick T_k = T_0 + k dt it reads the joints, sends the sample (time stamp k dt) and
   polls for the command until the deadline T_k + ``deadline`` (default 0.9 dt: the rest of the period is the
   physics step); a command in time is applied, a missing one is a deadline miss and the last command is held
   (what a motor drive does); then it steps the physics and sleeps (the last 0.2 ms spinning) to T_{k+1}.
   100 ticks of pings (no law, no physics) come first, so both processes are awake and in step at sample 0;
   the controller sleeps between samples and polls from 0.15 ms before the next is due (a sleeping CPU of a
   virtual machine wakes late). Sample 0 carries the start command.
4. Two runs: ``clean`` (nothing injected) and ``faults`` (a late reply, a dropped sample, a sensor spike and,
   near the end, a failed encoder whose reading sticks past the joint's range, at the samples ``--inject``
   names); then the offline rollout: the same law and plant in a plain loop.
5. The report, ``sil_report.json`` and ``sil_report.md`` (each written atomically), and each run's
   trajectories (``sil_<run>.npz``): latency (send to reply, at the plant) and tick jitter (wake-up after T_k),
   median, 99th and 99.9th percentile, max; deadline misses; the controller's compute time; the clean run's
   trajectory against the offline rollout (max |dq|, |dqd|, |dtau|) and against the study's own rollout where
   ``rollouts/<stem>.csv`` is beside the export's folder; each injected fault with the plant's and the safety
   layer's response and what it did to the outcome (max |q_faults - q_clean| after it, RMSE of both runs).

Timings depend on the machine and what else runs on it; the report names the CPU and its load.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sts_jax.export import c_source, limits, runtime
from sts_jax.export.sil_controller import LATE, PING, REPLY, REQUEST, START, STOP
from sts_jax.export.sil_controller import realtime as rt_block
from sts_jax.fileio import write_bytes, write_text

SCHEMA = "sts_jax.sil/1"
ROOT = Path(__file__).resolve().parents[2]
INJECT_DEFAULT = "late:1000,drop:1500,spike:2000,stuck:2800"
SPIKE_RAD = 0.2
"""The injected sensor spike: added to the knee_r reading of one sample, rad."""
STUCK_PAST_RAD = 0.05
"""The failed encoder: from its sample on, the knee_r reading is this far past the top of its range, rad."""
SPIN_S = 2e-4
"""The last part of each wait spent spinning rather than sleeping, s (the OS's sleep overshoots)."""
CODES = {v: k for k, v in c_source.FAULTS.items()} | {c_source.WAITING: "waiting"}


def mjcf_of(doc: dict[str, Any]) -> Path:
    """The MJCF of the export's plant (``provenance.plant``: a shipped model's name or a path)."""
    plant = str(doc.get("provenance", {}).get("plant", "human_exo"))
    if plant.endswith(".xml"):
        return Path(plant)
    repo = ROOT / "mjcf" / f"{plant}.xml"
    if repo.exists():
        return repo
    import importlib.resources

    return Path(str(importlib.resources.files("sts_jax.mjcf") / f"{plant}.xml"))


def parse_inject(text: str) -> dict[str, int]:
    """``"late:1000,drop:1500,spike:2000,stuck:2800"`` -> ``{"late": 1000, ...}`` (sample numbers); ``""``:
    none."""
    out: dict[str, int] = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        kind, _, k = part.partition(":")
        if kind not in ("late", "drop", "spike", "stuck") or not k.isdigit():
            raise ValueError(f"--inject: {part!r} is not late:K, drop:K, spike:K or stuck:K (K a sample number)")
        out[kind] = int(k)
    return out


class Plant:
    """The native plant: the model at the export's physics step (``timing.physics_dt_s``, ``physics_substeps``
    steps a control period), its data, and the export's joints and actuators found by name, with the export's
    ``conventions.mjcf_sign``."""

    def __init__(self, mjcf: Path, ctrl: runtime.ExportedController, doc: dict[str, Any]) -> None:
        import mujoco

        self.mujoco = mujoco
        self.m = mujoco.MjModel.from_xml_path(str(mjcf))
        timing = doc.get("timing", {})
        self.m.opt.timestep = float(timing.get("physics_dt_s", ctrl.dt))
        self.substeps = int(timing.get("physics_substeps", 1))
        if abs(self.m.opt.timestep * self.substeps - ctrl.dt) > 1e-12:
            raise ValueError(
                f"timing: {self.substeps} physics steps of {self.m.opt.timestep} s are not the control period "
                f"{ctrl.dt} s"
            )
        self.sign = np.asarray(doc.get("conventions", {}).get("mjcf_sign", np.ones(len(ctrl.joints))), dtype=float)
        names = [self.m.joint(i).name for i in range(self.m.njnt)]
        self.qpos = self.m.jnt_qposadr[runtime.joint_permutation(ctrl.joints, names)]
        self.qvel = self.m.jnt_dofadr[runtime.joint_permutation(ctrl.joints, names)]
        self.act = runtime.joint_permutation(ctrl.joints, [self.m.actuator(i).name for i in range(self.m.nu)])
        self.d = mujoco.MjData(self.m)
        self.d.qpos[self.qpos], self.d.qvel[self.qvel] = ctrl.q_ref[0] * self.sign, ctrl.qd_ref[0] * self.sign

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """The joints' angles (rad) and speeds (rad/s), the export's order and sign."""
        return self.d.qpos[self.qpos] * self.sign, self.d.qvel[self.qvel] * self.sign

    def step(self, tau: np.ndarray) -> None:
        """Apply ``tau`` (N m, the export's order and sign) over one control period."""
        self.d.ctrl[self.act] = tau * self.sign
        for _ in range(self.substeps):
            self.mujoco.mj_step(self.m, self.d)


def offline(path: Path, mjcf: Path, n: int, law: str = "numpy") -> dict[str, np.ndarray]:
    """The same law (``"numpy"`` or ``"c"``) and plant in a plain loop (no clock, no socket, sample 0 the start):
    the outcome the real-time run must equal."""
    import tempfile

    ctrl = runtime.load(path)
    plant = Plant(mjcf, ctrl, json.loads(path.read_text(encoding="utf-8")))
    Q, QD, TAU = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    with tempfile.TemporaryDirectory() as tmp:
        if law == "c":
            from sts_jax.export import c_runtime

            stepper: Any = c_runtime.build_law(ctrl, tmp, path.stem)
        else:
            stepper = ctrl
        stepper.start(0.0)
        for k in range(n):
            Q[k], QD[k] = plant.read()
            TAU[k] = stepper.step(k * ctrl.dt, Q[k], QD[k])
            plant.step(TAU[k])
    return {"q": Q, "qd": QD, "tau": TAU}


def _versus(run: dict[str, Any], ref: dict[str, np.ndarray]) -> dict[str, Any]:
    """A run's trajectory against an offline one: max differences, identity, and identity up to the first
    deadline miss (where the run applied a held command the offline loop never does)."""
    miss = np.flatnonzero(run["miss"])
    first = int(miss[0]) if miss.size else None
    upto = len(run["q"]) if first is None else first + 1  # the state at the miss is still the offline one
    return {
        "max_abs_dq_rad": float(np.abs(run["q"] - ref["q"]).max()),
        "max_abs_dqd_rad_s": float(np.abs(run["qd"] - ref["qd"]).max()),
        "max_abs_dtau_Nm": float(np.abs(run["tau"] - ref["tau"]).max()),
        "identical": bool(np.array_equal(run["q"], ref["q"]) and np.array_equal(run["tau"], ref["tau"])),
        "first_deadline_miss": first,
        "identical_up_to_first_miss": bool(np.array_equal(run["q"][:upto], ref["q"][:upto])),
    }


WARM_UP_TICKS = 100
"""Ticks of pings (no law, no physics) before sample 0."""


def _poll(sock: socket.socket, deadline: float) -> bytes | None:
    """The next reply before ``deadline`` (perf_counter s), polled (the plant's CPU stays awake through the short
    wait), or ``None``."""
    while time.perf_counter() < deadline:
        try:
            return sock.recv(REPLY.size, socket.MSG_DONTWAIT)
        except BlockingIOError:
            pass
    return None


def _wait_until(t: float) -> None:
    while True:
        left = t - time.perf_counter()
        if left <= 0:
            return
        if left > SPIN_S:
            time.sleep(left - SPIN_S)


def run_once(
    path: Path, mjcf: Path, n: int, law: str, inject: dict[str, int], deadline_s: float, realtime: bool
) -> dict[str, Any]:
    """One real-time run of ``n`` samples (see the module docstring); its records and the controller's word."""
    ctrl = runtime.load(path)
    plant = Plant(mjcf, ctrl, json.loads(path.read_text(encoding="utf-8")))
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    argv = [sys.executable, "-m", "sts_jax.export.sil_controller", "--fd", str(theirs.fileno())]
    argv += ["--controller", str(path), "--law", law] + (["--realtime"] if realtime else [])
    proc = subprocess.Popen(argv, pass_fds=[theirs.fileno()], cwd=ROOT)
    theirs.close()
    try:
        ready = json.loads(ours.recv(4096).decode() or "{}")
        if not ready.get("ready"):
            raise RuntimeError("the controller process did not start")
        sched = ready.get("scheduler")
        with rt_block(cpu=0) if realtime else contextlib.nullcontext("default scheduler") as plant_sched:
            out = _loop(ours, plant, ctrl, n, inject, deadline_s)
        info = out.pop("controller")
    finally:
        ours.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    return {**out, "controller": info, "scheduler": {"controller": sched, "plant": plant_sched}}


def _loop(
    ours: socket.socket,
    plant: Plant,
    ctrl: runtime.ExportedController,
    n: int,
    inject: dict[str, int],
    deadline_s: float,
) -> dict[str, Any]:
    """The plant's real-time loop over ``n`` samples, then the STOP exchange."""
    dt = ctrl.dt
    rec = {k: np.full(n, np.nan) for k in ("latency_s", "jitter_s", "compute_s", "period_s")}
    Q, QD, TAU = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    codes = np.zeros(n, dtype=int)
    miss = np.zeros(n, dtype=bool)
    stale = 0
    tau = np.zeros(6)
    scratch = plant.mujoco.MjData(plant.m)  # the physics' first-call costs, paid now
    for _ in range(50):
        plant.mujoco.mj_step(plant.m, scratch)
    t_zero = time.perf_counter() + WARM_UP_TICKS * ctrl.dt
    for i in range(WARM_UP_TICKS):  # the loop's rhythm before sample 0: both processes awake and in step
        _wait_until(t_zero + (i - WARM_UP_TICKS) * ctrl.dt)
        ours.send(REQUEST.pack(-1 - i, 0.0, PING, *np.zeros(12)))
        _poll(ours, time.perf_counter() + deadline_s)
    last_wake = None
    for k in range(n):
        tick = t_zero + k * dt
        _wait_until(tick)
        wake = time.perf_counter()
        rec["jitter_s"][k] = wake - tick
        if last_wake is not None:
            rec["period_s"][k] = wake - last_wake
        last_wake = wake
        Q[k], QD[k] = plant.read()
        q_meas = Q[k].copy()
        if "stuck" in inject and k >= inject["stuck"]:
            q_meas[1] = ctrl.safety["joint_range_rad"][1, 1] + STUCK_PAST_RAD
        if inject.get("spike") == k:
            q_meas[1] += SPIKE_RAD
        flags = (START if k == 0 else 0) | (LATE if inject.get("late") == k else 0)
        sent = time.perf_counter()
        got = False
        if inject.get("drop") != k:
            ours.send(REQUEST.pack(k, k * dt, flags, *q_meas, *QD[k]))
            deadline = tick + deadline_s
            while True:
                msg = _poll(ours, deadline)
                if msg is None:
                    break
                kr, code, compute, *u = REPLY.unpack(msg)
                if kr != k:
                    stale += 1  # a late reply to an earlier sample: too late to use
                    continue
                now = time.perf_counter()
                rec["latency_s"][k], rec["compute_s"][k] = now - sent, compute
                codes[k], tau, got = code, np.asarray(u), True
                break
        miss[k] = not got
        TAU[k] = tau  # a miss holds the last command
        plant.step(tau)
    ours.send(REQUEST.pack(-1, 0.0, STOP, *np.zeros(12)))
    ours.settimeout(5.0)
    word = b""
    while True:  # the STOP reply (late replies may still be queued before it)
        msg = ours.recv(65536)
        if not msg or msg[:1] == b"{":
            word = msg
            break
        stale += 1
    info = json.loads(word.decode() or "{}")
    return {
        "q": Q,
        "qd": QD,
        "tau": TAU,
        "codes": codes,
        "miss": miss,
        "stale_replies": stale,
        "controller": info,
        **rec,
    }


def _stats(x: np.ndarray) -> dict[str, float | int | None]:
    x = x[np.isfinite(x)] * 1e6
    if not x.size:
        return {"samples": 0, "median_us": None, "p99_us": None, "p99_9_us": None, "max_us": None}
    return {
        "samples": int(x.size),
        "median_us": float(np.median(x)),
        "p99_us": float(np.percentile(x, 99)),
        "p99_9_us": float(np.percentile(x, 99.9)),
        "max_us": float(x.max()),
    }


def _rmse_deg(q: np.ndarray, q_ref: np.ndarray) -> float:
    return float(np.rad2deg(np.sqrt(np.mean((q - q_ref) ** 2))))


def _machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average_1_5_15": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "note": "the CPU is shared with other work: the timings are this machine's at this moment",
    }


def _timing(r: dict[str, Any], deadline_s: float, expected: set[int]) -> dict[str, Any]:
    miss = np.flatnonzero(r["miss"])
    return {
        "latency": _stats(r["latency_s"]),
        "tick_jitter": _stats(r["jitter_s"]),
        "period": _stats(r["period_s"]),
        "controller_compute": _stats(r["compute_s"]),
        "deadline_us": deadline_s * 1e6,
        "deadline_misses": int(miss.size),
        "deadline_misses_not_injected": int(len(set(miss.tolist()) - expected)),
        "missed_samples": miss.tolist()[:50],
        "stale_replies_discarded": int(r["stale_replies"]),
        "scheduler": r["scheduler"],
    }


def _faults(clean: dict[str, Any], hit: dict[str, Any], inject: dict[str, int], ctrl: Any, n: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    dq = np.abs(hit["q"] - clean["q"]).max(axis=1)
    what = {
        "late": "the controller answered 1.2 ms late (an injected overrun): the plant missed its deadline and held "
        "the last command; the late reply was discarded",
        "drop": "the sample never reached the controller (a lost packet): the plant missed its deadline and held "
        "the last command; the next sample's phase follows its time stamp (the index skips one)",
        "spike": f"the knee_r reading of this sample was {SPIKE_RAD} rad off (the true state was not)",
        "stuck": f"from this sample on the knee_r reading stuck {STUCK_PAST_RAD} rad past the top of its range (a "
        "failed encoder)",
    }
    order = sorted((k, kind) for kind, k in inject.items() if k < n)
    for i, (k, kind) in enumerate(order):
        end = order[i + 1][0] if i + 1 < len(order) else n
        code = int(hit["codes"][k])
        out[kind] = {
            "sample": k,
            "what": what[kind],
            "deadline_missed": bool(hit["miss"][k]),
            "safety_layer": {
                "late": "not involved: the law computed the sample; its reply came after the deadline",
                "drop": "not involved: no sample reached it",
            }.get(kind, "no reply before the deadline" if hit["miss"][k] else CODES.get(code, "ok")),
            "tau_applied_Nm": hit["tau"][k].tolist(),
            "tau_clean_run_Nm": clean["tau"][k].tolist(),
            "max_abs_dq_until_next_fault_rad": float(dq[k:end].max()),
        }
    out["after_all"] = {
        "fault_counts": hit["controller"].get("fault_counts"),
        "tripped": hit["controller"].get("tripped"),
        "fault_codes_seen": {CODES.get(int(c), str(c)): int(np.sum(hit["codes"] == c)) for c in set(hit["codes"]) if c},
        "rmse_deg_clean": _rmse_deg(clean["q"], ctrl.q_ref[:n]),
        "rmse_deg_faults": _rmse_deg(hit["q"], ctrl.q_ref[:n]),
        "max_abs_dq_rad": float(dq.max()),
        "max_abs_dq_end_rad": float(dq[-1]),
    }
    return out


def study_rollout(controller: Path) -> Path | None:
    """The study's own rollout of the export (``../rollouts/<stem>.csv`` beside its ``controllers/``), if any."""
    p = controller.resolve().parent.parent / "rollouts" / f"{controller.stem}.csv"
    return p if p.exists() else None


def report(
    controller: Path,
    out: Path,
    law: str = "numpy",
    seconds: float = 3.0,
    inject: dict[str, int] | None = None,
    deadline_s: float | None = None,
    realtime: bool = True,
    hardware: Any = None,
) -> dict[str, Any]:
    """Both runs, the offline rollout and the report (see the module docstring); returns the report.
    ``hardware``: the limits (a :class:`~sts_jax.config.sections.Hardware`; default: the export's own, or the
    section's defaults where it has none)."""
    inject = parse_inject(INJECT_DEFAULT) if inject is None else inject
    path = limits.harden_file(controller, out, hardware)
    ctrl = runtime.load(path)
    doc = json.loads(path.read_text())
    mjcf = mjcf_of(doc)
    n = min(int(round(seconds / ctrl.dt)), ctrl.samples)
    if n < 2:
        raise ValueError(f"--seconds {seconds:g} is less than two control samples")
    deadline = 0.9 * ctrl.dt if deadline_s is None else deadline_s
    ref = offline(path, mjcf, n, law)
    clean = run_once(path, mjcf, n, law, {}, deadline, realtime)
    hit = run_once(path, mjcf, n, law, inject, deadline, realtime) if inject else None
    expected = {inject["late"], inject["drop"]} if inject else set()
    res: dict[str, Any] = {
        "schema": SCHEMA,
        "controller": str(controller),
        "export_run": str(path),
        "law": law,
        "plant": str(mjcf),
        "samples": n,
        "seconds": n * ctrl.dt,
        "control_hz": 1.0 / ctrl.dt,
        "machine": _machine(),
        "transport": "Unix SOCK_SEQPACKET socket pair between two processes; fixed-size little-endian records",
        "clock": "the plant's ticks on time.perf_counter (sleep, then spin the last 0.2 ms); the law's phase on "
        "the sample's time stamp k dt",
        "clean": {
            "timing": _timing(clean, deadline, set()),
            "vs_offline": _versus(clean, ref),
            "faults": int(np.count_nonzero(clean["codes"])),
            "rmse_deg": _rmse_deg(clean["q"], ctrl.q_ref[:n]),
        },
    }
    if law == "c":
        res["clean"]["vs_offline_numpy"] = _versus(clean, offline(path, mjcf, n, "numpy"))
    csv = study_rollout(controller)
    if csv is not None:
        from sts_jax.export import timeseries

        s = timeseries.read(csv)
        stride = int(round((s["t"][1] - s["t"][0]) / ctrl.dt))
        m = min(len(s["t"]), (n + stride - 1) // stride)
        res["clean"]["vs_study_rollout"] = {
            "file": str(csv),
            "max_abs_dq_rad": float(np.abs(clean["q"][::stride][:m] - s["q"][:m]).max()),
            "note": "the study's rollout (MJX) as written to 10 significant digits, every 10th sample",
        }
    if hit is not None:
        res["faults"] = {"injected": inject, "timing": _timing(hit, deadline, expected)}
        res["faults"]["response"] = _faults(clean, hit, inject, ctrl, n)
    for name, r in (("clean", clean), ("faults", hit)):
        if r is not None:
            buf = io.BytesIO()
            keep = ("q", "qd", "tau", "codes", "miss", "latency_s", "jitter_s", "compute_s")
            np.savez(buf, **{k: np.asarray(r[k]) for k in keep})  # type: ignore[arg-type]
            write_bytes(out / f"sil_{name}.npz", buf.getvalue())
    write_text(out / "sil_report.json", json.dumps(res, indent=1) + "\n")
    write_text(out / "sil_report.md", markdown(res))
    return res


def _f(x: Any, spec: str = ".1f") -> str:
    return "n/a" if x is None else format(x, spec)


def markdown(res: dict[str, Any]) -> str:
    """The report as markdown."""
    mach = res["machine"]
    lines = [
        f"# Software in the loop: {Path(res['controller']).name} ({res['law']} law)",
        "",
        f"{res['samples']} samples ({res['seconds']:g} s) at {res['control_hz']:g} Hz on the wall clock, plant "
        f"{Path(res['plant']).name} (native `mujoco.mj_step`), controller in its own process. {res['transport']}.",
        f"Machine: {mach['cpu']}, {mach['cores']} cores, load average {mach['load_average_1_5_15']} ({mach['note']}).",
        "",
        "## Timing",
        "",
        "| run | what | median us | p99 us | p99.9 us | max us |",
        "| --- | --- | ---: | ---: | ---: | ---: |",
    ]
    runs = [("clean", res["clean"]["timing"])] + ([("faults", res["faults"]["timing"])] if "faults" in res else [])
    for name, t in runs:
        for what in ("latency", "tick_jitter", "controller_compute"):
            s = t[what]
            lines.append(
                f"| {name} | {what.replace('_', ' ')} | {_f(s['median_us'])} | {_f(s['p99_us'])} | "
                f"{_f(s['p99_9_us'])} | {_f(s['max_us'])} |"
            )
    lines += [""]
    for name, t in runs:
        lines.append(
            f"- {name}: deadline {t['deadline_us']:.0f} us after each tick; {t['deadline_misses']} deadline misses "
            f"({t['deadline_misses_not_injected']} not injected), {t['stale_replies_discarded']} late replies "
            f"discarded; scheduler: {t['scheduler']['plant']} (plant), {t['scheduler']['controller']} (controller)."
        )
    v = res["clean"]["vs_offline"]
    lines += [
        "",
        "## Outcome against the offline rollout (nothing injected)",
        "",
        f"The same law and plant in a plain loop: max |dq| {v['max_abs_dq_rad']:.3g} rad, max |dqd| "
        f"{v['max_abs_dqd_rad_s']:.3g} rad/s, max |dtau| {v['max_abs_dtau_Nm']:.3g} N m: "
        f"{'identical' if v['identical'] else 'not identical'}"
        + (
            ""
            if v["first_deadline_miss"] is None
            else f" (first deadline miss at sample {v['first_deadline_miss']}; identical up to it: "
            f"{v['identical_up_to_first_miss']})"
        )
        + f"; {res['clean']['faults']} faults; RMSE {res['clean']['rmse_deg']:.4g} deg.",
    ]
    if "vs_offline_numpy" in res["clean"]:
        w = res["clean"]["vs_offline_numpy"]
        lines.append(
            f"Against the NumPy runtime offline: max |dq| {w['max_abs_dq_rad']:.3g} rad, "
            f"max |dtau| {w['max_abs_dtau_Nm']:.3g} N m."
        )
    if "vs_study_rollout" in res["clean"]:
        s = res["clean"]["vs_study_rollout"]
        lines.append(
            f"Against the study's own rollout ({Path(s['file']).name}): max |dq| {s['max_abs_dq_rad']:.3g} rad "
            f"({s['note']})."
        )
    if "faults" in res:
        lines += ["", "## Injected faults and the safety layer's response", ""]
        lines += ["| fault | sample | deadline missed | safety layer | max abs dq to the next fault, rad | what |"]
        lines += ["| --- | ---: | --- | --- | ---: | --- |"]
        for kind, r in res["faults"]["response"].items():
            if kind == "after_all":
                continue
            lines.append(
                f"| {kind} | {r['sample']} | {r['deadline_missed']} | {r['safety_layer']} | "
                f"{r['max_abs_dq_until_next_fault_rad']:.3g} | {r['what']} |"
            )
        a = res["faults"]["response"]["after_all"]
        lines += [
            "",
            f"After all: fault counts {a['fault_counts']}, tripped: {a['tripped']}; RMSE {a['rmse_deg_faults']:.4g} "
            f"deg (clean {a['rmse_deg_clean']:.4g} deg); max |q_faults - q_clean| {a['max_abs_dq_rad']:.3g} rad, "
            f"{a['max_abs_dq_end_rad']:.3g} rad at the end.",
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m sts_jax.export.sil``: the runs and the report; prints the report's markdown."""
    p = argparse.ArgumentParser(prog="python -m sts_jax.export.sil", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--controller", type=Path, required=True, help="an export's JSON (controllers/<name>.json)")
    p.add_argument("--out", type=Path, required=True, help="folder for the report and the export it ran")
    p.add_argument("--law", choices=("numpy", "c"), default="numpy", help="the NumPy runtime or the compiled C law")
    p.add_argument("--seconds", type=float, default=3.0, help="length of each run, s (default 3: the rise)")
    p.add_argument(
        "--inject", default=INJECT_DEFAULT, help=f"faults of the second run (default {INJECT_DEFAULT}; '' none)"
    )
    p.add_argument("--deadline-ms", type=float, default=None, help="reply deadline after each tick (default 0.9 dt)")
    p.add_argument("--hardware", type=Path, default=None, help="a TOML file whose [hardware] table sets the limits")
    p.add_argument(
        "--no-realtime",
        dest="realtime",
        action="store_false",
        help="leave both processes on the default scheduler (default: ask for SCHED_FIFO, one CPU each, memory "
        "locked, no garbage collection during the run)",
    )
    a = p.parse_args(argv)
    try:
        inject = parse_inject(a.inject)
        hw = None if a.hardware is None else limits.load_hardware(a.hardware)
        res = report(
            a.controller,
            a.out,
            a.law,
            a.seconds,
            inject,
            None if a.deadline_ms is None else a.deadline_ms * 1e-3,
            a.realtime,
            hw,
        )
    except (ValueError, RuntimeError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(markdown(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
