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

    @property
    def samples(self) -> int:
        """Number of control samples in the reference."""
        return int(self.t.size)

    @property
    def has_pid(self) -> bool:
        """Whether the law has a PID term (and an integrator)."""
        return self.kind in ("pid", "hybrid")

    def reset(self) -> None:
        """Zero the integrator (the state at the start of the motion)."""
        self.integral = np.zeros_like(self.tau_limit)

    def sample_index(self, t: float) -> int:
        """The control sample of time ``t`` (s): round((t - t[0]) / dt), clipped to the reference."""
        return int(np.clip(round((t - float(self.t[0])) / self.dt), 0, self.samples - 1))

    def torque(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The torque of control sample ``k`` (N m, (6,)) for the measured ``q`` (rad) and ``qd`` (rad/s);
        advances the integrator. Past the last sample the last row of the reference (and of K(t), u_ff(t))
        is used."""
        k = int(np.clip(k, 0, self.samples - 1))
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        e = self.q_ref[k] - q
        e_dot = self.qd_ref[k] - qd
        tau_pid = self.kp * e + self.ki * self.integral + self.kd * e_dot
        K, u = (self.K[k], self.u[k]) if self.kind == "tvlqr" else (self.K, self.u)
        tau_lqr = u - K @ np.concatenate([q - self.q_ref[k], qd - self.qd_ref[k]])
        if self.kind == "pid":
            tau_cmd = tau_pid
        elif self.kind == "hybrid":
            tau_cmd = self.alpha * tau_lqr + (1.0 - self.alpha) * tau_pid
        else:
            tau_cmd = tau_lqr
        if self.has_pid:
            winding = (np.abs(tau_cmd) > self.tau_limit) & (e * tau_cmd > 0)
            self.integral = np.where(winding, self.integral, self.integral + e * self.dt)
        return np.clip(tau_cmd, -self.tau_limit, self.tau_limit)


def _array(value: object) -> np.ndarray:
    return np.asarray(value, dtype=float)


def load(path: str | os.PathLike) -> ExportedController:
    """Read an export: the JSON at ``path`` and the ``.npz`` its ``arrays.file`` names (beside it).

    Raises:
        ValueError: another schema or an unknown kind.
    """
    path = Path(path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    if doc.get("schema") != SCHEMA:
        raise ValueError(f"{path.name}: schema {doc.get('schema')!r}, this reader reads {SCHEMA!r}")
    kind = doc["kind"]
    if kind not in ("pid", "lqr", "hybrid", "tvlqr"):
        raise ValueError(f"{path.name}: unknown controller kind {kind!r}")
    with np.load(path.with_name(doc["arrays"]["file"])) as z:
        arrays = {k: np.array(z[k], dtype=float) for k in z.files}
    zeros = np.zeros(len(doc["joints"]))
    pid = doc.get("pid", {})
    if kind == "tvlqr":
        K, u = arrays["K"], arrays["u_ff"]
    elif "lqr" in doc:
        K, u = _array(doc["lqr"]["K"]), _array(doc["lqr"]["u_op_Nm"])
    else:
        K, u = np.zeros((zeros.size, 2 * zeros.size)), zeros
    return ExportedController(
        name=doc["name"],
        kind=kind,
        joints=tuple(doc["joints"]),
        dt=float(doc["timing"]["control_dt_s"]),
        alpha=_array(doc["alpha"]),
        kp=_array(pid.get("kp_Nm_per_rad", zeros)),
        ki=_array(pid.get("ki_Nm_per_rad_s", zeros)),
        kd=_array(pid.get("kd_Nms_per_rad", zeros)),
        K=K,
        u=u,
        tau_limit=_array(doc["torque_limit_Nm"]),
        t=arrays["t"],
        q_ref=arrays["q_ref"],
        qd_ref=arrays["qd_ref"],
        integral=zeros.copy(),
    )
