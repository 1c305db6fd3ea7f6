"""A NumPy-only reference implementation of the exported control laws: what an embedded loop computes.

It reads an export (``controllers/<stem>.json`` and the ``.npz`` beside it; format ``sts_jax.controller/1``,
:mod:`sts_jax.export.schema`) and, at each control sample, turns the measured joint state into torques with
its own integrator state. It imports nothing but NumPy and the standard library (no JAX, no MuJoCo), so it
is the file to read, or port to C, when the controller moves to the exoskeleton::

    ctrl = load("results/paper/controllers/Hybrid.json")
    ctrl.reset()
    ctrl.start(clock())                    # the start command (s, any monotonic clock)
    while running:                         # every control period dt = ctrl.dt
        q, qd = read_encoders()            # rad, rad/s, flexion positive, joint order ctrl.joints
        apply_torques(ctrl.step(clock(), q, qd))   # N m, held until the next sample; ctrl.fault says why not

``ctrl.torque(k, q, qd)`` is the law at control sample ``k`` itself (what ``step`` calls at the phase's sample).

The law (the JSON's ``"law"`` says the same in words), at control sample k with e = q_ref[k] - q and
e_dot = qd_ref[k] - qd::

    tau_pid = Kp e + Ki I + Kd e_dot                       (kinds pid, hybrid)
    tau_lqr = u[k] - K[k] ([q, qd] - [q_ref[k], qd_ref[k]])   (lqr, hybrid: u = u_op, K fixed; tvlqr: per sample)
    tau_cmd = alpha tau_lqr + (1 - alpha) tau_pid
    I      += e dt, except for a joint with |tau_cmd| > limit and e tau_cmd > 0   (conditional integration)
    tau     = clip(tau_cmd, -limit, limit)

With the ideal loop the package tunes in (the exact state read at the start of the sample, the torque applied
over the whole period) this reproduces the package's rollouts on native MuJoCo to round-off (``tests/test_export.py``).

Faults and limits. :func:`load` checks the whole export before it returns (every field present, every array
of its shape, finite, gains >= 0, alpha in [0, 1], dt and limits > 0, the reference's arrays of one length, a
Hybrid with both its parts): a bad file is a one-line ``ValueError`` naming the file and the field. At run time
every sample passes the export's ``safety`` block before its command reaches the motors: a reading that is not
finite, a joint outside its range (the MJCF's less a margin), a speed past the hardware's limit, a command that
is not finite (``qd = 1e308``) or that changes faster than the torque-rate limit is a fault. A faulty sample
returns the last good command (zero before the first), leaves the integrator as it was, and
:attr:`ExportedController.fault` says why (``None`` on a good sample); the next good reading computes from
the state before the fault, so one bad sample costs one sample. ``trip_after_samples`` faults in a row trip
the runtime: from then on it returns the export's safe state (``"hold"``: the last good command; ``"zero"``:
no torque) until :meth:`~ExportedController.reset`, and :attr:`~ExportedController.tripped` says why.

Start and phase. :meth:`ExportedController.step` is the hardware loop's call: ``tau = ctrl.step(t, q, qd)``
with ``t`` the sample's time on any monotonic clock (s). Before the start it returns zero torque (the
exoskeleton transparent while the wearer sits); the start is :meth:`~ExportedController.start` (an explicit
command) or, with the export's ``start.trigger = "trunk_lean"``, the first reading whose trunk pitch from the
joints (:func:`trunk_lean`) reaches ``start.lean_threshold_rad``; the law then runs at sample
``k = start.event_sample + round((t - t_start) / dt)`` (the reference's own sample of that event, 0 for a
command), and past the last sample holds the last row. :func:`joint_permutation` maps the export's joints to a
model's names (by name, never by position).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SCHEMA = "sts_jax.controller/1"
"""The export format this implementation reads (the same string as :data:`sts_jax.export.schema.SCHEMA`)."""


SAFE_STATES: tuple[str, ...] = ("hold", "zero")
"""What a tripped runtime sends: the last good command, or zero torque."""

TRIGGERS: tuple[str, ...] = ("command", "trunk_lean")
"""What starts the law: an explicit start command, or the trunk's lean (:func:`trunk_lean`) past a threshold."""

