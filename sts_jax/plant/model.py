"""The model stage: load a plant (MJCF -> native ``mujoco.MjModel``), its joint map and its parameters.

Joint convention: the package works in one canonical joint order, :data:`~sts_jax.conventions.JOINTS`
(``hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l``), in radians, flexion (hip, knee) and dorsiflexion
(ankle) positive, zero standing. The MJCF hinge axes are signed so that each ``qpos`` already is that
angle; :class:`JointMap` holds the (model-specific) qpos/qvel/actuator indices and the sign, and is the one
place where internal and user-facing (degrees) coordinates meet.

Plant parameters that a sweep varies (:class:`PlantParams`) are JAX arrays. :func:`body_properties` turns
them into the mass, CoM and inertia of every simulated rigid body inside jit (backend-agnostic); a
simulator backend (:mod:`sts_jax.plant.simulator`) writes those into its own model, so one compile serves a whole
population under ``jax.vmap``.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from sts_jax.conventions import BASE_JOINTS, CONTACT_MODELS, JOINT_TYPES, JOINTS, MODELS, SIDES  # noqa: F401
from sts_jax.plant import anthropometry as anth

SEGMENTS: tuple[str, ...] = tuple(anth.DE_LEVA_MALE)
"""de Leva segments, the order of ``PlantParams.segment_mass_scale``."""


def mjcf_path(name: str) -> Path:
    """Path of a shipped MJCF model (``"human_exo"``, ``"exo"`` or the contact plant ``"human_exo_contact"``),
    or of a user's file given by path."""
    if name.endswith(".xml"):
        path = Path(name)
        if not path.is_file():
            raise FileNotFoundError(f"MJCF file not found: {path}")
        return path
    if name not in MODELS and name not in CONTACT_MODELS.values():
        raise ValueError(f"unknown model {name!r}; shipped models are {', '.join(MODELS)} (or pass a path to .xml)")
    repo = Path(__file__).resolve().parents[2] / "mjcf" / f"{name}.xml"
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

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.names)

    def to_degrees(self, q_internal) -> np.ndarray:
        """Canonical-order internal angles (rad, (..., 6)) -> user-facing flexion-positive degrees."""
        return np.rad2deg(np.asarray(q_internal) * self.sign)

    def from_degrees(self, q_deg) -> np.ndarray:
        """User-facing flexion-positive degrees (..., 6) -> canonical-order internal radians."""
        return np.deg2rad(np.asarray(q_deg, dtype=float)) * self.sign

    def index(self, joint: str) -> int:  # type: ignore[override]  # a joint's index, by name
        """Canonical index of a joint name; a clear error for an unknown one."""
        if joint not in self.names:
            raise ValueError(f"unknown joint {joint!r}; joints are {', '.join(self.names)}")
        return self.names.index(joint)


MJCF_REQUIREMENTS = (
    f"a model needs hinge joints named {', '.join(JOINTS)} (no other degree of freedom but a contact plant's "
    f"floating base {', '.join(BASE_JOINTS)}: slide, slide, hinge), a motor driving each "
    '(<motor joint="knee_r"/>; the shipped models name each motor after its joint), for the studies a body per '
    'foot whose name contains "foot" (the base of support), and wearer bodies, if any, named '
    f"human_<segment>_<side> (segment: {', '.join(SEGMENTS)}; side: {', '.join(SIDES)}), as mjcf/human_exo.xml does"
)
"""The names a custom MJCF must use, in one line: every :class:`MJCFError` ends with it."""


class MJCFError(ValueError):
    """A model that does not name its joints, motors or bodies as the package needs; the one-line message says
    what is missing and ends with :data:`MJCF_REQUIREMENTS`."""

    def __init__(self, problem: str) -> None:
        super().__init__(f"{problem}; {MJCF_REQUIREMENTS}")


