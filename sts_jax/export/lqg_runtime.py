"""A NumPy-only runtime of the exported contact-designed LQG law, and its replay on native MuJoCo.

:func:`load` reads an export of :mod:`sts_jax.export.lqg` (``controllers/contact_lqg_<loop>.json`` and its
``.npz``) and checks it; :class:`ContactLQG` runs the law one control sample at a time with NumPy alone::

    law = load("results/contact_design/controllers/contact_lqg_ideal.json")
    law.reset()
    for k in range(law.samples):
        y = read_sensors()                     # 10 values, see law.measurement (MJCF signs, SI)
        c = law.command(k, y)                  # N m per joint, the export's joint order (law.joints)
        send(np.clip(c, -law.limit, law.limit))

:func:`measure` is what an exoskeleton computes for ``y`` from its encoders and a pelvis IMU (here read off a
native ``mujoco.MjData``): the angles, the pitch and its rate, and the base x, z by the legs' kinematics about
the nominal's heel positions. :func:`replay` runs the law on native ``mujoco.mj_step`` of a contact MJCF
with the drive of the loop the law was designed for (its delay and motor lag), joints and actuators mapped
by name; on the shipped ``mjcf/human_exo_contact.xml`` it reproduces the package's MJX rollout
(``tests/test_contact_design.py``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

FORMAT = "sts_jax.contact_lqg/1"
"""The format this runtime reads (:data:`sts_jax.export.lqg.FORMAT`)."""


class ContactLQG:
    """The law of an export (arrays as in :mod:`sts_jax.export.lqg`), with its memory between samples."""

    def __init__(self, doc: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        self.doc = doc
        for k, v in arrays.items():
            if k != "command":  # the nominal commands are command_ff (command is the method)
                setattr(self, k, v)
        self.K: np.ndarray
        self.L: np.ndarray
        self.A: np.ndarray
        self.B: np.ndarray
        self.X: np.ndarray
        self.U: np.ndarray
        self.command_ff: np.ndarray = arrays["command"]
        self.C: np.ndarray
        self.a: np.ndarray
        self.heels: np.ndarray
        self.delay = int(doc["delay_samples"])
        self.dt = float(doc["dt_s"])
        self.limit = np.asarray(doc["torque_limit_Nm"], dtype=float)
        self.joints = [j["name"] for j in doc["joints"]]
        self.measurement = list(doc["measurement"])
        self.reset()

    @property
    def samples(self) -> int:
        """Control samples of the nominal (the law holds its last sample's arrays past them)."""
        return int(self.X.shape[0])

    def reset(self) -> None:
        """The memory at sample 0: no deviation expected, the drive at U[0], the delay holding the nominal's
        first commands."""
        nx = self.X.shape[1]
        self.prior = np.zeros(nx)
        self.tau_prev = self.U[0].copy()
        self.held = self.command_ff[: self.delay].copy()
        self.estimate = np.zeros(nx)

    def command(self, k: int, y: np.ndarray) -> np.ndarray:
        """The command at sample ``k`` (N m, (6,), unclipped) for the measurement ``y`` ((10,)); advances the
        memory to k + 1 (the export's ``law``)."""
        n, d = self.samples, self.delay
        k = min(max(int(k), 0), n - 1)
        y = np.asarray(y, dtype=float)
        post = self.prior + self.L[k] @ (y - self.C @ self.X[k] - self.C @ self.prior)
        held_nominal = self.command_ff[np.minimum(k + np.arange(d), n - 1)]
        dtau_prev = self.tau_prev - self.U[max(k - 1, 0)]
        z = np.concatenate([post, dtau_prev, (self.held - held_nominal).reshape(-1)])
        c = self.command_ff[min(k + d, n - 1)] - self.K[k] @ z
        queue = np.concatenate([self.held, c[None]])
        tau = (1.0 - self.a) * self.tau_prev + self.a * queue[0]
        self.prior = self.A[k] @ post + self.B[k] @ (tau - self.U[k])
        self.tau_prev, self.held, self.estimate = tau, queue[1:], post
        return c


def load(path: str | os.PathLike) -> ContactLQG:
    """Read and check an export (``.json`` with its ``.npz`` beside it); ``ValueError`` naming the file and
    the field on anything missing or malformed."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: cannot read the export ({e})") from None
    if doc.get("format") != FORMAT:
        raise ValueError(f"{path}: format is {doc.get('format')!r}, this runtime reads {FORMAT!r}")
    for key in ("delay_samples", "dt_s", "torque_limit_Nm", "joints", "measurement", "arrays"):
        if key not in doc:
            raise ValueError(f"{path}: missing field {key!r}")
    npz = path.parent / doc["arrays"]["file"]
    try:
        with np.load(npz) as f:
            arrays = {k: np.asarray(f[k], dtype=float) for k in doc["arrays"]["names"]}
    except (OSError, KeyError, ValueError) as e:
        raise ValueError(f"{npz}: cannot read the export's arrays ({e})") from None
    for k, shape in doc["arrays"]["shapes"].items():
        if list(arrays[k].shape) != list(shape):
            raise ValueError(f"{npz}: array {k!r} has shape {list(arrays[k].shape)}, the export says {shape}")
        if not np.all(np.isfinite(arrays[k])):
            raise ValueError(f"{npz}: array {k!r} is not finite")
    return ContactLQG(doc, arrays)


class NativeMap(NamedTuple):
    """Where the export's names live in a native model: ``qpos``/``qvel`` addresses of the law's state
    order, the joints' qpos addresses, the actuators, signs, the base's qpos and the heel geoms."""

    qpos: np.ndarray
    qvel: np.ndarray
    joint_qpos: np.ndarray
    actuator: np.ndarray
    sign: np.ndarray
    base: np.ndarray
    pitch_dof: int
    heels: np.ndarray


def native_map(doc: dict[str, Any], m: Any) -> NativeMap:
    """The export's names resolved in the native ``mujoco.MjModel`` ``m`` (``ValueError`` for a missing one)."""
    import mujoco

    def ident(kind: Any, name: str) -> int:
        i = int(mujoco.mj_name2id(m, kind, name))
        if i < 0:
            raise ValueError(f"the model has no {kind.name.split('_')[-1].lower()} named {name!r}")
        return i

    J = mujoco.mjtObj.mjOBJ_JOINT
    names = doc["mjcf_qpos"]
    qpos = np.array([m.jnt_qposadr[ident(J, n)] for n in names])
    qvel = np.array([m.jnt_dofadr[ident(J, n)] for n in names])
    joint_qpos = np.array([m.jnt_qposadr[ident(J, j["mjcf_joint"])] for j in doc["joints"]])
    actuator = np.array([ident(mujoco.mjtObj.mjOBJ_ACTUATOR, j["actuator"]) for j in doc["joints"]])
    sign = np.array([float(j["sign"]) for j in doc["joints"]])
    base = np.array([m.jnt_qposadr[ident(J, n)] for n in ("base_x", "base_z", "base_pitch")])
    pitch_dof = int(m.jnt_dofadr[ident(J, "base_pitch")])
    heels = np.array([ident(mujoco.mjtObj.mjOBJ_GEOM, f"heel_{s}") for s in ("r", "l")])
    return NativeMap(qpos, qvel, joint_qpos, actuator, sign, base, pitch_dof, heels)


def measure(m: Any, d: Any, nm: NativeMap, heels: np.ndarray, scratch: Any) -> np.ndarray:
    """y at the native state ``d``: the joint angles (MJCF signs), the base pitch and its rate, and the
    base x, z that the legs' kinematics give with the heels at ``heels`` ((2, 2): x, z per side).
    ``scratch``: an ``MjData`` of ``m`` for the kinematics."""
    import mujoco

    scratch.qpos[:] = d.qpos
    scratch.qpos[nm.base[:2]] = 0.0
    mujoco.mj_kinematics(m, scratch)
    h = scratch.geom_xpos[nm.heels][:, [0, 2]]
    xz = np.mean(heels - h, axis=0)
    return np.concatenate([d.qpos[nm.joint_qpos], [d.qpos[nm.base[2]], d.qvel[nm.pitch_dof]], xz])


class Replay(NamedTuple):
    """A native replay: states ``x`` [qpos, qvel] in the law's order before each sample, delivered torques
    ``tau`` (N m, the export's joint order) and commands."""

    x: np.ndarray
    tau: np.ndarray
    command: np.ndarray


def replay(law: ContactLQG, mjcf: str | os.PathLike, n: int | None = None) -> Replay:
    """``n`` samples (default: the law's) of the law on native ``mj_step`` of the contact MJCF ``mjcf``,
    from the export's start state and warm start, with the drive of the loop the law was designed for
    (commands clipped at the limits, ``delay`` samples late, through the motor lag), noise-free sensors."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(mjcf))
    if abs(m.opt.timestep - law.dt) > 1e-12:
        raise ValueError(f"{mjcf}: time step {m.opt.timestep} s, the law's is {law.dt} s")
    nm = native_map(law.doc, m)
    d, scratch = mujoco.MjData(m), mujoco.MjData(m)
    nq = len(nm.qpos)
    d.qpos[nm.qpos] = law.start_qpos  # type: ignore[attr-defined]
    d.qvel[nm.qvel] = law.start_qvel  # type: ignore[attr-defined]
    d.qacc_warmstart[nm.qvel] = law.start_warmstart  # type: ignore[attr-defined]
    law.reset()
    n = law.samples if n is None else int(n)
    xs, taus, cmds = np.zeros((n, 2 * nq)), np.zeros((n, 6)), np.zeros((n, 6))
    held = law.command_ff[: law.delay].copy()
    tau_prev = law.U[0].copy()
    for k in range(n):
        xs[k] = np.concatenate([d.qpos[nm.qpos], d.qvel[nm.qvel]])
        y = measure(m, d, nm, law.heels[min(k, law.samples - 1)], scratch)
        c = law.command(k, y)
        queue = np.concatenate([held, np.clip(c, -law.limit, law.limit)[None]])
        tau = (1.0 - law.a) * tau_prev + law.a * queue[0]
        held, tau_prev = queue[1:], tau
        d.ctrl[nm.actuator] = tau * nm.sign
        mujoco.mj_step(m, d)
        taus[k], cmds[k] = tau, c
    return Replay(xs, taus, cmds)