TRIP_AFTER_SAMPLES = 5
"""Consecutive faulty samples that trip the runtime when the export does not say (exports written before the
``safety`` block carried it)."""


def trunk_lean(q: np.ndarray) -> float:
    """The trunk's forward pitch from vertical, rad, from the joint angles alone (feet flat, export order hip,
    knee, ankle per side; flexion and dorsiflexion positive): hip - knee + ankle, the mean of both sides.
    Zero standing; it rises as the wearer leans forward to rise from the seat."""
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    return float(np.mean(q[:, 0] - q[:, 1] + q[:, 2]))


def joint_permutation(joints: tuple[str, ...] | list[str], names: tuple[str, ...] | list[str]) -> np.ndarray:
    """Where each of the export's ``joints`` sits among a model's ``names`` (its joints or actuators, in the
    model's own order): ``names[p[i]] == joints[i]``, so ``x_model[p] = x_export`` and ``x_export = x_model[p]``.

    Raises:
        ValueError: a joint the model does not name (or names twice), in one line naming it.
    """
    names = list(names)
    out = []
    for j in joints:
        hits = [i for i, n in enumerate(names) if n == j]
        if len(hits) != 1:
            how = "has no" if not hits else "names twice the"
            raise ValueError(f"the model {how} joint {j!r} of the export (the model's names: {', '.join(names)})")
        out.append(hits[0])
    return np.asarray(out, dtype=int)