def joint_map(m: mujoco.MjModel) -> JointMap:
    """Build the :class:`JointMap` of a model whose hinge joints and motors are named as in :data:`JOINTS`.

    Raises:
        MJCFError: a joint missing or not a hinge, a joint no actuator drives, or other degrees of freedom.
    """
    qpos, qvel, act = [], [], []
    for name in JOINTS:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            found = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}" for j in range(m.njnt)]
            raise MJCFError(f"model has no joint {name!r} (its joints: {', '.join(found) or 'none'})")
        if m.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
            raise MJCFError(f"joint {name!r} must be a hinge")
        aid = next((a for a in range(m.nu) if m.actuator_trnid[a, 0] == jid), -1)
        if aid < 0:
            raise MJCFError(f"no actuator drives joint {name!r}")
        qpos.append(m.jnt_qposadr[jid])
        qvel.append(m.jnt_dofadr[jid])
        act.append(aid)
    n_base = 0 if base_qpos(m) is None else len(BASE_JOINTS)
    if m.nv != len(JOINTS) + n_base:
        base = f" + {n_base} of the floating base" if n_base else ""
        raise MJCFError(f"expected {len(JOINTS)}{base} degrees of freedom, model has {m.nv}")
    # The shipped MJCF axes make qpos flexion-positive; a user model states its own signs by building a
    # JointMap by hand.
    return JointMap(JOINTS, np.array(qpos), np.array(qvel), np.array(act), np.ones(len(JOINTS)))


_BASE_TYPES = (mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE)


def base_qpos(m: mujoco.MjModel) -> np.ndarray | None:
    """qpos indices of a contact plant's floating base (:data:`~sts_jax.conventions.BASE_JOINTS`: slide x, slide
    z, pitch hinge), which are also its qvel (dof) indices, or ``None`` for a model without one (a welded plant).

    Raises:
        MJCFError: some but not all base joints, one of the wrong type, or qpos and dof indices that differ.
    """
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in BASE_JOINTS]
    if all(i < 0 for i in ids):
        return None
    for name, jid, kind in zip(BASE_JOINTS, ids, _BASE_TYPES):
        if jid < 0 or m.jnt_type[jid] != kind:
            raise MJCFError(f"floating base joint {name!r} missing or not a {kind.name.removeprefix('mjJNT_').lower()}")
    qpos, dof = np.array([m.jnt_qposadr[i] for i in ids]), np.array([m.jnt_dofadr[i] for i in ids])
    if not np.array_equal(qpos, dof):
        raise MJCFError(f"floating base joints at qpos {qpos.tolist()} but dofs {dof.tolist()}: put them first")
    return qpos


class PlantParams(NamedTuple):
    """Plant parameters applied inside jit (a pytree: vmap/grad over any field).

    Attributes:
        body_mass: Wearer body mass in kg (scales every wearer segment; the exo is unchanged).
        height_scale: Wearer stature / 1.75 m (scales wearer segment lengths and CoM offsets, and the
            joint positions the exo links sit on; inertias scale with mass x length^2).
        segment_mass_scale: Extra factor per de Leva segment (:data:`SEGMENTS`), shape (8,).
        side_mass_scale: Extra factor on every wearer part of each side (:data:`~sts_jax.conventions.SIDES`
            order: right, left), shape (2,): left/right asymmetry (each chain carries half the upper body, so
            a side's factor applies to its half too).
        joint_damping: Viscous damping per joint in N m s/rad, canonical order, shape (6,).
        torque_limit: Motor torque limit per joint in N m, canonical order, shape (6,).
        armature: Extra joint inertia (reflected rotor inertia, MuJoCo's armature) in kg m^2, shape (6,).
        segment_length_scale: Extra length factor per de Leva segment (:data:`SEGMENTS`), shape (8,), on top of
            ``height_scale``: a moving segment's parts (their CoM offsets, and the exo parts on it), the joint
            at its far end (the next body's origin) and its inertia (x length^2) follow it. The feet are welded
            to the floor and keep their geometry (their factor has no effect).
        segment_com_scale: Factor on each de Leva segment's CoM offset from its body's origin joint, shape (8,)
            (1: de Leva's CoM location; 1.05 puts the CoM 5 % further along the segment).
    """

    body_mass: jnp.ndarray
    height_scale: jnp.ndarray
    segment_mass_scale: jnp.ndarray
    joint_damping: jnp.ndarray
    torque_limit: jnp.ndarray
    armature: jnp.ndarray
    side_mass_scale: jnp.ndarray
    segment_length_scale: jnp.ndarray
    segment_com_scale: jnp.ndarray


