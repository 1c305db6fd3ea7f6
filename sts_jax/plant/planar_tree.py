"""Which MuJoCo models the closed-form planar backend (:mod:`sts_jax.plant.planar`) can represent, and the static
tree it reads from one.

:func:`check_model` refuses, with a one-line ``ValueError`` naming the element, anything the planar dynamics do
not model (a non-hinge joint, hinges not all parallel, contacts, equality constraints or joint limits that
would act, springs, tendons, an integrator other than Euler, disable flags it cannot follow, an actuator that
is not a plain motor on its joint) and returns the :class:`PlanarTree`: parents, hinge signs and anchors, the
plane, gravity and the projections the backend needs, all numpy.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from sts_jax.plant.model import JointMap

_DSBL = mujoco.mjtDisableBit
# Disable flags the backend can follow (the rest change the smooth dynamics in ways it does not model).
_HANDLED_DSBL = (
    _DSBL.mjDSBL_CONSTRAINT
    | _DSBL.mjDSBL_EQUALITY
    | _DSBL.mjDSBL_FRICTIONLOSS
    | _DSBL.mjDSBL_LIMIT
    | _DSBL.mjDSBL_CONTACT
    | _DSBL.mjDSBL_SPRING
    | _DSBL.mjDSBL_GRAVITY
    | _DSBL.mjDSBL_CLAMPCTRL
    | _DSBL.mjDSBL_WARMSTART
    | _DSBL.mjDSBL_FILTERPARENT
    | _DSBL.mjDSBL_REFSAFE
    | _DSBL.mjDSBL_SENSOR
    | _DSBL.mjDSBL_MIDPHASE
    | _DSBL.mjDSBL_EULERDAMP
    | _DSBL.mjDSBL_AUTORESET
    | _DSBL.mjDSBL_NATIVECCD
    | _DSBL.mjDSBL_ISLAND
    | _DSBL.mjDSBL_MULTICCD
)


@dataclasses.dataclass(frozen=True, eq=False)
class PlanarTree:
    """Static structure of a planar hinge tree, read from a ``mujoco.MjModel`` (numpy; see :func:`check_model`).

    Attributes:
        bodies: MuJoCo ids of the moving bodies (parents before children), (nb,).
        parent: Index into ``bodies`` of each body's parent, -1 for a fixed parent, (nb,).
        dof: Canonical joint index of each body's hinge, -1 for a body welded to its parent, (nb,).
        sigma: Rotation about ``axis`` per unit canonical angle of the body's hinge (+-1; 0 without one), (nb,).
        phi0: Rotation offset ``sigma_axis * qpos0`` of each hinge, rad, (nb,).
        anchor: Hinge anchor (``jnt_pos``) in plane coordinates of the body frame, m, (nb, 2).
        axis: Unit hinge axis in the world, (3,).
        plane: World directions of the plane coordinates, (2, 3).
        gravity: Gravity in plane coordinates, m/s^2, (2,).
        rotation: World orientation of each body frame at ``qpos0``, (nb, 3, 3).
        inertial_rotation: ... and of its inertia frame (``body_iquat``), (nb, 3, 3).
        com_proj: Body-frame vector -> plane coordinates (3-D CoM to ``PlanarModel.com``), (nb, 2, 3).
        offset_proj: Parent-frame vector -> plane coordinates (``body_pos`` to ``PlanarModel.offset``), (nb, 2, 3).
        offset_base: World position of a fixed parent, plane coordinates, m, (nb, 2).
        gear: Actuator gear of each joint's motor, canonical order, (n,).
        clamp: Whether each motor's control is clamped to its range, (n,).
        timestep: The model's time step, s.
        implicit_damping: Euler's implicit damping (``mjDSBL_EULERDAMP`` not set).
    """

    bodies: np.ndarray
    parent: np.ndarray
    dof: np.ndarray
    sigma: np.ndarray
    phi0: np.ndarray
    anchor: np.ndarray
    axis: np.ndarray
    plane: np.ndarray
    gravity: np.ndarray
    rotation: np.ndarray
    inertial_rotation: np.ndarray
    com_proj: np.ndarray
    offset_proj: np.ndarray
    offset_base: np.ndarray
    gear: np.ndarray
    clamp: np.ndarray
    timestep: float
    implicit_damping: bool


def _name(m: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(m, obj, i) or f"#{i}"


def _refuse(problem: str) -> None:
    raise ValueError(f"planar backend cannot represent this model: {problem}")


def _check_options(m: mujoco.MjModel) -> None:
    opt = m.opt
    if opt.integrator != mujoco.mjtIntegrator.mjINT_EULER:
        _refuse(f"integrator {mujoco.mjtIntegrator(opt.integrator).name}; only Euler (mjINT_EULER) is reproduced")
    unhandled = int(opt.disableflags) & ~int(_HANDLED_DSBL)
    if unhandled:
        names = [b.name for b in _DSBL.__members__.values() if b.name != "mjNDISABLE" and unhandled & int(b)]
        _refuse(f"disable flags {', '.join(names)} are not modelled")
    if int(opt.enableflags) & int(mujoco.mjtEnableBit.mjENBL_SLEEP):
        _refuse("sleeping islands (mjENBL_SLEEP) are not modelled")
    if opt.density > 0 or opt.viscosity > 0:
        _refuse("fluid forces (opt.density / opt.viscosity > 0) are not modelled")


def _check_passive_and_constraints(m: mujoco.MjModel) -> None:
    dsbl = int(m.opt.disableflags)
    off = lambda bit: bool(dsbl & int(bit))  # noqa: E731
    constraints = not off(_DSBL.mjDSBL_CONSTRAINT)
    if m.ntendon:
        _refuse(f"{m.ntendon} tendon(s)")
    if m.nflex or m.nskin:
        _refuse("flex / skin objects")
    if m.nplugin:
        _refuse("engine plugins")
    if m.nmocap:
        _refuse("mocap bodies")
    if np.any(m.body_gravcomp != 0):
        _refuse("gravity compensation (body gravcomp)")
    if constraints and not off(_DSBL.mjDSBL_EQUALITY) and m.neq and np.any(m.eq_active0):
        _refuse(f'{m.neq} equality constraint(s) (disable them with <flag equality="disable"/>)')
    if constraints and not off(_DSBL.mjDSBL_LIMIT) and np.any(m.jnt_limited):
        j = int(np.flatnonzero(m.jnt_limited)[0])
        _refuse(f'joint {_name(m, mujoco.mjtObj.mjOBJ_JOINT, j)!r} has an enforced range (limited="true")')
    if constraints and not off(_DSBL.mjDSBL_FRICTIONLOSS) and np.any(m.dof_frictionloss > 0):
        _refuse("dry friction (dof_frictionloss > 0)")
    if not off(_DSBL.mjDSBL_SPRING) and (np.any(m.jnt_stiffness != 0) or np.any(m.jnt_stiffnesspoly != 0)):
        _refuse("joint springs (stiffness != 0)")
    if np.any(m.dof_dampingpoly != 0):
        _refuse("nonlinear joint damping (dampingpoly)")
    if constraints and not off(_DSBL.mjDSBL_CONTACT):
        if m.npair:
            _refuse(f"{m.npair} explicit contact pair(s) with contacts enabled")
        ct, ca, gb = m.geom_contype, m.geom_conaffinity, m.geom_bodyid
        weld = m.body_weldid[gb]
        for a in range(m.ngeom):
            for b in range(a + 1, m.ngeom):
                if weld[a] == weld[b]:
                    continue  # same rigid body, or both fixed to the world
                if (ct[a] & ca[b]) or (ct[b] & ca[a]):
                    _refuse(
                        f"geoms {_name(m, mujoco.mjtObj.mjOBJ_GEOM, a)!r} and "
                        f"{_name(m, mujoco.mjtObj.mjOBJ_GEOM, b)!r} can collide; disable contacts "
                        '(<flag contact="disable"/>) or set their contype/conaffinity to 0'
                    )


def _check_actuators(m: mujoco.MjModel, joints: JointMap) -> None:
    for a in range(m.nu):
        name = _name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            _refuse(f"actuator {name!r} does not act on a joint")
        if (
            m.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE
            or m.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED
            or m.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE
            or m.actuator_gainprm[a, 0] != 1.0
            or np.any(m.actuator_gainprm[a, 1:] != 0)
        ):
            _refuse(f"actuator {name!r} is not a torque motor (gain 1, no dynamics or bias)")
        if m.actuator_forcelimited[a]:
            _refuse(f"actuator {name!r} has a force range (forcelimited)")
        if np.any(m.actuator_gear[a, 1:] != 0):
            _refuse(f"actuator {name!r} has a multi-component gear")
        if m.actuator_damping[a] != 0 or m.actuator_armature[a] != 0 or m.actuator_delay[a] != 0:
            _refuse(f"actuator {name!r} has damping, armature or delay of its own")
        group = int(m.actuator_group[a])
        if 0 <= group < 31 and int(m.opt.disableactuator) & (1 << group):
            _refuse(f"actuator {name!r} is in a disabled actuator group")
    if np.any(m.jnt_actfrclimited):
        _refuse("joint actuator-force limits (actfrclimited)")
    for k, a in enumerate(joints.actuator):
        jid = m.dof_jntid[joints.qvel[k]]
        if m.actuator_trnid[a, 0] != jid:
            _refuse(
                f"actuator {_name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, int(a))!r} does not drive joint {joints.names[k]!r}"
            )


def check_model(m: mujoco.MjModel, joints: JointMap | None = None) -> PlanarTree:
    """The planar structure of ``m``, or a ``ValueError`` naming what the planar backend cannot represent.

    Args:
        m: A native model (the plant's fused ``sim_model``).
        joints: The joint map (default: the model's hinge joints in dof order, as canonical joints).
    """
    _check_options(m)
    for j in range(m.njnt):
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            kind = mujoco.mjtJoint(m.jnt_type[j]).name.removeprefix("mjJNT_").lower()
            _refuse(f"joint {_name(m, mujoco.mjtObj.mjOBJ_JOINT, j)!r} is a {kind} joint; only hinges are supported")
    for b in range(m.nbody):
        if m.body_jntnum[b] > 1:
            _refuse(
                f"body {_name(m, mujoco.mjtObj.mjOBJ_BODY, b)!r} has {m.body_jntnum[b]} joints; at most one "
                "hinge per body is supported"
            )
    if m.njnt == 0:
        _refuse("no joints")
    if joints is None:
        n = m.nv
        names = tuple(_name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt))
        act = [next((a for a in range(m.nu) if m.actuator_trnid[a, 0] == j), -1) for j in range(m.njnt)]
        if min(act, default=0) < 0:
            _refuse("a joint without an actuator (pass a JointMap)")
        joints = JointMap(names, np.arange(n), np.arange(n), np.array(act, dtype=int), np.ones(n))
    if sorted(int(i) for i in joints.qvel) != list(range(m.nv)):
        _refuse(f"the joint map covers dofs {sorted(int(i) for i in joints.qvel)} of {m.nv}; it must cover all")
    _check_passive_and_constraints(m)
    _check_actuators(m, joints)

    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    mujoco.mj_kinematics(m, d)
    xmat = d.xmat.reshape(-1, 3, 3)
    world_axes = np.array([xmat[m.jnt_bodyid[j]] @ m.jnt_axis[j] for j in range(m.njnt)])
    world_axes /= np.linalg.norm(world_axes, axis=1, keepdims=True)
    axis = world_axes[0]
    for j in range(1, m.njnt):
        if abs(abs(float(axis @ world_axes[j])) - 1.0) > 1e-9:
            first, other = _name(m, mujoco.mjtObj.mjOBJ_JOINT, 0), _name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            _refuse(
                f"hinge axes are not parallel: joint {other!r} turns about {np.round(world_axes[j], 6).tolist()} "
                f"(world) but joint {first!r} about {np.round(axis, 6).tolist()}"
            )
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    plane = np.stack([e1, e2])  # e1 x e2 = axis: a rotation by +theta about the axis is the 2-D rotation

    moving = [b for b in range(1, m.nbody) if m.body_weldid[b] != 0]
    index = {b: i for i, b in enumerate(moving)}
    canon_of_dof = {int(dof): k for k, dof in enumerate(joints.qvel)}
    nb = len(moving)
    parent, dof = np.full(nb, -1), np.full(nb, -1)
    sigma, phi0, anchor = np.zeros(nb), np.zeros(nb), np.zeros((nb, 2))
    com_proj = np.zeros((nb, 2, 3))
    offset_proj, offset_base = np.zeros((nb, 2, 3)), np.zeros((nb, 2))
    for i, b in enumerate(moving):
        p = int(m.body_parentid[b])
        parent[i] = index.get(p, -1)
        if parent[i] < 0:
            offset_base[i] = plane @ d.xpos[p]
        offset_proj[i] = plane @ xmat[p]
        com_proj[i] = plane @ xmat[b]
        if m.body_jntnum[b]:
            j = int(m.body_jntadr[b])
            s = float(np.sign(axis @ world_axes[j]))
            k = canon_of_dof[int(m.jnt_dofadr[j])]
            dof[i] = k
            sigma[i] = s * float(joints.sign[k])
            phi0[i] = s * float(m.qpos0[m.jnt_qposadr[j]])
            anchor[i] = plane @ xmat[b] @ m.jnt_pos[j]
    gravity = np.zeros(2) if m.opt.disableflags & int(_DSBL.mjDSBL_GRAVITY) else plane @ m.opt.gravity
    gear = m.actuator_gear[joints.actuator, 0].astype(float)
    clamp = m.actuator_ctrllimited[joints.actuator].astype(bool) & ~bool(
        m.opt.disableflags & int(_DSBL.mjDSBL_CLAMPCTRL)
    )
    iquat = np.zeros((nb, 9))
    for i, b in enumerate(moving):
        mujoco.mju_quat2Mat(iquat[i], m.body_iquat[b])
    return PlanarTree(
        bodies=np.array(moving, dtype=int),
        parent=parent,
        dof=dof,
        sigma=sigma,
        phi0=phi0,
        anchor=anchor,
        axis=axis,
        plane=plane,
        gravity=gravity,
        rotation=xmat[moving],
        inertial_rotation=xmat[moving] @ iquat.reshape(nb, 3, 3),
        com_proj=com_proj,
        offset_proj=offset_proj,
        offset_base=offset_base,
        gear=gear,
        clamp=clamp,
        timestep=float(m.opt.timestep),
        implicit_damping=not bool(m.opt.disableflags & int(_DSBL.mjDSBL_EULERDAMP)),
    )


# --- 2-D spatial algebra on tuples of scalars (Python 0.0 stands for a structural zero and is skipped) ---
