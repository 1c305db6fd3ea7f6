"""Load a plant (MJCF -> native ``mujoco.MjModel`` and ``mjx.Model``), its joint map and its parameters.

Joint convention: the package works in one canonical joint order, :data:`JOINTS`
(``hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l``), in radians, flexion (hip, knee) and dorsiflexion
(ankle) positive, zero standing. The MJCF hinge axes are signed so that each ``qpos`` already is that
angle; :class:`JointMap` holds the (model-specific) qpos/qvel/actuator indices and the sign, and is the one
place where internal and user-facing (degrees) coordinates meet.

Plant parameters that a sweep varies (:class:`PlantParams`) are JAX arrays written into the ``mjx.Model``
inside jit by :func:`apply_params`, so one compile serves a whole population under ``jax.vmap``.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from sts_jax import anthropometry as anth

JOINTS: tuple[str, ...] = ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l")
"""Canonical joint order used by every array of the package."""

JOINT_TYPES: tuple[str, ...] = ("hip", "knee", "ankle")

SEGMENTS: tuple[str, ...] = tuple(anth.DE_LEVA_MALE)
"""de Leva segments, the order of ``PlantParams.segment_mass_scale``."""

MODELS: tuple[str, ...] = ("human_exo", "exo")
"""Models shipped in ``mjcf/``; the first is the default plant."""


def mjcf_path(name: str) -> Path:
    """Path of a shipped MJCF model (``"human_exo"`` or ``"exo"``), or of a user's file given by path."""
    if name.endswith(".xml"):
        path = Path(name)
        if not path.is_file():
            raise FileNotFoundError(f"MJCF file not found: {path}")
        return path
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; shipped models are {', '.join(MODELS)} (or pass a path to .xml)")
    repo = Path(__file__).resolve().parent.parent / "mjcf" / f"{name}.xml"
    if repo.is_file():
        return repo
    return Path(str(importlib.resources.files("sts_jax.mjcf") / f"{name}.xml"))


class JointMap(NamedTuple):
    """Where each canonical joint lives in a model.

    Attributes:
        names: Canonical joint names (:data:`JOINTS`).
        qpos: qpos index of each joint, shape (6,).
        qvel: qvel (dof) index of each joint, shape (6,).
        actuator: Index of the motor driving each joint, shape (6,).
        sign: +1 where qpos is flexion-positive, -1 where it is extension-positive, shape (6,).
    """

    names: tuple[str, ...]
    qpos: np.ndarray
    qvel: np.ndarray
    actuator: np.ndarray
    sign: np.ndarray

    def to_degrees(self, q_internal) -> np.ndarray:
        """Canonical-order internal angles (rad, (..., 6)) -> user-facing flexion-positive degrees."""
        return np.rad2deg(np.asarray(q_internal) * self.sign)

    def from_degrees(self, q_deg) -> np.ndarray:
        """User-facing flexion-positive degrees (..., 6) -> canonical-order internal radians."""
        return np.deg2rad(np.asarray(q_deg, dtype=float)) * self.sign

    def index(self, joint: str) -> int:
        """Canonical index of a joint name; a clear error for an unknown one."""
        if joint not in self.names:
            raise ValueError(f"unknown joint {joint!r}; joints are {', '.join(self.names)}")
        return self.names.index(joint)


def joint_map(m: mujoco.MjModel) -> JointMap:
    """Build the :class:`JointMap` of a model whose hinge joints and motors are named as in :data:`JOINTS`."""
    qpos, qvel, act = [], [], []
    for name in JOINTS:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"model has no joint {name!r}; it needs hinge joints named {', '.join(JOINTS)}")
        if m.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(f"joint {name!r} must be a hinge")
        aid = next((a for a in range(m.nu) if m.actuator_trnid[a, 0] == jid), -1)
        if aid < 0:
            raise ValueError(f"no actuator drives joint {name!r}")
        qpos.append(m.jnt_qposadr[jid])
        qvel.append(m.jnt_dofadr[jid])
        act.append(aid)
    if m.nv != len(JOINTS):
        raise ValueError(f"expected {len(JOINTS)} degrees of freedom, model has {m.nv}")
    # The shipped MJCF axes make qpos flexion-positive; a user model states its own signs by building a
    # JointMap by hand.
    return JointMap(JOINTS, np.array(qpos), np.array(qvel), np.array(act), np.ones(len(JOINTS)))