class RigidParts(NamedTuple):
    """The named bodies of the detailed model, grouped into the rigid bodies that MJX simulates.

    MuJoCo's ``fusestatic`` merges every jointless (welded) body into its parent, which makes MJX about
    four times faster here (7 instead of 43 bodies). The part data below let :func:`apply_params`
    rebuild each fused body's mass, CoM and inertia from scaled parts inside jit.

    Attributes:
        fused_body: Fused-model body id of each part's rigid body, (P,).
        mass: Part masses, kg, (P,).
        pos: Part body origin in its rigid body's frame, m, (P, 3) (scales with stature).
        ipos: Part CoM offset from its own origin, in the rigid body's frame, m, (P, 3).
        inertia: Part inertia about its CoM in the rigid body's frame, kg m^2, (P, 3, 3).
        wearer: 1.0 for wearer segments (scaled by mass and stature), 0.0 for exo links, (P,).
        segment: Index into :data:`SEGMENTS` for wearer parts (0 for exo parts), (P,).
        side: Index into :data:`~sts_jax.conventions.SIDES` for wearer parts (0 for exo parts), (P,).
        moving: Fused ids of the bodies to rewrite (those carrying a joint).
        body_segment: The de Leva segment whose length each fused body's geometry follows (its heaviest
            wearer part's; -1 for a body without wearer parts), (nbody,).
        on_joint: Fused ids of moving bodies whose origin sits on a wearer joint above another moving
            body (their offset in the parent scales with stature; the ankle's place on the floor does not).
    """

    fused_body: np.ndarray
    mass: np.ndarray
    pos: np.ndarray
    ipos: np.ndarray
    inertia: np.ndarray
    wearer: np.ndarray
    segment: np.ndarray
    side: np.ndarray
    moving: np.ndarray
    on_joint: np.ndarray
    body_segment: np.ndarray


def _rigid_parts(detailed: mujoco.MjModel, fused: mujoco.MjModel) -> RigidParts:
    d = mujoco.MjData(detailed)
    mujoco.mj_kinematics(detailed, d)
    rows = []
    for b in range(1, detailed.nbody):
        carrier = detailed.body_weldid[b]
        if carrier == 0 or detailed.body_mass[b] == 0:
            continue  # welded to the world: no dynamics
        name = mujoco.mj_id2name(detailed, mujoco.mjtObj.mjOBJ_BODY, b)
        fused_id = mujoco.mj_name2id(
            fused, mujoco.mjtObj.mjOBJ_BODY, mujoco.mj_id2name(detailed, mujoco.mjtObj.mjOBJ_BODY, carrier)
        )
        Rc = d.xmat[carrier].reshape(3, 3)  # carrier frame -> world
        pos = Rc.T @ (d.xpos[b] - d.xpos[carrier])
        ipos = Rc.T @ (d.xipos[b] - d.xpos[b])
        Ri = Rc.T @ d.ximat[b].reshape(3, 3)
        inertia = Ri @ np.diag(detailed.body_inertia[b]) @ Ri.T
        wearer = name.startswith("human_")
        seg, side_i = (SEGMENTS.index(_segment_of(name)), _side_of(name)) if wearer else (0, 0)
        rows.append((fused_id, detailed.body_mass[b], pos, ipos, inertia, float(wearer), seg, side_i))
    cols = list(zip(*rows))
    moving = np.unique(np.array(cols[0]))
    on_joint = np.array([b for b in moving if fused.body_parentid[b] != 0], dtype=int)
    fused_body, mass, pos, ipos, inertia, wearer, segment, side = (np.array(c) for c in cols)
    body_segment = np.full(fused.nbody, -1, dtype=int)
    for b in moving:
        own = (fused_body == b) & (wearer > 0)
        if own.any():
            body_segment[b] = segment[own][np.argmax(mass[own])]
    return RigidParts(
        fused_body,
        mass,
        pos,
        ipos,
        inertia,
        wearer,
        segment,
        side,
        moving=moving,
        on_joint=on_joint,
        body_segment=body_segment,
    )


