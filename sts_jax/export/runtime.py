"""A NumPy-only reference implementation of the exported control laws: what an embedded loop computes.

It reads an export (``controllers/<stem>.json`` and the ``.npz`` beside it; format ``sts_jax.controller/1``,
:mod:`sts_jax.export.schema`) and, at each control sample, turns the measured joint state into torques with
its own integrator state. It imports nothing but NumPy and the standard library (no JAX, no MuJoCo), so it
is the file to read, or port to C, when the controller moves to the exoskeleton::

    ctrl = load("results/paper/controllers/Hybrid.json")
    ctrl.reset()
    for k in range(n_samples):             # every control period dt = ctrl.dt, from the start of the motion
        q, qd = read_encoders()            # rad, rad/s, flexion positive, joint order ctrl.joints
        apply_torques(ctrl.torque(k, q, qd))   # N m, held until the next sample

The law (the JSON's ``"law"`` says the same in words), at control sample k with e = q_ref[k] - q and
e_dot = qd_ref[k] - qd::

    tau_pid = Kp e + Ki I + Kd e_dot                       (kinds pid, hybrid)
    tau_lqr = u[k] - K[k] ([q, qd] - [q_ref[k], qd_ref[k]])   (lqr, hybrid: u = u_op, K fixed; tvlqr: per sample)
    tau_cmd = alpha tau_lqr + (1 - alpha) tau_pid
    I      += e dt, except for a joint with |tau_cmd| > limit and e tau_cmd > 0   (conditional integration)
    tau     = clip(tau_cmd, -limit, limit)

With the ideal loop the package tunes in (the exact state read at the start of the sample, the torque applied
over the whole period) this reproduces the package's rollouts on native MuJoCo to round-off (``tests/test_export.py``).

Faults. :func:`load` checks the whole export before it returns (every field present, every array of its
shape, finite, gains >= 0, alpha in [0, 1], dt and limits > 0, the reference's arrays of one length, a Hybrid
with both its parts): a bad file is a one-line ``ValueError`` naming the file and the field. At run time a
reading that is not finite, or a command that comes out non-finite (``qd = 1e308``), never reaches the motors
nor the integrator, and neither does a reading outside the export's ``safety`` block (a joint outside its range
of motion, a speed past the bound: where the package counts a fall): that sample returns the last good command
(zero before the first), leaves the integrator as it was, and :attr:`ExportedController.fault` says why
(``None`` on a good sample). The next good reading
computes from the state before the fault, so one bad sample costs one sample.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SCHEMA = "sts_jax.controller/1"
"""The export format this implementation reads (the same string as :data:`sts_jax.export.schema.SCHEMA`)."""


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
        safety: The export's ``safety`` block: ``joint_range_rad`` (6, 2) and ``max_speed_rad_s`` (the bounds
            outside which the package counts a fall), as written; ``{}`` when the export has none.
        last_torque: The last good command, N m, (6,) (what a faulty sample returns).
        fault: Why the last sample was not computed (a non-finite reading or command), or ``None``.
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
    last_torque: np.ndarray = field(default_factory=lambda: np.zeros(6))
    fault: str | None = None

    @property
    def samples(self) -> int:
        """Number of control samples in the reference."""
        return int(self.t.size)

    @property
    def has_pid(self) -> bool:
        """Whether the law has a PID term (and an integrator)."""
        return self.kind in ("pid", "hybrid")

    def reset(self) -> None:
        """Zero the integrator and the last command, clear the fault (the state at the start of the motion)."""
        self.integral = np.zeros_like(self.tau_limit)
        self.last_torque = np.zeros_like(self.tau_limit)
        self.fault = None

    def sample_index(self, t: float) -> int:
        """The control sample of time ``t`` (s): round((t - t[0]) / dt), clipped to the reference."""
        return int(np.clip(round((t - float(self.t[0])) / self.dt), 0, self.samples - 1))

    def torque(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The torque of control sample ``k`` (N m, (6,)) for the measured ``q`` (rad) and ``qd`` (rad/s);
        advances the integrator. Past the last sample the last row of the reference (and of K(t), u_ff(t))
        is used. A reading that is not finite, or a command that is not, returns the last good command and
        leaves the integrator alone (:attr:`fault` says why)."""
        k = int(np.clip(k, 0, self.samples - 1))
        n = self.tau_limit.size
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        if q.shape != (n,) or qd.shape != (n,):
            raise ValueError(
                f"q and qd must have shape ({n},) (joints {', '.join(self.joints)}), got {q.shape}, {qd.shape}"
            )
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            bad = [self.joints[i] for i in np.flatnonzero(~(np.isfinite(q) & np.isfinite(qd)))]
            return self._faulty(f"sample {k}: non-finite reading on {', '.join(bad)}")
        outside = self._outside_safety(q, qd)
        if outside:
            return self._faulty(f"sample {k}: {outside} (the export's safety block)")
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
            return self._faulty(f"sample {k}: the command is not finite (reading out of any physical range)")
        if self.has_pid:
            winding = (np.abs(tau_cmd) > self.tau_limit) & (e * tau_cmd > 0)
            self.integral = np.where(winding, self.integral, self.integral + e * self.dt)
        self.fault = None
        self.last_torque = np.clip(tau_cmd, -self.tau_limit, self.tau_limit)
        return self.last_torque.copy()

    def _faulty(self, why: str) -> np.ndarray:
        self.fault = why
        return self.last_torque.copy()

    def _outside_safety(self, q: np.ndarray, qd: np.ndarray) -> str | None:
        """What of a finite reading lies outside the ``safety`` block's joint range or speed bound, or ``None``."""
        rng = self.safety.get("joint_range_rad")
        if rng is not None:
            out = np.flatnonzero((q <= rng[:, 0]) | (q >= rng[:, 1]))
            if out.size:
                i = int(out[0])
                return f"{self.joints[i]} at {q[i]:.4g} rad, outside its range [{rng[i, 0]:.4g}, {rng[i, 1]:.4g}]"
        bound = self.safety.get("max_speed_rad_s")
        if bound is not None and (np.abs(qd) >= bound).any():
            i = int(np.argmax(np.abs(qd)))
            return f"{self.joints[i]} at {qd[i]:.4g} rad/s, past the speed bound {bound:g}"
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
    if "max_speed_rad_s" in safety:
        safety["max_speed_rad_s"] = float(r.array("safety.max_speed_rad_s", safety["max_speed_rad_s"], ((),), "> 0"))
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
        last_torque=zeros.copy(),
    )