class PlantParams(NamedTuple):
    """Plant parameters applied inside jit (a pytree: vmap/grad over any field).

    Attributes:
        body_mass: Wearer body mass in kg (scales every wearer segment; the exo is unchanged).
        height_scale: Wearer stature / 1.75 m (scales wearer segment lengths and CoM offsets, and the
            joint positions the exo links sit on; inertias scale with mass x length^2).
        segment_mass_scale: Extra factor per de Leva segment (:data:`SEGMENTS`), shape (8,).
        joint_damping: Viscous damping per joint in N m s/rad, canonical order, shape (6,).
        torque_limit: Motor torque limit per joint in N m, canonical order, shape (6,).
    """

    body_mass: jnp.ndarray
    height_scale: jnp.ndarray
    segment_mass_scale: jnp.ndarray
    joint_damping: jnp.ndarray
    torque_limit: jnp.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class Plant:
    """A loaded plant: native and MJX models, joint map and the static data :func:`apply_params` needs.

    Treat it as a static (closed-over) argument of jitted functions; it is not a pytree.

    Attributes:
        name: Model name or path.
        mj_model: Native MuJoCo model (float64).
        mjx_model: MJX model with the nominal parameters.
        joints: The joint map.
        wearer_bodies: Body ids of wearer segments (empty for ``exo``).
        wearer_segment: Index into :data:`SEGMENTS` of each wearer body.
        scaled_pos_bodies: Bodies whose position in their parent scales with the wearer's height.
        nominal_mass: Wearer body mass (kg) the MJCF was built for; NaN-free 75.0 for ``exo``.
    """

    name: str
    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    joints: JointMap
    wearer_bodies: np.ndarray
    wearer_segment: np.ndarray
    scaled_pos_bodies: np.ndarray
    nominal_mass: float = anth.SUBJECT_MASS

    @property
    def has_wearer(self) -> bool:
        return self.wearer_bodies.size > 0

    @property
    def dt(self) -> float:
        """Simulation time step in s."""
        return float(self.mj_model.opt.timestep)


def load(name: str = "human_exo") -> Plant:
    """Load a plant by name (``"human_exo"``, the default, or ``"exo"``) or by MJCF path.

    Example:
        >>> plant = load("human_exo")
        >>> plant.joints.names[:3]
        ('hip_r', 'knee_r', 'ankle_r')
    """
    m = mujoco.MjModel.from_xml_path(str(mjcf_path(name)))
    joints = joint_map(m)
    body_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(m.nbody)]
    wearer, segment = [], []
    for b, body in enumerate(body_names):
        if body.startswith("human_"):
            seg = body[len("human_"):].rsplit("_", 1)[0]
            wearer.append(b)
            segment.append(SEGMENTS.index(seg))
    # Bodies that sit on a wearer joint (carriers and the exo links welded at a joint) move with stature;
    # bodies fixed to the world (feet) keep their place.
    scaled = [b for b in range(1, m.nbody) if m.body_parentid[b] != 0] if wearer else []
    return Plant(
        name=name,
        mj_model=m,
        mjx_model=mjx.put_model(m),
        joints=joints,
        wearer_bodies=np.array(wearer, dtype=int),
        wearer_segment=np.array(segment, dtype=int),
        scaled_pos_bodies=np.array(scaled, dtype=int),
    )


def default_params(plant: Plant) -> PlantParams:
    """Nominal parameters: the MJCF's wearer (75 kg, 1.75 m), its damping and its motor limits."""
    m, j = plant.mj_model, plant.joints
    return PlantParams(
        body_mass=jnp.asarray(plant.nominal_mass),
        height_scale=jnp.asarray(1.0),
        segment_mass_scale=jnp.ones(len(SEGMENTS)),
        joint_damping=jnp.asarray(m.dof_damping[j.qvel]),
        torque_limit=jnp.asarray(m.actuator_ctrlrange[j.actuator, 1]),
    )


def apply_params(plant: Plant, params: PlantParams) -> mjx.Model:
    """Return ``plant.mjx_model`` with ``params`` written in (traceable; use inside jit/vmap/grad)."""
    mx, j = plant.mjx_model, plant.joints
    updates = {
        "dof_damping": mx.dof_damping.at[j.qvel].set(params.joint_damping),
        "actuator_ctrlrange": mx.actuator_ctrlrange.at[j.actuator].set(
            jnp.stack([-params.torque_limit, params.torque_limit], axis=-1)
        ),
    }
    if plant.has_wearer:
        wb = plant.wearer_bodies
        mass_scale = params.body_mass / plant.nominal_mass * params.segment_mass_scale[plant.wearer_segment]
        h = params.height_scale
        updates["body_mass"] = mx.body_mass.at[wb].multiply(mass_scale)
        updates["body_inertia"] = mx.body_inertia.at[wb].multiply((mass_scale * h**2)[:, None])
        updates["body_ipos"] = mx.body_ipos.at[wb].multiply(h)
        updates["body_pos"] = mx.body_pos.at[plant.scaled_pos_bodies].multiply(h)
    return mx.replace(**updates)


def total_mass(model: mjx.Model | mujoco.MjModel):
    """Total plant mass in kg (fixed bodies included)."""
    return model.body_mass.sum()