@dataclasses.dataclass(frozen=True, eq=False)
class Plant:
    """A loaded plant: native and MJX models, joint map and the static data :func:`apply_params` needs.

    Treat it as a static (closed-over) argument of jitted functions; it is not a pytree.

    Attributes:
        name: Model name or path.
        mj_model: Native MuJoCo model as written in the MJCF (every named body; float64).
        sim_model: Native model with welded bodies fused: what the simulators integrate (same dynamics).
        joints: The joint map (valid for both native models).
        parts: Data to rebuild fused bodies from scaled parts.
        all_parts: Every body with mass, fixed ones included, as (mass kg, is-wearer, segment index, side
            index) arrays:
            what :func:`plant_mass` sums.
        nominal_mass: Wearer body mass (kg) the MJCF was built for: the sum of its wearer bodies (rounded to
            1e-9 kg; the shipped model's 16 bodies sum to 75 kg within 1e-14), 75 kg for a model without one.
        nominal_height: Wearer stature (m) the MJCF was built for: 1.75 m x its ankle-to-hip length over the
            shipped ``human_exo``'s (the segments scale with stature), rounded to 1e-9 m.
    """

    name: str
    mj_model: mujoco.MjModel
    sim_model: mujoco.MjModel
    joints: JointMap
    parts: RigidParts
    all_parts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    nominal_mass: float = anth.SUBJECT_MASS
    nominal_height: float = anth.SUBJECT_HEIGHT

    @property
    def has_wearer(self) -> bool:
        return bool(self.parts.wearer.any())

    @property
    def floating_base(self) -> bool:
        """True for a contact plant (a floating base, :func:`base_qpos`); False for a welded one."""
        return base_qpos(self.mj_model) is not None

    @property
    def dt(self) -> float:
        """Simulation time step in s."""
        return float(self.mj_model.opt.timestep)

    @property
    def joint_range(self) -> np.ndarray:
        """Range of motion (rad, flexion-positive, canonical order), shape (6, 2): the MJCF joint ranges,
        which the physics does not enforce; a rollout outside them is flagged (see ``rollout``)."""
        m, j = self.mj_model, self.joints
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in j.names]
        r = m.jnt_range[jids] * j.sign[:, None]
        has = np.any(r != 0, axis=1)
        return np.where(has[:, None], np.sort(r, axis=1), np.array([-np.pi, np.pi]))


def load(name: str = "human_exo") -> Plant:
    """Load a plant by name (``"human_exo"``, the default, or ``"exo"``) or by MJCF path.

    Examples:
        >>> plant = load("human_exo")
        >>> plant.joints.names[:3]
        ('hip_r', 'knee_r', 'ankle_r')

    Loading the same unchanged file again returns the same :class:`Plant` (treat it as read-only).
    """
    path = mjcf_path(name).resolve()
    return _load(name, str(path), path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=16)
def _load(name: str, path: str, mtime_ns: int) -> Plant:
    # Cached on the file and its modification time: studies of one plant share it, and with it every
    # compiled function that takes its simulator as a static argument.
    del mtime_ns
    spec = mujoco.MjSpec.from_file(path)
    check_names(spec, Path(path).name)  # before MuJoCo compiles it: a renamed joint would stop there with a raw message
    # The detailed model keeps every welded body (their parts are what a wearer's parameters scale), whatever the
    # file's own compiler says; the simulated one fuses them (the contact MJCF asks for that itself).
    spec.compiler.fusestatic = False
    detailed = spec.compile()
    spec = mujoco.MjSpec.from_file(path)
    spec.compiler.fusestatic = True
    fused = spec.compile()
    joints = joint_map(detailed)
    if not _same_map(joint_map(fused), joints):
        raise ValueError("fusing welded bodies changed the joint layout")
    parts, all_parts = _rigid_parts(detailed, fused), _all_parts(detailed)
    mass, wearer = all_parts[0], all_parts[1] > 0
    if not wearer.any():
        return Plant(name, detailed, fused, joints, parts, all_parts)
    ref = _leg_length(str(mjcf_path("human_exo").resolve()))
    return Plant(
        name,
        detailed,
        fused,
        joints,
        parts,
        all_parts,
        nominal_mass=round(float(np.sum(mass[wearer])), 9),
        nominal_height=round(anth.SUBJECT_HEIGHT * _leg_length(path) / ref, 9),
    )


_JOINT_TRANSMISSIONS = (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT)


def check_names(spec: mujoco.MjSpec, source: str = "model") -> None:
    """Check a parsed (not yet compiled) MJCF against :data:`MJCF_REQUIREMENTS`: the joints of :data:`JOINTS`
    exist and are hinges, every joint motor drives a joint that exists, and every wearer body (``human_*``) is
    named ``human_<segment>_<side>``. ``source`` names the model in the message (its file name).

    Raises:
        MJCFError: the first name that does not fit, in one line that lists what the package needs.
    """
    joints = {j.name: j for j in spec.joints}
    for name in JOINTS:
        if name not in joints:
            raise MJCFError(f"{source} has no joint {name!r} (its joints: {', '.join(joints) or 'none'})")
        if joints[name].type != mujoco.mjtJoint.mjJNT_HINGE:
            raise MJCFError(f"{source}: joint {name!r} must be a hinge")
    for a in spec.actuators:
        if a.trntype in _JOINT_TRANSMISSIONS and a.target not in joints:
            raise MJCFError(
                f"{source}: actuator {a.name or '(unnamed)'!r} drives joint {a.target!r}, which it does not have "
                f"(its joints: {', '.join(joints)})"
            )
    for b in spec.bodies:
        if not b.name.startswith("human_"):
            continue
        segment, _, side = b.name[len("human_") :].rpartition("_")
        if segment not in SEGMENTS or side not in SIDES:
            raise MJCFError(f"{source}: wearer body {b.name!r} is not named human_<segment>_<side>")


