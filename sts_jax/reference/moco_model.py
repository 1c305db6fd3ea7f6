"""The planar OpenSim model the shipped reference is solved on, and its inverse dynamics (``opensim`` extra).

Model: a torque-driven planar chain built from ``sts_jax.plant.anthropometry.lumped_chain(mass, height, sides)``:
ground -> foot (welded, ankle axis ``ANKLE_HEIGHT`` above the floor) -> shank (ankle pin) -> thigh (knee
pin) -> pelvis with head, arms and trunk (hip pin). With ``sides=2`` both legs and the whole upper body are on
the one chain, which is exact for symmetric motion, so its joint torques are the SUM of the two sides. Each
coordinate has an ``ActivationCoordinateActuator`` (torque = activation x optimal force, activation a
first-order lag of the control, both in [-1, 1]), or a plain ``CoordinateActuator`` without the lag.

Coordinates (OpenSim names in :data:`COORDS`: ``hip_flexion``, ``knee_angle``, ``ankle_angle``) are flexion /
dorsiflexion positive, the project's convention: the ankle and hip pins rotate about the bodies' -z axis
(their joint frames are turned by pi about y), the knee pin about +z (x anterior, y up, z to the right). No
sign mapping is needed anywhere downstream.

Units: SI (kg, m, rad, rad/s, rad/s^2, N m); three-column arrays are hip / knee / ankle
(:data:`sts_jax.conventions.JOINT_TYPES`). The subject and actuator parameters come from a
:class:`sts_jax.reference.settings.MocoSettings`; the problem and its solution are in
:mod:`sts_jax.reference.generate`.
"""

from __future__ import annotations

import math

import numpy as np

from sts_jax.conventions import JOINT_TYPES
from sts_jax.plant import anthropometry as anth
from sts_jax.reference.settings import MocoSettings

COORDS = {"hip": "hip_flexion", "knee": "knee_angle", "ankle": "ankle_angle"}
"""OpenSim coordinate per joint (all flexion / dorsiflexion positive in this model)."""


def require_opensim():
    """Import and return the ``opensim`` module, or fail with how to get it."""
    try:
        import opensim
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the reference generator needs OpenSim: pip install 'sts_jax[opensim]' (opensim==4.6)"
        ) from exc
    return opensim


def coordinate_path(joint: str) -> str:
    """Moco state path of a joint's angle."""
    return f"/jointset/{joint}/{COORDS[joint]}"