@dataclass
class ExportedController:
    """One exported law with its state; arrays in the export's joint order, SI units.

    Attributes:
        name: The controller's name in its study.
        kind: ``"pid"``, ``"lqr"``, ``"hybrid"`` or ``"tvlqr"``.
        joints: Joint order of every per-joint array.
        dt: Control period, s.
        alpha: Blend weight, scalar or (6,).
        kp, ki, kd: PID gains, (6,) each (N m/rad, N m/(rad s), N m s/rad); zero where the kind has no PID.
        K: State-feedback gain, (6, 12) or, for TVLQR, (N, 6, 12); columns q then qd.
        u: Feed-forward torque, N m: u_op (6,) or, for TVLQR, u_ff (N, 6).
        tau_limit: Motor limits, N m, (6,).
        t: Reference times, s, (N,). q_ref, qd_ref: reference angles (rad) and velocities (rad/s), (N, 6).
        integral: The PID integrator I, rad s, (6,): the state (:meth:`reset` zeroes it).
        safety: The export's ``safety`` block, as read: ``joint_range_rad`` (6, 2), ``max_speed_rad_s``,
            ``max_torque_rate_Nm_per_s``, ``safe_state``, ``trip_after_samples`` (each optional; ``{}``: no
            checks but the finite ones).
        start_info: The export's ``start`` block: ``trigger``, ``event_sample`` and, for ``"trunk_lean"``,
            ``lean_threshold_rad`` (a command at sample 0 when the export has none).
        last_torque: The last good command, N m, (6,) (what a faulty sample returns).
        fault: Why the last sample's command is not the law's (a fault or the safe state), or ``None``.
        fault_kind: That fault's kind (a key of :attr:`fault_counts`), or ``None``.
        tripped: Why the runtime is in its safe state (the fault that tripped it), or ``None``.
        fault_counts: Faulty samples since :meth:`reset`, by kind (``non_finite``, ``joint_range``, ``speed``,
            ``command``, ``torque_rate``, ``safe_state``).
        t_start: Time of the start, s (``None`` before it).
    """

    name: str
    kind: str
    joints: tuple[str, ...]
    dt: float
    alpha: np.ndarray
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    K: np.ndarray
    u: np.ndarray
    tau_limit: np.ndarray
    t: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    integral: np.ndarray = field(default_factory=lambda: np.zeros(6))
    safety: dict = field(default_factory=dict)
    start_info: dict = field(default_factory=lambda: {"trigger": "command", "event_sample": 0})
    last_torque: np.ndarray = field(default_factory=lambda: np.zeros(6))
    fault: str | None = None
    fault_kind: str | None = None
    tripped: str | None = None
    fault_counts: dict[str, int] = field(default_factory=dict)
    t_start: float | None = None
    _bad_in_a_row: int = 0
    _k_last: int | None = None

    @property
    def samples(self) -> int:
        """Number of control samples in the reference."""
        return int(self.t.size)

    @property
    def has_pid(self) -> bool:
        """Whether the law has a PID term (and an integrator)."""
        return self.kind in ("pid", "hybrid")

    @property
    def phase(self) -> str:
        """``"waiting"`` (before the start), ``"running"``, ``"past_end"`` (holding the last row) or
        ``"tripped"`` (the safe state)."""
        if self.tripped is not None:
            return "tripped"
        if self.t_start is None:
            return "waiting"
        return "past_end" if self._k_last is not None and self._k_last >= self.samples - 1 else "running"

    def reset(self) -> None:
        """Zero the integrator and the last command, clear the fault, the trip and the start (the state before
        the motion)."""
        self.integral = np.zeros_like(self.tau_limit)
        self.last_torque = np.zeros_like(self.tau_limit)
        self.fault = self.fault_kind = None
        self.tripped = None
        self.fault_counts = {}
        self.t_start = None
        self._bad_in_a_row = 0
        self._k_last = None

    def sample_index(self, t: float) -> int:
        """The control sample of time ``t`` (s): round((t - t[0]) / dt), clipped to the reference."""
        return int(np.clip(round((t - float(self.t[0])) / self.dt), 0, self.samples - 1))

    def start(self, t: float) -> None:
        """Start the law at time ``t`` (s, the clock :meth:`step` reads): an explicit start command."""
        if self.t_start is None:
            self.t_start = float(t)

    def phase_index(self, t: float) -> int:
        """The law's sample at time ``t`` (s) after the start: ``start.event_sample + round((t - t_start) / dt)``,
        not clipped (:meth:`torque` holds the last row past the end)."""
        if self.t_start is None:
            raise ValueError("the law has not started (call start(t), or step() until its trigger fires)")
        return int(self.start_info.get("event_sample", 0)) + int(round((float(t) - self.t_start) / self.dt))

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The torque at time ``t`` (s) for the reading ``q`` (rad), ``qd`` (rad/s): zero torque until the start
        (:meth:`start`, or the export's trunk-lean trigger firing on this reading), then :meth:`torque` at
        :meth:`phase_index`."""
        if self.t_start is None and self.start_info.get("trigger") == "trunk_lean":
            q_arr = np.asarray(q, dtype=float)
            if np.isfinite(q_arr).all() and trunk_lean(q_arr) >= float(self.start_info["lean_threshold_rad"]):
                self.t_start = float(t)
        if self.t_start is None:
            self.fault = self.fault_kind = None
            return np.zeros_like(self.tau_limit)
        return self.torque(self.phase_index(t), q, qd)

    def torque(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The torque of control sample ``k`` (N m, (6,)) for the measured ``q`` (rad) and ``qd`` (rad/s);
        advances the integrator. Past the last sample the last row of the reference (and of K(t), u_ff(t))
        is used. A sample that fails the safety block returns the last good command and leaves the integrator
        alone (:attr:`fault` says why); once tripped, the safe state (see the module docstring)."""
        k_raw = int(k)
        k = int(np.clip(k_raw, 0, self.samples - 1))
        n = self.tau_limit.size
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        if q.shape != (n,) or qd.shape != (n,):
            raise ValueError(
                f"q and qd must have shape ({n},) (joints {', '.join(self.joints)}), got {q.shape}, {qd.shape}"
            )
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            bad = [self.joints[i] for i in np.flatnonzero(~(np.isfinite(q) & np.isfinite(qd)))]
            return self._faulty("non_finite", f"sample {k}: non-finite reading on {', '.join(bad)}")
        outside = self._outside_safety(q, qd)
        if outside:
            return self._faulty(outside[0], f"sample {k}: {outside[1]} (the export's safety block)")
        if self.tripped is not None:
            return self._faulty("safe_state", f"sample {k}: in the safe state since {self.tripped}")
        e = self.q_ref[k] - q
        e_dot = self.qd_ref[k] - qd
        with np.errstate(over="ignore", invalid="ignore"):
            tau_pid = self.kp * e + self.ki * self.integral + self.kd * e_dot
            K, u = (self.K[k], self.u[k]) if self.kind == "tvlqr" else (self.K, self.u)
            tau_lqr = u - K @ np.concatenate([q - self.q_ref[k], qd - self.qd_ref[k]])
            if self.kind == "pid":
                tau_cmd = tau_pid
            elif self.kind == "hybrid":
                tau_cmd = self.alpha * tau_lqr + (1.0 - self.alpha) * tau_pid
            else:
                tau_cmd = tau_lqr
        if not np.isfinite(tau_cmd).all():
            return self._faulty("command", f"sample {k}: the command is not finite (reading out of any physical range)")
        tau = np.clip(tau_cmd, -self.tau_limit, self.tau_limit)
        rate = self.safety.get("max_torque_rate_Nm_per_s")
        if rate is not None and self._k_last is not None:
            # the step allowed since the last good command (a dropped sample allows two periods' worth)
            gap = max(k_raw - self._k_last, 1)
            step = np.abs(tau - self.last_torque)
            if (step > rate * self.dt * gap).any():
                i = int(np.argmax(step))
                why = f"{self.joints[i]}'s command jumps {step[i]:.4g} N m, past the torque-rate limit {rate:g} N m/s"
                return self._faulty("torque_rate", f"sample {k}: {why} (the export's safety block)")
        if self.has_pid:
            winding = (np.abs(tau_cmd) > self.tau_limit) & (e * tau_cmd > 0)
            self.integral = np.where(winding, self.integral, self.integral + e * self.dt)
        self.fault = self.fault_kind = None
        self._bad_in_a_row = 0
        self._k_last = k_raw
        self.last_torque = tau
        return self.last_torque.copy()

    def _faulty(self, kind: str, why: str) -> np.ndarray:
        self.fault, self.fault_kind = why, kind
        self.fault_counts[kind] = self.fault_counts.get(kind, 0) + 1
        self._bad_in_a_row += 1
        trip_after = int(self.safety.get("trip_after_samples", TRIP_AFTER_SAMPLES))
        if self.tripped is None and self._bad_in_a_row >= trip_after and self.safety:
            self.tripped = f"{why} ({self._bad_in_a_row} faulty samples in a row)"
        if self.tripped is not None and self.safety.get("safe_state", "hold") == "zero":
            return np.zeros_like(self.tau_limit)
        return self.last_torque.copy()

    def _outside_safety(self, q: np.ndarray, qd: np.ndarray) -> tuple[str, str] | None:
        """Which limit of the ``safety`` block a finite reading breaks, and how, or ``None``."""
        rng = self.safety.get("joint_range_rad")
        if rng is not None:
            out = np.flatnonzero((q <= rng[:, 0]) | (q >= rng[:, 1]))
            if out.size:
                i = int(out[0])
                return (
                    "joint_range",
                    f"{self.joints[i]} at {q[i]:.4g} rad, outside its range [{rng[i, 0]:.4g}, {rng[i, 1]:.4g}]",
                )
        bound = self.safety.get("max_speed_rad_s")
        if bound is not None and (np.abs(qd) >= bound).any():
            i = int(np.argmax(np.abs(qd)))
            return "speed", f"{self.joints[i]} at {qd[i]:.4g} rad/s, past the speed bound {bound:g}"
        return None


def _array(value: object) -> np.ndarray:
    return np.asarray(value, dtype=float)


class _Reader:
    """Reads fields of one export, each failure one line naming the file and the field."""

    def __init__(self, path: Path, doc: dict) -> None:
        self.path, self.doc = path, doc

    def fail(self, what: str) -> ValueError:
        return ValueError(f"{self.path.name}: {what}")

    def get(self, *keys: str) -> object:
        v: object = self.doc
        for i, key in enumerate(keys):
            if not isinstance(v, dict) or key not in v:
                raise self.fail(f"missing field {'.'.join(keys[: i + 1])!r}")
            v = v[key]
        return v

    def array(self, name: str, value: object, shapes: tuple[tuple[int, ...], ...], rule: str = "finite") -> np.ndarray:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(f"{name} is not numeric") from None
        if a.shape not in shapes:
            want = " or ".join(str(s) for s in shapes)
            raise self.fail(f"{name} has shape {a.shape}, expected {want}")
        if not np.isfinite(a).all():
            raise self.fail(f"{name} is not finite")
        if rule == ">= 0" and (a < 0).any():
            raise self.fail(f"{name} must be >= 0, got {a.min():g}")
        if rule == "> 0" and (a <= 0).any():
            raise self.fail(f"{name} must be > 0, got {a.min():g}")
        if rule == "in [0, 1]" and ((a < 0) | (a > 1)).any():
            raise self.fail(f"{name} must be in [0, 1], got {a.ravel()[np.argmax((a < 0) | (a > 1))]:g}")
        return a


def load(path: str | os.PathLike) -> ExportedController:
    """Read an export: the JSON at ``path`` and the ``.npz`` its ``arrays.file`` names (beside it).

    Every field is checked before the controller is built (see the module docstring).

    Raises:
        ValueError: another schema, an unknown kind, or a field missing, of the wrong shape or out of range
            (one line naming the file and the field).
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path.name}: not JSON ({err.msg} at line {err.lineno})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path.name}: not an export (the document is not a JSON object)")
    r = _Reader(path, doc)
    if doc.get("schema") != SCHEMA:
        raise r.fail(f"schema {doc.get('schema')!r}, this reader reads {SCHEMA!r}")
    kind = r.get("kind")
    if kind not in ("pid", "lqr", "hybrid", "tvlqr"):
        raise r.fail(f"unknown controller kind {kind!r}")
    joints = r.get("joints")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
        raise r.fail("joints must be a list of joint names")
    n = len(joints)
    npz = path.with_name(str(r.get("arrays", "file")))
    try:
        with np.load(npz) as z:
            arrays = {k: np.array(z[k], dtype=float) for k in z.files}
    except FileNotFoundError:
        raise r.fail(f"its arrays file {npz.name} is missing") from None
    except (OSError, ValueError) as err:
        raise r.fail(f"its arrays file {npz.name} cannot be read ({err})") from None

    def npz_array(name: str) -> np.ndarray:
        if name not in arrays:
            raise r.fail(f"missing array {name!r} in {npz.name}")
        return arrays[name]

    t = r.array("t", npz_array("t"), ((np.size(npz_array("t")),),))  # one dimension
    N = t.size
    if N < 1:
        raise r.fail("the reference has no samples")
    samples = doc.get("timing", {}).get("samples", N) if isinstance(doc.get("timing"), dict) else N
    if samples != N:
        raise r.fail(f"t has {N} samples, timing.samples says {samples}")
    if N > 1 and not (np.diff(t) > 0).all():
        raise r.fail("t must increase from sample to sample")
    q_ref = r.array("q_ref", npz_array("q_ref"), ((N, n),))
    qd_ref = r.array("qd_ref", npz_array("qd_ref"), ((N, n),))
    dt = float(r.array("timing.control_dt_s", r.get("timing", "control_dt_s"), ((),), "> 0"))
    tau_limit = r.array("torque_limit_Nm", r.get("torque_limit_Nm"), ((n,),), "> 0")
    alpha = r.array("alpha", r.get("alpha"), ((), (n,)), "in [0, 1]")
    zeros = np.zeros(n)
    kp = ki = kd = zeros
    if kind in ("pid", "hybrid"):
        kp = r.array("pid.kp_Nm_per_rad", r.get("pid", "kp_Nm_per_rad"), ((n,),), ">= 0")
        ki = r.array("pid.ki_Nm_per_rad_s", r.get("pid", "ki_Nm_per_rad_s"), ((n,),), ">= 0")
        kd = r.array("pid.kd_Nms_per_rad", r.get("pid", "kd_Nms_per_rad"), ((n,),), ">= 0")
    if kind == "tvlqr":
        K = r.array("K", npz_array("K"), ((N, n, 2 * n),))
        u = r.array("u_ff", npz_array("u_ff"), ((N, n),))
    elif kind in ("lqr", "hybrid"):
        K = r.array("lqr.K", r.get("lqr", "K"), ((n, 2 * n),))
        u = r.array("lqr.u_op_Nm", r.get("lqr", "u_op_Nm"), ((n,),))
    else:
        K, u = np.zeros((n, 2 * n)), zeros
    safety = doc.get("safety", {})
    if not isinstance(safety, dict):
        raise r.fail("safety must be an object")
    safety = dict(safety)
    if "joint_range_rad" in safety:
        rng = r.array("safety.joint_range_rad", safety["joint_range_rad"], ((n, 2),))
        if (rng[:, 0] >= rng[:, 1]).any():
            raise r.fail("safety.joint_range_rad: every lower bound must be below its upper bound")
        safety["joint_range_rad"] = rng
    for key in ("max_speed_rad_s", "max_torque_rate_Nm_per_s"):
        if key in safety:
            safety[key] = float(r.array(f"safety.{key}", safety[key], ((),), "> 0"))
    if safety.get("safe_state", "hold") not in SAFE_STATES:
        raise r.fail(f"safety.safe_state must be one of {', '.join(SAFE_STATES)}, got {safety['safe_state']!r}")
    if "trip_after_samples" in safety:
        trip = safety["trip_after_samples"]
        if isinstance(trip, bool) or not isinstance(trip, int) or trip < 1:
            raise r.fail(f"safety.trip_after_samples must be a whole number >= 1, got {trip!r}")
    start = doc.get("start", {"trigger": "command", "event_sample": 0})
    if not isinstance(start, dict):
        raise r.fail("start must be an object")
    start = dict(start)
    if start.get("trigger") not in TRIGGERS:
        raise r.fail(f"start.trigger must be one of {', '.join(TRIGGERS)}, got {start.get('trigger')!r}")
    event = start.get("event_sample", 0)
    if isinstance(event, bool) or not isinstance(event, int) or not 0 <= event < N:
        raise r.fail(f"start.event_sample must be a whole number in [0, {N}), got {event!r}")
    if start["trigger"] == "trunk_lean":
        start["lean_threshold_rad"] = float(
            r.array("start.lean_threshold_rad", r.get("start", "lean_threshold_rad"), ((),))
        )
    name = doc.get("name", path.stem)
    return ExportedController(
        name=str(name),
        kind=str(kind),
        joints=tuple(joints),
        dt=dt,
        alpha=alpha,
        kp=kp,
        ki=ki,
        kd=kd,
        K=K,
        u=u,
        tau_limit=tau_limit,
        t=t,
        q_ref=q_ref,
        qd_ref=qd_ref,
        integral=zeros.copy(),
        safety=safety,
        start_info=start,
        last_torque=zeros.copy(),
    )