@functools.lru_cache(maxsize=16)
def _leg_length(path: str) -> float:
    """Distance from the right ankle axis to the right hip axis at the model's zero pose (standing), m."""
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    j = joint_map(m)
    hip, ankle = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.names[i]) for i in (0, 2))
    return float(np.linalg.norm(d.xanchor[hip] - d.xanchor[ankle]))


def _all_parts(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rows = []
    for b in range(1, m.nbody):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        wearer = name.startswith("human_")
        seg, side_i = (SEGMENTS.index(_segment_of(name)), _side_of(name)) if wearer else (0, 0)
        rows.append((m.body_mass[b], float(wearer), seg, side_i))
    mass, is_wearer, segment, side = (np.array(c) for c in zip(*rows))
    return mass, is_wearer, segment.astype(int), side.astype(int)


def _segment_of(body_name: str) -> str:
    """de Leva segment of a wearer body ``human_<segment>_<side>``."""
    return body_name[len("human_") :].rsplit("_", 1)[0]


def _side_of(body_name: str) -> int:
    """Index in :data:`~sts_jax.conventions.SIDES` of a wearer body ``human_<segment>_<side>``."""
    side = body_name.rsplit("_", 1)[1]
    if side not in SIDES:
        raise ValueError(f"wearer body {body_name!r} does not end in a side ({', '.join(SIDES)})")
    return SIDES.index(side)


def _same_map(a: JointMap, b: JointMap) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(a[1:], b[1:]))


PARAM_RULES: dict[str, str] = {
    "body_mass": "> 0 kg",
    "height_scale": "> 0",
    "segment_mass_scale": "> 0",
    "joint_damping": ">= 0 N m s/rad",
    "torque_limit": "> 0 N m",
    "armature": ">= 0 kg m^2",
    "side_mass_scale": "> 0",
    "segment_length_scale": "> 0",
    "segment_com_scale": "> 0",
}
"""What each :class:`PlantParams` field must be (besides finite)."""


def params_valid(params: PlantParams) -> jnp.ndarray:
    """Traced validity flag of plant parameters: every field finite and within :data:`PARAM_RULES`.

    Usable inside jit/vmap: the closed loop folds it into its ``diverged`` flag, so a sweep lane with a
    non-physical value (a negative stature, a NaN mass) is flagged, never scored as good.
    """
    ok = jnp.asarray(True)
    for name, rule in PARAM_RULES.items():
        x = jnp.asarray(getattr(params, name))
        ok &= jnp.all(jnp.isfinite(x)) & jnp.all(x >= 0 if rule.startswith(">=") else x > 0)
    return ok


def check_params(params: PlantParams) -> PlantParams:
    """Raise ``ValueError`` naming the field if concrete plant parameters are non-physical; return them.

    Traced values (inside jit) pass through unchecked: :func:`params_valid` flags them there.
    """
    for name, rule in PARAM_RULES.items():
        x = getattr(params, name)
        if isinstance(x, jax.core.Tracer):
            continue
        a = np.asarray(x, dtype=float)
        bad = ~np.isfinite(a) | ((a < 0) if rule.startswith(">=") else (a <= 0))
        if bad.any():
            raise ValueError(f"PlantParams.{name} must be finite and {rule}, got {a.tolist()}")
    return params


def default_params(plant: Plant) -> PlantParams:
    """Nominal parameters: the MJCF's wearer (75 kg, 1.75 m), its damping, motor limits and armature."""
    m, j = plant.mj_model, plant.joints
    return PlantParams(
        body_mass=jnp.asarray(plant.nominal_mass),
        height_scale=jnp.asarray(1.0),
        segment_mass_scale=jnp.ones(len(SEGMENTS)),
        joint_damping=jnp.asarray(m.dof_damping[j.qvel]),
        torque_limit=jnp.asarray(m.actuator_ctrlrange[j.actuator, 1]),
        armature=jnp.asarray(m.dof_armature[j.qvel]),
        side_mass_scale=jnp.ones(len(SIDES)),
        segment_length_scale=jnp.ones(len(SEGMENTS)),
        segment_com_scale=jnp.ones(len(SEGMENTS)),
    )