def build_model(settings: MocoSettings, actuators: bool = True):
    """The planar torque-driven sit-to-stand model (``opensim.Model``, system initialised).

    Args:
        settings: Subject and actuator parameters.
        actuators: Add the actuators (off for inverse dynamics).
    """
    osim = require_opensim()
    chain = anth.lumped_chain(settings.body_mass, settings.height, sides=settings.sides)
    model = osim.Model()
    model.setName("sts_planar_torque")
    model.setGravity(osim.Vec3(0.0, -anth.G, 0.0))
    bodies = {}
    for name in ("foot", "shank", "thigh", "pelvis"):
        lb = chain[name]
        # Project frames are (x anterior, z up); OpenSim's are (x anterior, y up, z right). Only Izz enters
        # the planar dynamics; the other two moments are set equal so the inertia is physically valid.
        body = osim.Body(
            name, lb.mass, osim.Vec3(lb.com[0], lb.com[1], 0.0), osim.Inertia(lb.inertia, lb.inertia, lb.inertia)
        )
        model.addBody(body)
        bodies[name] = body
    zero = osim.Vec3(0.0, 0.0, 0.0)
    about_minus_z = osim.Vec3(0.0, math.pi, 0.0)  # joint frame turned so the pin axis is the bodies' -z
    ankle_in_ground = osim.Vec3(0.0, anth.ANKLE_HEIGHT, 0.0)
    knee_in_shank = osim.Vec3(0.0, anth.segment_length("shank", settings.height), 0.0)
    hip_in_thigh = osim.Vec3(0.0, anth.segment_length("thigh", settings.height), 0.0)
    model.addJoint(osim.WeldJoint("foot_weld", model.getGround(), ankle_in_ground, zero, bodies["foot"], zero, zero))
    joints = {
        "ankle": osim.PinJoint("ankle", bodies["foot"], zero, about_minus_z, bodies["shank"], zero, about_minus_z),
        "knee": osim.PinJoint("knee", bodies["shank"], knee_in_shank, zero, bodies["thigh"], zero, zero),
        "hip": osim.PinJoint(
            "hip", bodies["thigh"], hip_in_thigh, about_minus_z, bodies["pelvis"], zero, about_minus_z
        ),
    }
    for joint in ("ankle", "knee", "hip"):  # down the chain from the ground
        coord = joints[joint].updCoordinate()
        coord.setName(COORDS[joint])
        lo, hi = settings.path_bounds_deg[joint]
        coord.setRangeMin(math.radians(lo))
        coord.setRangeMax(math.radians(hi))
        model.addJoint(joints[joint])
    if actuators:
        for joint in JOINT_TYPES:
            if settings.activation_time_constant_s is None:
                act = osim.CoordinateActuator(COORDS[joint])
            else:
                act = osim.ActivationCoordinateActuator(COORDS[joint])
                act.set_activation_time_constant(settings.activation_time_constant_s)
            act.setName(f"tau_{joint}")
            act.setOptimalForce(settings.torque_limits_nm[joint])
            act.setMinControl(-1.0)
            act.setMaxControl(1.0)
            model.addForce(act)
    model.finalizeConnections()
    model.initSystem()
    return model


