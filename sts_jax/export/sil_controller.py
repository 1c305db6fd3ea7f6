"""The controller's side of the software-in-the-loop test: its own process, serving one exported law over a
socket (:mod:`sts_jax.export.sil` starts it; ``python -m sts_jax.export.sil_controller --fd N --controller
FILE --law numpy|c``).

The messages are fixed-size little-endian records (:data:`REQUEST`, :data:`REPLY`): the plant sends a sample
(its number k, its time stamp t in s, flags, q in rad and qd in rad/s in the export's joint order); the
controller answers with k, the runtime's fault code (:data:`sts_jax.export.c_source.FAULTS`, 0 for none,
:data:`~sts_jax.export.c_source.WAITING` before the start), its compute time in s and the torque in N m. The
law runs on the sample's time stamp (``step(t, q, qd)``: the phase follows the sensor's clock) and starts on
the sample flagged :data:`START` (the explicit start command). A sample flagged :data:`LATE` is answered
``late_s`` late (an injected overrun: the controller busy past its deadline). :data:`STOP` ends the process;
its reply is the runtime's fault counts and trip as JSON. NumPy, the standard library and the runtime only.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import gc
import json
import os
import select
import socket
import struct
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from sts_jax.export import c_source
from sts_jax.export.runtime import load

REQUEST = struct.Struct("<qdI6d6d")
"""k, t (s), flags, q (6, rad), qd (6, rad/s)."""

REPLY = struct.Struct("<qid6d")
"""k, fault code, compute time (s), tau (6, N m)."""

START, LATE, STOP, PING = 1, 2, 4, 8
"""Request flags: the start command; answer late (an injected overrun); end the process; answer at once
without the law (the loop's warm-up before its first sample)."""

SPIN_S = 1.5e-4
"""How long before a request is due the controller stops sleeping and polls, s."""


@contextlib.contextmanager
def realtime(cpu: int | None = None, priority: int = 50) -> Iterator[str]:
    """Within the block, what a real-time loop wants: a FIFO priority, this process on CPU ``cpu`` (``None``:
    any), its memory locked (no page faults mid-loop) and the garbage collector off (no pauses); yields what it
    got, as text (each refusal named). Everything is put back on leaving."""
    got = []
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    affinity = os.sched_getaffinity(0)
    gc_was = gc.isenabled()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        got.append(f"SCHED_FIFO {priority}")
    except OSError as e:
        got.append(f"default scheduler ({type(e).__name__}: {e})")
    if cpu is not None and cpu < (os.cpu_count() or 1):
        try:
            os.sched_setaffinity(0, {cpu})
            got.append(f"CPU {cpu}")
        except OSError as e:
            got.append(f"any CPU ({type(e).__name__})")
    libc = ctypes.CDLL(None, use_errno=True)
    locked = libc.mlockall(3) == 0  # MCL_CURRENT | MCL_FUTURE
    got.append("memory locked" if locked else f"memory not locked (errno {ctypes.get_errno()})")
    gc.disable()
    got.append("gc off")
    try:
        yield ", ".join(got)
    finally:
        if gc_was:
            gc.enable()
        if locked:
            libc.munlockall()
        os.sched_setaffinity(0, affinity)
        try:
            os.sched_setscheduler(0, policy, param)
        except OSError:
            pass


def serve(fd: int, controller: Path, law: str, late_s: float, rt: bool) -> int:
    """Serve the law of the export ``controller`` on the connected socket ``fd`` until :data:`STOP` (the law
    loaded, and compiled for ``law = "c"``, before the real-time settings ``rt`` apply)."""
    sock = socket.socket(fileno=fd)
    ctrl = load(controller)
    with tempfile.TemporaryDirectory() as tmp:
        c_law = None
        if law == "c":
            from sts_jax.export import c_runtime

            c_law = c_runtime.build_law(ctrl, tmp, controller.stem)
        try:
            with realtime(cpu=1) if rt else contextlib.nullcontext("default scheduler") as sched:
                warm_up(ctrl if c_law is None else c_law, ctrl)
                sock.sendall(json.dumps({"ready": True, "law": law, "scheduler": sched}).encode())
                return _loop(sock, ctrl, c_law, late_s)
        finally:
            sock.close()


def warm_up(law: Any, ctrl: Any, samples: int = 200) -> None:
    """Run ``law`` over the reference's first samples, then reset it: the first calls' one-off costs (lazy
    set-ups, first page touches) are paid before the run, not in its first samples."""
    law.start(0.0)
    for k in range(min(samples, ctrl.samples)):
        law.step(k * ctrl.dt, ctrl.q_ref[k], ctrl.qd_ref[k])
    law.reset()


def _receive(sock: socket.socket, expected: float | None) -> bytes:
    """The next request: a blocking wait until :data:`SPIN_S` before the ``expected`` arrival (perf_counter
    s), then polling (a sleeping CPU wakes late; one already running does not), blocking again after 2 ms."""
    if expected is not None:
        left = expected - SPIN_S - time.perf_counter()
        if left > 0:
            select.select([sock], [], [], left)
        until = time.perf_counter() + 0.002
        while time.perf_counter() < until:
            try:
                return sock.recv(REQUEST.size, socket.MSG_DONTWAIT)
            except BlockingIOError:
                pass
    return sock.recv(REQUEST.size)


def _loop(sock: socket.socket, ctrl: Any, c_law: Any, late_s: float) -> int:
    expected = None
    while True:
        msg = _receive(sock, expected)
        expected = time.perf_counter() + ctrl.dt
        if len(msg) != REQUEST.size:
            return 1
        k, t, flags, *x = REQUEST.unpack(msg)
        if flags & PING:
            sock.sendall(REPLY.pack(k, 0, 0.0, *np.zeros(6)))
            continue
        if flags & STOP:
            law = ctrl if c_law is None else c_law
            info = {"fault_counts": law.fault_counts, "tripped": law.tripped}
            sock.sendall(json.dumps(info).encode())
            return 0
        t0 = time.perf_counter()
        q, qd = np.asarray(x[:6]), np.asarray(x[6:])
        if c_law is not None:
            if flags & START:
                c_law.start(t)
            tau = c_law.step(t, q, qd)
            code = c_law.fault
        else:
            if flags & START:
                ctrl.start(t)
            tau = ctrl.step(t, q, qd)
            code = c_source.WAITING if ctrl.t_start is None else c_source.FAULTS.get(ctrl.fault_kind or "", 0)
        compute = time.perf_counter() - t0
        if flags & LATE:
            until = time.perf_counter() + late_s
            while time.perf_counter() < until:
                pass
        sock.sendall(REPLY.pack(k, code, compute, *tau))


def main(argv: list[str] | None = None) -> int:
    """The controller process's command line (started by :mod:`sts_jax.export.sil`)."""
    p = argparse.ArgumentParser(prog="python -m sts_jax.export.sil_controller")
    p.add_argument("--fd", type=int, required=True, help="the connected socket's file descriptor")
    p.add_argument("--controller", type=Path, required=True, help="the export's JSON")
    p.add_argument("--law", choices=("numpy", "c"), default="numpy")
    p.add_argument("--late-s", type=float, default=0.0012, help="how late a LATE sample is answered, s")
    p.add_argument("--realtime", action="store_true", help="ask for SCHED_FIFO")
    a = p.parse_args(argv)
    return serve(a.fd, a.controller, a.law, a.late_s, a.realtime)


if __name__ == "__main__":
    sys.exit(main())