class BodyProperties(NamedTuple):
    """Inertial properties of the simulated (fused) rigid bodies for given plant parameters.

    Only the rows of ``RigidParts.moving`` (bodies that carry a joint) are meaningful; the rest are zero.
    Frames are each body's own (fused-model) frame; inertia is diagonal because every hinge is along y,
    so products of inertia produce no torque about any joint axis (a test compares with the detailed model).

    Attributes:
        mass: Body mass, kg, (nbody,).
        com: CoM in the body frame, m, (nbody, 3).
        inertia: Diagonal of the inertia about the CoM, kg m^2, (nbody, 3).
        pos_scale: Factor on each body's nominal offset in its parent (stature scaling of joint
            positions), (nbody,).
    """

    mass: jnp.ndarray
    com: jnp.ndarray
    inertia: jnp.ndarray
    pos_scale: jnp.ndarray


def body_properties(plant: Plant, params: PlantParams) -> BodyProperties:
    """Mass, CoM and inertia of every fused body from the scaled parts (traceable; use inside jit/vmap/grad).

    Wearer parts scale their mass by ``body_mass / 75 kg x segment_mass_scale x side_mass_scale``, their offsets by
    ``height_scale`` and their inertia by mass x height^2; exo parts keep their own mass and CoM but move
    with the joints they sit on. Each fused body gets the parts' total mass, CoM and inertia about that CoM.
    """
    p = plant.parts
    nb = plant.sim_model.nbody
    if plant.has_wearer:
        has = p.body_segment >= 0
        body_length = jnp.where(has, params.segment_length_scale[np.maximum(p.body_segment, 0)], 1.0)  # (nb,)
        length = body_length[p.fused_body]  # each part follows its carrier segment's length
        h = jnp.where(p.wearer > 0, params.height_scale * length * params.segment_com_scale[p.segment], 1.0)
        hp = params.height_scale * length
        inertia_length = jnp.where(p.wearer > 0, params.height_scale * length, 1.0)
        # A moving foot (the contact plant's) keeps its geometry, as a welded one does: its contact spheres do
        # not scale, so neither do its parts' places (its mass still scales). Welded plants have no moving foot
        # and skip this (their trace is unchanged).
        on_foot = p.body_segment[p.fused_body] == SEGMENTS.index("foot")
        if on_foot.any():
            h, hp, inertia_length = (jnp.where(on_foot, 1.0, x) for x in (h, hp, inertia_length))
    else:
        h = hp = inertia_length = jnp.ones(len(p.mass))
    mass_scale = jnp.where(
        p.wearer > 0,
        params.body_mass / plant.nominal_mass * params.segment_mass_scale[p.segment] * params.side_mass_scale[p.side],
        1.0,
    )
    m = p.mass * mass_scale
    com = p.pos * hp[:, None] + p.ipos * h[:, None]
    inertia = p.inertia * (mass_scale * inertia_length**2)[:, None, None]
    M = jnp.zeros(nb).at[p.fused_body].add(m)
    C = jnp.zeros((nb, 3)).at[p.fused_body].add(m[:, None] * com) / jnp.maximum(M, 1e-12)[:, None]
    d = com - C[p.fused_body]
    parallel = m[:, None, None] * (jnp.sum(d * d, -1)[:, None, None] * jnp.eye(3) - d[:, :, None] * d[:, None, :])
    inertia_fused = jnp.zeros((nb, 3, 3)).at[p.fused_body].add(inertia + parallel)
    pos_scale = jnp.ones(nb)
    if plant.has_wearer:
        # Joint positions (each moving body's origin in its parent) follow the parent segment's length.
        parent = np.asarray(plant.sim_model.body_parentid)[p.on_joint]
        pos_scale = pos_scale.at[p.on_joint].set(params.height_scale * body_length[parent])
    return BodyProperties(M, C, jnp.diagonal(inertia_fused, axis1=-2, axis2=-1), pos_scale)


def plant_mass(plant: Plant, params: PlantParams) -> jnp.ndarray:
    """Total mass of the plant (wearer + exoskeleton, fixed bodies included), kg, for these parameters."""
    mass, wearer, seg, side = plant.all_parts
    scale = jnp.where(
        wearer > 0,
        params.body_mass / plant.nominal_mass * params.segment_mass_scale[seg] * params.side_mass_scale[side],
        1.0,
    )
    return jnp.sum(mass * scale)