def inverse_dynamics(settings: MocoSettings, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Joint torques (two-sided chain, N m, flexion positive) that produce a given motion.

    Args:
        settings: The Moco problem (its model's segments).
        q: Hip/knee/ankle angles, shape ``(N, 3)``, rad.
        qd: Their velocities, shape ``(N, 3)``, rad/s.
        qdd: Their accelerations, shape ``(N, 3)``, rad/s^2.

    Returns:
        Torques, shape ``(N, 3)``.
    """
    osim = require_opensim()
    model = build_model(settings, actuators=False)
    state = model.initSystem()
    coords = [model.getCoordinateSet().get(COORDS[j]) for j in JOINT_TYPES]
    # The solver works in mobility order; find each coordinate's slot by tagging its value.
    for i, coord in enumerate(coords):
        coord.setValue(state, 0.1 * (i + 1), False)
    state_q = state.getQ()

    def nearest_slot(v: float) -> int:
        return min(range(state_q.size()), key=lambda m: abs(state_q.get(m) - v))

    slot = [nearest_slot(0.1 * (i + 1)) for i in range(len(coords))]
    solver = osim.InverseDynamicsSolver(model)
    out = np.empty_like(q)
    udot = osim.Vector(len(coords), 0.0)
    for k in range(q.shape[0]):
        for i, coord in enumerate(coords):
            coord.setValue(state, float(q[k, i]), False)
            coord.setSpeedValue(state, float(qd[k, i]))
            udot.set(slot[i], float(qdd[k, i]))
        model.realizeVelocity(state)
        tau = solver.solve(state, udot)
        for i in range(len(coords)):
            out[k, i] = tau.get(slot[i])
    return out


def static_torques(settings: MocoSettings, q: np.ndarray) -> np.ndarray:
    """Torques (two-sided chain, N m) holding poses ``q`` (rad, shape ``(N, 3)``) at rest."""
    q = np.atleast_2d(q)
    return inverse_dynamics(settings, q, np.zeros_like(q), np.zeros_like(q))


def mass_kinematics(settings: MocoSettings, q: np.ndarray) -> dict[str, np.ndarray]:
    """Every body's centre of mass and angle, the whole-body CoM and the hip joint centre, pose by pose.

    Args:
        settings: The Moco problem (its model's segments).
        q: Hip/knee/ankle angles, shape ``(N, 3)``, rad.

    Returns:
        ``"body_com"`` ``(N, B, 2)`` m and ``"body_angle"`` ``(N, B)`` rad (ground frame: x anterior of the ankle
        axis, y up from the floor), ``"mass"`` ``(B,)`` kg, ``"inertia"`` ``(B,)`` kg m^2 about each CoM,
        ``"com"`` ``(N, 2)`` m and ``"hip"`` ``(N, 2)`` m (the pelvis frame's origin, the hip joint centre).
    """
    model = build_model(settings, actuators=False)
    state = model.initSystem()
    coords = [model.getCoordinateSet().get(COORDS[j]) for j in JOINT_TYPES]
    bodies = [model.getBodySet().get(i) for i in range(model.getBodySet().getSize())]
    q = np.atleast_2d(q)
    n, b = q.shape[0], len(bodies)
    body_com, body_angle, com, hip = np.empty((n, b, 2)), np.empty((n, b)), np.empty((n, 2)), np.empty((n, 2))
    for k in range(n):
        for i, coord in enumerate(coords):
            coord.setValue(state, float(q[k, i]), False)
        model.realizePosition(state)
        for i, body in enumerate(bodies):
            r = body.findStationLocationInGround(state, body.getMassCenter())
            body_com[k, i] = r.get(0), r.get(1)
            rot = body.getTransformInGround(state).R()
            body_angle[k, i] = math.atan2(rot.get(1, 0), rot.get(0, 0))
        c = model.calcMassCenterPosition(state)
        com[k] = c.get(0), c.get(1)
        h = model.getBodySet().get("pelvis").getPositionInGround(state)
        hip[k] = h.get(0), h.get(1)
    mass = np.array([body.getMass() for body in bodies])
    inertia = np.array([body.getInertia().getMoments().get(2) for body in bodies])
    return {"body_com": body_com, "body_angle": body_angle, "mass": mass, "inertia": inertia, "com": com, "hip": hip}


def ground_reaction(settings: MocoSettings, t: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
    """The force the floor must apply to the feet for a motion, and where (its centre of pressure).

    The whole body's momentum balance (Newton-Euler about the ankle axis' foot point on the floor, the
    origin's x): the floor's force ``F = sum m_i a_i - m g`` and, with its moment about the floor point
    ``(x, 0)`` zero at the centre of pressure, ``x_cop = (dH_O/dt + g m x_com) / F_y`` where ``H_O`` is the
    angular momentum about the origin. Velocities and accelerations by central differences of the poses
    (``numpy.gradient``); independent of the solve, so it checks the motion as a free-footed wearer meets it.

    Args:
        settings: The Moco problem (its model's segments).
        t: Times, s, shape ``(N,)``.
        q: Hip/knee/ankle angles, rad, shape ``(N, 3)``.

    Returns:
        ``"force"`` ``(N, 2)`` N (x anterior, y up: the floor on the feet), ``"cop_x"`` ``(N,)`` m anterior of
        the ankle axis, ``"com_x"`` ``(N,)`` m, ``"hip_y"`` ``(N,)`` m.
    """
    kin = mass_kinematics(settings, q)
    m, inertia = kin["mass"], kin["inertia"]
    r, theta = kin["body_com"], kin["body_angle"]
    v = np.gradient(r, t, axis=0)
    a = np.gradient(v, t, axis=0)
    omega = np.gradient(np.unwrap(theta, axis=0), t, axis=0)
    h_o = np.sum(m * (r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0]) + inertia * omega, axis=1)
    force = np.sum(m[None, :, None] * a, axis=1) + np.array([0.0, anth.G]) * m.sum()
    cop_x = (np.gradient(h_o, t) + anth.G * m.sum() * kin["com"][:, 0]) / force[:, 1]
    return {"force": force, "cop_x": cop_x, "com_x": kin["com"][:, 0], "hip_y": kin["hip"][:, 1]}
