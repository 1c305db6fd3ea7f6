"""Write ``mjcf/exo.xml``, ``mjcf/human_exo.xml`` and ``mjcf/human_exo_contact.xml`` from the numbers in
:mod:`sts_jax.plant.anthropometry`.

The MJCF files are committed and are what the package loads; this module is how they were made, so every
mass, CoM and inertia in them is traceable to the link table or to de Leva (1996). A test checks that the
committed files equal this module's output. Regenerate with::

    python -m sts_jax.plant.mjcf_build            # writes mjcf/exo.xml, human_exo.xml, human_exo_contact.xml

and write a wearer of your own (mass, stature, per-segment factors or an anthropometrics CSV: the ``[wearer]``
keys, with their checks) into another folder with ``--out DIR --body-mass-kg ... --anthropometrics ...``
(``--help`` lists the options; :func:`with_segment_factors` is how the factors enter the file).

Frames: world x anterior, y left, z up. Hinge axes lie along y. Every joint's axis is signed so that
``qpos`` is the flexion-positive anatomical angle (hip and knee flexion, ankle dorsiflexion) in radians,
zero at the standing pose.

What is only for the eye changes no simulated number (a test compares masses, inertias and a native
rollout): every body has an explicit ``<inertial>`` (``inertiafromgeom="false"``) and contacts are off (in the
contact plant only the explicit ``<contact><pair>`` spheres, seat and floor touch), so
geoms, their colours, the floor's checker, the sky, the headlight, the ``side`` camera and the ``seated``
keyframe carry no mass and no force. The exoskeleton is orange on the right and blue on the left, the wearer
translucent skin.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from sts_jax.fileio import write_text
from sts_jax.plant import anthropometry as anth

MJCF_DIR = Path(__file__).resolve().parents[2] / "mjcf"

LATERAL_SIGN = {"r": -1.0, "l": 1.0}  # sign of each side's lateral (world y) offset
EXO_HIP_HALF_WIDTH = 0.19  # m: the 380 mm backboard spans the two hip joints
HUMAN_HIP_HALF_WIDTH = 0.09  # m: hip joint centres; lateral positions do not enter sagittal dynamics

# Rotation from a link's CAD frame to its carrier frame at the standing pose: CAD x = world +y (left),
# CAD y = world -z (down the limb), CAD z = world -x (posterior). Quaternion (w, x, y, z) of that matrix.
CAD_QUAT = "0.5 -0.5 -0.5 0.5"
IDENTITY = "1 0 0 0"

EXO_RGBA = {"r": "1 0.45 0.05 1", "l": "0.1 0.4 1 1", "": "0.75 0.78 0.82 1"}
"""Exoskeleton colour per side (right orange, left blue; the exo model's shared backboard grey)."""
WEARER_RGBA = "0.85 0.65 0.5 0.4"
"""The wearer's translucent skin, so the exoskeleton links inside it show."""

SIDE_CAMERA_PITCH_DEG = 8.0  # looks down this much, so the floor shows as a strip and not edge-on
SIDE_CAMERA_LOOKAT = (-0.08, 0.0, 0.86)  # m: centre of the seated-to-standing envelope (x -0.55..0.38, z 0..1.72)
SIDE_CAMERA_DISTANCE = 2.6  # m from the look-at point; fovy 45 deg frames about 2 m of height
"""The ``side`` camera: fixed, on the wearer's right (world -y), looking along +y, anterior to the image's right."""

# A plane's third size is only the spacing of its rendering grid (collisions treat a plane as infinite, and
# contacts are off): 0.01 m made MuJoCo draw 40 000 quads per frame, a third of a CPU-rendered frame's cost.
FLOOR = '<geom name="floor" type="plane" size="1 1 0.25" material="floor" rgba="1 1 1 1" group="0"/>\n'

_VISUAL_NOTE = (
    "For the eye only (no mass, no force: every body has an explicit inertial, contacts are off): exoskeleton\n"
    "right orange, left blue; the floor's checker; camera `side` (fixed, sagittal, from the right); keyframe\n"
    f"`seated` (hip {anth.SEATED_POSE_DEG['hip']:g}, knee {anth.SEATED_POSE_DEG['knee']:g}, ankle "
    f"{anth.SEATED_POSE_DEG['ankle']:g} deg, the reference's start)."
)


def _f(*values: float) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _exo_body(
    link: anth.ExoLink,
    name: str,
    pos: tuple[float, float, float],
    mass: float,
    inner: str = "",
    joint: str = "",
    quat: str = CAD_QUAT,
    rgba: str = EXO_RGBA[""],
) -> str:
    """An exo link as a body in its CAD frame, box-approximated inertia at the listed CoM.

    ``quat`` rotates the parent frame into the link's CAD frame: ``CAD_QUAT`` under a world-aligned body,
    identity under another exo link (whose frame already is a CAD frame); ``rgba`` its colour (visual only).
    """
    dims = anth.exo_box_dimensions(link)
    inertia = anth.box_inertia(mass, dims)
    half = [d / 2 for d in dims]
    return (
        f'<body name="{name}" pos="{_f(*pos)}" quat="{quat}">\n'
        f"  <!-- {link.label}: {mass:g} kg, CoM {link.com} m (CAD frame), solid box {_f(*dims)} m -->\n"
        f"{joint}"
        f'  <inertial pos="{_f(*link.com)}" mass="{mass:.9g}" diaginertia="{_f(*inertia)}"/>\n'
        f'  <geom type="box" pos="{_f(*link.com)}" size="{_f(*half)}" rgba="{rgba}"/>\n'
        f"{inner}</body>\n"
    )


def _indent(text: str, n: int = 2) -> str:
    return "".join(" " * n + line if line.strip() else line for line in text.splitlines(keepends=True))


_OPTION_NO_CONTACT = (
    '  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler">\n    <flag contact="disable"/>\n  </option>\n'
)


_COMPILER = '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>\n'


def _header(model: str, doc: str, option: str = _OPTION_NO_CONTACT, compiler: str = _COMPILER) -> str:
    return (
        f'<mujoco model="{model}">\n'
        f"<!-- GENERATED by `python -m sts_jax.plant.mjcf_build`; edit sts_jax/plant/anthropometry.py, not this file.\n"
        f"{doc}\n-->\n" + compiler + option + "  <default>\n"
        '    <joint type="hinge" damping="0" armature="0" limited="false"/>\n'
        '    <geom contype="0" conaffinity="0" group="1"/>\n'
        "  </default>\n"
        "  <visual>\n"
        '    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>\n'
        "  </visual>\n"
        "  <asset>\n"
        '    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.97 0.98 1" rgb2="0.72 0.78 0.86" '
        'width="32" height="192"/>\n'
        '    <texture name="floor" type="2d" builtin="checker" rgb1="0.92 0.92 0.92" rgb2="0.78 0.78 0.8" '
        'width="64" height="64"/>\n'
        '    <material name="floor" texture="floor" texrepeat="8 8"/>\n'
        "  </asset>\n"
    )


def _side_camera() -> str:
    """The fixed sagittal camera ``side`` (see :data:`SIDE_CAMERA_LOOKAT`), a worldbody element."""
    pitch = math.radians(SIDE_CAMERA_PITCH_DEG)
    x, y, z = SIDE_CAMERA_LOOKAT
    pos = (x, y - SIDE_CAMERA_DISTANCE * math.cos(pitch), z + SIDE_CAMERA_DISTANCE * math.sin(pitch))
    # Image x = world +x (anterior); image y = up, tilted by the pitch; the camera looks along -z_cam.
    return (
        f'<camera name="side" mode="fixed" pos="{_f(*pos)}" '
        f'xyaxes="1 0 0 0 {math.sin(pitch):.9g} {math.cos(pitch):.9g}" fovy="45"/>\n'
    )


def _keyframe(xml: str) -> str:
    """The ``seated`` keyframe: :data:`~sts_jax.plant.anthropometry.SEATED_POSE_DEG` in rad, in qpos order.

    qpos follows the hinges' order in the document (MuJoCo numbers joints depth first, as written), and every
    hinge's axis is signed so that qpos is the flexion-positive angle, so the key is the posture as it is.
    """
    joints = re.findall(r'<joint name="([a-z]+)_[rl]"', xml)
    qpos = [math.radians(anth.SEATED_POSE_DEG[j]) for j in joints]
    return f'  <keyframe>\n    <key name="seated" qpos="{_f(*qpos)}"/>\n  </keyframe>\n'


def _range(name: str) -> str:
    lo, hi = anth.JOINT_RANGES_DEG[name.split("_")[0]]
    return f'range="{math.radians(lo):.9g} {math.radians(hi):.9g}"'


def _joint(name: str, axis_sign: float, frame: str) -> str:
    axis = {"world": (0.0, axis_sign, 0.0), "cad": (axis_sign, 0.0, 0.0)}[frame]
    return f'  <joint name="{name}" axis="{_f(*axis)}" {_range(name)}/>\n'


def _actuators() -> str:
    lines = ["  <actuator>"]
    for side in LATERAL_SIGN:
        for j in ("hip", "knee", "ankle"):
            lim = anth.TORQUE_LIMITS_NM[j]
            lines.append(f'    <motor name="{j}_{side}" joint="{j}_{side}" gear="1" ctrlrange="{-lim:g} {lim:g}"/>')
    lines.append("  </actuator>")
    return "\n".join(lines) + "\n"


def exo_xml() -> str:
    """The exoskeleton alone, mounted on a test rig by its backboard (legs hanging free)."""
    links = {link.name: link for link in anth.EXO_LINKS}
    doc = (
        "Bilateral lower-limb exoskeleton alone, from the link table of Kumbhar et al. (2026), Table 1.\n"
        "Topology: L1 backboard fixed to the world (a test rig); per side L2 hip rotation bracket and L3 hip\n"
        "flexion connector rigid on it (the L2 hip-rotation DOF is locked: no joint, the study is sagittal),\n"
        "hip flexion joint -> L4 hip joint connector + L5 thigh link (395 mm) -> knee joint -> L6 knee joint\n"
        "connector + L7 shank link (330 mm) -> ankle joint -> L8 ankle joint connector + L9 foot (80 mm).\n"
        f"{anth.CAD_FRAME}\n"
        "Masses and CoMs are exactly the table's. Inertias: uniform solid aluminium boxes (rho = 2700 kg/m^3)\n"
        "whose volume times rho equals the listed mass, centred on the listed CoM (limb links: the listed\n"
        "length, square section; backboard: 380 mm across the back; connectors: cubes).\n"
        f"Total mass {anth.EXO_TOTAL_MASS:.3f} kg. qpos = hip/knee flexion, ankle dorsiflexion (rad).\n"
        "Torque motors, limits in N m: "
        + ", ".join(f"{k} {v:g}" for k, v in anth.TORQUE_LIMITS_NM.items())
        + ".\n"
        + _VISUAL_NOTE
    )
    hip_height = 0.395 + 0.330 + 0.080 + 0.10
    # Each chain, from the foot up to the bracket: (link, position in the parent's CAD frame, joint, sign).
    # Positions are along CAD y (down the limb), so a child at +length sits on the next joint.
    chain_spec = (
        ("exo_foot", (0, 0, 0), None, 0.0),
        ("exo_ankle_joint_connector", (0, 0.330, 0), "ankle", -1.0),
        ("exo_shank_link", (0, 0, 0), None, 0.0),
        ("exo_knee_joint_connector", (0, 0.395, 0), "knee", 1.0),
        ("exo_thigh_link", (0, 0, 0), None, 0.0),
        ("exo_hip_joint_connector", (0, 0, 0), "hip", -1.0),
        ("exo_hip_flexion_connector", (0, 0, 0), None, 0.0),
    )
    chains = ""
    for side, lat in LATERAL_SIGN.items():
        inner = ""
        for name, pos, joint, sign in chain_spec:
            jnt = _joint(f"{joint}_{side}", sign, "cad") if joint else ""
            inner = _exo_body(
                links[name], f"{name}_{side}", pos, links[name].mass, _indent(inner), jnt, IDENTITY, EXO_RGBA[side]
            )
        # CAD x is world +y, so each side's bracket is offset laterally along CAD x.
        chains += _exo_body(
            links["exo_hip_rotation_bracket"],
            f"exo_hip_rotation_bracket_{side}",
            (lat * EXO_HIP_HALF_WIDTH, 0, 0),
            links["exo_hip_rotation_bracket"].mass,
            _indent(inner),
            quat=IDENTITY,
            rgba=EXO_RGBA[side],
        )
    board = _exo_body(
        links["exo_backboard"], "exo_backboard", (0, 0, hip_height), links["exo_backboard"].mass, _indent(chains)
    )
    body = _header("exo", doc) + "  <worldbody>\n" + "    " + FLOOR + "    " + _side_camera() + _indent(board, 4)
    return body + "  </worldbody>\n" + _actuators() + _keyframe(body) + "</mujoco>\n"


def _human_part(part: anth.SagittalPart, side: str, body_mass: float, height: float) -> str:
    """A de Leva segment as a welded body, CoM and principal inertia from de Leva Table 4."""
    m = part.mass(body_mass)
    cx, cz = part.com(height)
    inertia = part.inertia(body_mass, height)
    seg = anth.DE_LEVA_MALE[part.segment]
    L = anth.segment_length(part.segment, height)
    px, pz = part.proximal
    ex, ez = px + L * part.direction[0], pz + L * part.direction[1]
    radius = 0.045 if part.segment in ("trunk", "head") else 0.03
    return (
        f'<body name="human_{part.segment}_{side}">\n'
        f"  <!-- de Leva (1996) Table 4 male {part.segment} ({seg.endpoints[0]}-{seg.endpoints[1]}): "
        f"mass {seg.mass_fraction:.4f} x {body_mass:g} kg x share {part.share:g} = {m:.6g} kg; "
        f"CoM {seg.com_fraction:.4f} L from {seg.endpoints[0]}, L = {L:.4f} m; "
        f"r_sag/r_trans/r_long = {seg.r_sagittal}/{seg.r_transverse}/{seg.r_longitudinal} L -->\n"
        f'  <inertial pos="{_f(cx, 0, cz)}" mass="{m:.9g}" diaginertia="{_f(*inertia)}"/>\n'
        f'  <geom type="capsule" fromto="{_f(px, 0, pz, ex, 0, ez)}" size="{radius}" rgba="{WEARER_RGBA}"/>\n'
        "</body>\n"
    )


def human_exo_xml(body_mass: float = anth.SUBJECT_MASS, height: float = anth.SUBJECT_HEIGHT) -> str:
    """The exoskeleton worn by a passive wearer (the default plant)."""
    links = {link.name: link for link in anth.EXO_LINKS}
    parts = anth.sagittal_parts(height)
    L_shank, L_thigh = anth.segment_length("shank", height), anth.segment_length("thigh", height)
    human = anth.lumped_chain(body_mass, height, sides=2)
    doc = (
        f"Default plant: the exoskeleton of exo.xml worn by a passive {body_mass:g} kg, {height:g} m male wearer.\n"
        "Wearer: de Leva P. (1996) J. Biomech. 29(9):1223-30, Table 4 (male): segment mass fractions, CoM\n"
        "positions and radii of gyration (about the transverse = flexion axis for sagittal motion); lengths\n"
        f"scaled by stature/1.741 m. {anth.ARMS_POSTURE}\n"
        f"Shoulder joint {anth.SHOULDER_BELOW_CERVICALE} x stature below cervicale (Winter 2009). Wearer mass "
        f"{sum(b.mass for b in human.values()):.3f} kg, exo {anth.EXO_TOTAL_MASS:.3f} kg, "
        f"plant {sum(b.mass for b in human.values()) + anth.EXO_TOTAL_MASS:.3f} kg.\n"
        "Bilateral topology: two independent sagittal chains (right, left), foot (welded to the floor: feet do\n"
        "not lift in a normal sit-to-stand) -> ankle -> shank -> knee -> thigh -> hip -> pelvis/trunk. Each chain\n"
        "carries its own leg and arm, HALF of the head and trunk and HALF of the L1 backboard. This is exact\n"
        "for symmetric (left = right) motion and approximate otherwise: the real pelvis couples the sides.\n"
        "Exo links are welded to the matching segment (L2-L3 and L1 to the pelvis, L4-L5 to the thigh, L6-L7\n"
        "to the shank, L8-L9 to the foot) with their joint axes on the anatomical joint axes; the link-table\n"
        f"lengths (thigh 395, shank 330 mm) differ from the wearer's ({1000 * L_thigh:.0f}, {1000 * L_shank:.0f} mm)"
        " and the\ndifference is taken up by the length adjustment; each link's CoM is placed from its own joint.\n"
        f"{anth.CAD_FRAME}\n"
        "The wearer produces no torque (worst-case patient); contacts are off. qpos = hip/knee flexion and\n"
        "ankle dorsiflexion (rad), zero standing. Torque motors per side, limits in N m: "
        + ", ".join(f"{k} {v:g}" for k, v in anth.TORQUE_LIMITS_NM.items())
        + ".\n"
        + _VISUAL_NOTE
    )
    by_carrier: dict[str, list[anth.SagittalPart]] = {}
    for p in parts:
        by_carrier.setdefault(p.carrier, []).append(p)

    def exo(name: str, side: str, pos: tuple[float, float, float], share: float = 1.0) -> str:
        link = links[name]
        return _exo_body(link, f"{name}_{side}", pos, link.mass * share, rgba=EXO_RGBA[side])

    chains = ""
    for side, lat in LATERAL_SIGN.items():

        def welded(carrier: str, s: str = side) -> str:
            return "".join(_human_part(p, s, body_mass, height) for p in by_carrier[carrier])

        pelvis = (
            f'<body name="pelvis_{side}" pos="0 0 {L_thigh:.9g}">\n'
            f'  <joint name="hip_{side}" axis="0 1 0" {_range("hip")}/>\n'
            + _indent(welded("pelvis"))
            + _indent(exo("exo_backboard", side, (0, 0, 0), share=0.5))
            + _indent(exo("exo_hip_rotation_bracket", side, (0, 0, 0)))
            + _indent(exo("exo_hip_flexion_connector", side, (0, 0, 0)))
            + "</body>\n"
        )
        thigh = (
            f'<body name="thigh_{side}" pos="0 0 {L_shank:.9g}">\n'
            f'  <joint name="knee_{side}" axis="0 -1 0" {_range("knee")}/>\n'
            + _indent(welded("thigh"))
            + _indent(exo("exo_hip_joint_connector", side, (0, 0, L_thigh)))
            + _indent(exo("exo_thigh_link", side, (0, 0, L_thigh)))
            + _indent(pelvis)
            + "</body>\n"
        )
        shank = (
            f'<body name="shank_{side}">\n'
            f'  <joint name="ankle_{side}" axis="0 1 0" {_range("ankle")}/>\n'
            + _indent(welded("shank"))
            + _indent(exo("exo_knee_joint_connector", side, (0, 0, L_shank)))
            + _indent(exo("exo_shank_link", side, (0, 0, L_shank)))
            + _indent(thigh)
            + "</body>\n"
        )
        chains += (
            f'<body name="foot_{side}" pos="0 {lat * HUMAN_HIP_HALF_WIDTH:.9g} {anth.ANKLE_HEIGHT:.9g}">\n'
            + _indent(welded("foot"))
            + _indent(exo("exo_ankle_joint_connector", side, (0, 0, 0)))
            + _indent(exo("exo_foot", side, (0, 0, 0)))
            + _indent(shank)
            + "</body>\n"
        )
    body = (
        _header("human_exo", doc)
        + "  <worldbody>\n"
        + "    "
        + FLOOR
        + '    <geom name="seat" type="box" pos="-0.35 0 0.25" size="0.2 0.25 0.25" rgba="0.5 0.4 0.3 0.4"'
        + ' group="0"/>\n'
        + "    "
        + _side_camera()
        + _indent(chains, 4)
    )
    return body + "  </worldbody>\n" + _actuators() + _keyframe(body) + "</mujoco>\n"


# ---- The contact plant: the same wearer and exoskeleton on a floating base, seat and floor contacts ---------

CONTACT_OPTION = (
    '  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler" cone="pyramidal" solver="Newton" '
    'iterations="4" tolerance="0" ls_iterations="4"/>\n'
)
"""The contact plant's solver, the one native MuJoCo and the package both run: Newton, exactly 4 iterations
(``tolerance="0"``: no early stop), 4 line-search steps, pyramidal cone, Euler at 1 ms. MJX would run more than
one iteration in a ``lax.while_loop``, which reverse mode cannot differentiate (and which ``vmap`` runs until the
slowest lane converges): the contact backend gives MJX one iteration and reruns it, warm-started and unrolled,
as many times as the file asks (:meth:`sts_jax.plant.contact.ContactSimulator.step`), which equals native
``mj_step`` of this file to ~1e-15 rad over a second of a dynamic rollout. The pyramidal cone: with the elliptic
cone the friction forces read back through ``mjx.get_data`` were shifted by one constraint row (a feasibility
prototype's finding)."""
CONTACT_COMPILER = '  <compiler angle="radian" autolimits="true" inertiafromgeom="false" fusestatic="true"/>\n'
"""The contact plant's compiler settings. ``fusestatic`` merges the welded (jointless) bodies into their moving
parents when MuJoCo loads the file, as the package does for every plant: MuJoCo's contact softness depends on
the contact body's ``body_invweight0``, and on the massless foot body of the unfused file the heel and toe
contacts are about 16x softer (the feet sink 20-30 mm). With it, the file opened in MuJoCo's viewer or stepped
by native ``mj_step`` is the plant the package simulates."""

HEEL_TOE_RADIUS = 0.02
"""Radius of the heel and toe contact spheres, m; their lowest points lie on the sole plane (the wearer's foot
capsule axis, ``ANKLE_HEIGHT`` below the ankle), at the capsule's ends (de Leva's HEEL and TTIP)."""
PELVIS_SEAT_X = (-0.06, 0.10)
"""Forward offsets of the two pelvis seat spheres from the hip joint centre at the seated pose, m: they span
the passive trunk's CoM (about 4 cm ahead of the hip there), so the pelvis rests on the seat without torque."""
PELVIS_SPHERE_RADIUS = 0.05
"""Radius of the pelvis (ischial) spheres, m."""
SEAT_BELOW_HIP = 0.08
"""Seat top below the hip joint centre at the seated pose, m (the ischial tuberosities sit about this far
below the hip joint centres)."""
THIGH_SEAT_DISTANCE = 0.15
"""Distance of each thigh's seat sphere from the hip along the thigh, m; its radius is the pelvis spheres'."""
SEAT_BEHIND_HIP, SEAT_AHEAD_OF_HIP = 0.25, 0.20
"""Seat extent behind and ahead of the seated hip joint centre, m (the box reaches the floor)."""
KNEE_SPHERE_RADIUS = 0.05
"""Radius of the knee spheres (on the shank at the knee axis) that meet the floor in a fall, m."""
TRUNK_SPHERE_RADIUS = 0.10
"""Radius of the shoulder and head spheres that meet the floor in a fall, m."""
PAIR = 'condim="3" friction="1 1 0.005 0.0001 0.0001"'
"""Every contact pair: condim 3 (normal + two tangential), Coulomb friction 1, MuJoCo's default solref and
solimp."""


class SeatedFrames(NamedTuple):
    """The contact plant's frames at the seated pose, feet flat with the ankles at x = 0 (m, rad; world x
    forward, z up; a frame's pitch is its rotation about +y, positive tilting its up axis forward).

    Attributes:
        hip: Hip joint centre ``(x, z)``.
        pelvis_pitch: The pelvis's (the floating base's) pitch, = hip - knee + ankle.
        thigh_pitch: The thigh's pitch, = ankle - knee.
    """

    hip: tuple[float, float]
    pelvis_pitch: float
    thigh_pitch: float


def seated_frames(height: float = anth.SUBJECT_HEIGHT) -> SeatedFrames:
    """The frames of :class:`SeatedFrames` at :data:`~sts_jax.plant.anthropometry.SEATED_POSE_DEG`."""
    a, k, h = (math.radians(anth.SEATED_POSE_DEG[j]) for j in ("ankle", "knee", "hip"))
    L_s, L_t = anth.segment_length("shank", height), anth.segment_length("thigh", height)
    knee = (L_s * math.sin(a), anth.ANKLE_HEIGHT + L_s * math.cos(a))
    hip = (knee[0] + L_t * math.sin(a - k), knee[1] + L_t * math.cos(a - k))
    return SeatedFrames(hip, h - k + a, a - k)


def _local(pitch: float, origin: tuple[float, float], point: tuple[float, float]) -> tuple[float, float]:
    """A world point ``(x, z)`` in the frame at ``origin`` pitched by ``pitch`` rad about +y."""
    X, Z = point[0] - origin[0], point[1] - origin[1]
    return (X * math.cos(pitch) - Z * math.sin(pitch), X * math.sin(pitch) + Z * math.cos(pitch))


def _sphere(name: str, pos: tuple[float, float, float], radius: float) -> str:
    return f'<geom name="{name}" type="sphere" pos="{_f(*pos)}" size="{radius:g}" rgba="0.2 0.7 0.3 0.5" group="2"/>\n'


def human_exo_contact_xml(body_mass: float = anth.SUBJECT_MASS, height: float = anth.SUBJECT_HEIGHT) -> str:
    """The default plant's wearer and exoskeleton on a sagittal floating base, standing on a floor and seated on
    a rigid seat (contacts on): the world a controller designed on ``human_exo`` meets when the feet can lift."""
    links = {link.name: link for link in anth.EXO_LINKS}
    parts = anth.sagittal_parts(height)
    L_shank, L_thigh = anth.segment_length("shank", height), anth.segment_length("thigh", height)
    L_foot, L_trunk = anth.segment_length("foot", height), anth.segment_length("trunk", height)
    L_head = anth.segment_length("head", height)
    seated = seated_frames(height)
    hip_x, hip_z = seated.hip
    seat_top = hip_z - SEAT_BELOW_HIP
    standing_hip_z = anth.ANKLE_HEIGHT + L_shank + L_thigh
    human = anth.lumped_chain(body_mass, height, sides=2)
    plant_mass = sum(b.mass for b in human.values()) + anth.EXO_TOTAL_MASS
    doc = (
        f"Contact plant: the wearer and exoskeleton of human_exo.xml ({body_mass:g} kg, {height:g} m wearer; the\n"
        f"same bodies, masses, CoMs and inertias, plant {plant_mass:.3f} kg) on a sagittal floating base with seat\n"
        "and floor contacts, so the feet can lift and the wearer can fall. Welded human_exo.xml stays the design\n"
        "model.\n"
        "Topology: ONE pelvis body (both sides' halves of head, trunk and L1 backboard, each side's arm and L2-L3)\n"
        "on a floating base (slide base_x forward, slide base_z up, hinge base_pitch about +y: the pelvis's pitch,\n"
        "positive leaning forward; 0 0 0 = standing with the ankles at x = 0), then per side pelvis -> hip ->\n"
        "thigh -> knee -> shank -> ankle -> foot. The hip and ankle axes point along -y and the knee's along +y\n"
        "(the reverse of human_exo.xml, where the chain runs foot -> pelvis), so qpos keeps its meaning: hip/knee\n"
        "flexion and ankle dorsiflexion (rad), zero standing. Same joint names, ranges and motors.\n"
        f"Contacts (explicit pairs, {PAIR}; spheres only): heel and toe spheres (r {HEEL_TOE_RADIUS:g} m)\n"
        "per foot on the floor plane; a rigid seat box (top "
        f"{seat_top:.4f} m, {SEAT_BELOW_HIP:g} m below the hip joint centre at the seated pose) under two pelvis\n"
        f"spheres (r {PELVIS_SPHERE_RADIUS:g} m, {PELVIS_SEAT_X[0]:g} and +{PELVIS_SEAT_X[1]:g} m ahead of the hip "
        "there: they span the trunk's CoM) and one sphere per thigh\n"
        f"({THIGH_SEAT_DISTANCE:g} m from the hip); the pelvis, knee (r {KNEE_SPHERE_RADIUS:g} m), shoulder and "
        f"head (r {TRUNK_SPHERE_RADIUS:g} m) spheres also meet the floor, so a fall\n"
        "does not pass through it. Solver: Newton, exactly 4 iterations (tolerance 0), 4 line-search steps,\n"
        "pyramidal cone, Euler, 1 ms: what the package runs (its MJX backend reruns one iteration 4 times, unrolled,\n"
        "so that reverse-mode gradients and vmap work: sts_jax.plant.mjcf_build.CONTACT_OPTION).\n"
        "Compiled with fusestatic: the welded bodies merge into their moving parents, as the package compiles every\n"
        "plant (on the unfused massless foot body the contacts would be about 16x softer).\n"
        "Keyframe `seated`: the seated pose with the feet flat on the floor and the pelvis on the seat.\n"
        "Geoms of group 2 (green) are the contact spheres; the rest is for the eye only."
    )
    by_carrier: dict[str, list[anth.SagittalPart]] = {}
    for p in parts:
        by_carrier.setdefault(p.carrier, []).append(p)

    def exo(name: str, side: str, pos: tuple[float, float, float], share: float = 1.0) -> str:
        link = links[name]
        return _exo_body(link, f"{name}_{side}", pos, link.mass * share, rgba=EXO_RGBA[side])

    def welded(carrier: str, s: str) -> str:
        return "".join(_human_part(p, s, body_mass, height) for p in by_carrier[carrier])

    def frame(pos: tuple[float, float, float], inner: str) -> str:
        return f'<frame pos="{_f(*pos)}">\n' + _indent(inner) + "</frame>\n"

    # Seat spheres: placed at their world points at the seated pose, written in their bodies' frames.
    pelvis_spheres = ""
    for name, dx in zip(("pelvis_back", "pelvis_front"), PELVIS_SEAT_X):
        lx, lz = _local(seated.pelvis_pitch, seated.hip, (hip_x + dx, seat_top + PELVIS_SPHERE_RADIUS))
        pelvis_spheres += _sphere(name, (lx, 0.0, lz), PELVIS_SPHERE_RADIUS)
    shoulder_z = L_trunk - anth.SHOULDER_BELOW_CERVICALE * height
    pelvis_spheres += _sphere("shoulders", (0.0, 0.0, shoulder_z), TRUNK_SPHERE_RADIUS)
    pelvis_spheres += _sphere("head", (0.0, 0.0, L_trunk + 0.5 * L_head), TRUNK_SPHERE_RADIUS)
    tp = seated.thigh_pitch
    on_axis = (hip_x - THIGH_SEAT_DISTANCE * math.sin(tp), hip_z - THIGH_SEAT_DISTANCE * math.cos(tp))
    thigh_pad = _local(tp, seated.hip, (on_axis[0], seat_top + PELVIS_SPHERE_RADIUS))

    sole = HEEL_TOE_RADIUS - anth.ANKLE_HEIGHT  # heel and toe sphere centres, below the ankle axis
    pelvis_parts, legs = "", ""
    for side, lat in LATERAL_SIGN.items():
        y = lat * HUMAN_HIP_HALF_WIDTH
        pelvis_parts += frame(
            (0.0, y, 0.0),
            welded("pelvis", side)
            + exo("exo_backboard", side, (0, 0, 0), share=0.5)
            + exo("exo_hip_rotation_bracket", side, (0, 0, 0))
            + exo("exo_hip_flexion_connector", side, (0, 0, 0)),
        )
        foot = (
            f'<body name="foot_{side}" pos="0 0 {-L_shank:.9g}">\n'
            f'  <joint name="ankle_{side}" axis="0 -1 0" {_range("ankle")}/>\n'
            + _indent(welded("foot", side))
            + _indent(exo("exo_ankle_joint_connector", side, (0, 0, 0)))
            + _indent(exo("exo_foot", side, (0, 0, 0)))
            + _indent(_sphere(f"heel_{side}", (-anth.HEEL_BEHIND_ANKLE, 0.0, sole), HEEL_TOE_RADIUS))
            + _indent(_sphere(f"toe_{side}", (L_foot - anth.HEEL_BEHIND_ANKLE, 0.0, sole), HEEL_TOE_RADIUS))
            + "</body>\n"
        )
        shank = (
            f'<body name="shank_{side}" pos="0 0 {-L_thigh:.9g}">\n'
            f'  <joint name="knee_{side}" axis="0 1 0" {_range("knee")}/>\n'
            + _indent(
                frame(
                    (0.0, 0.0, -L_shank),
                    welded("shank", side)
                    + exo("exo_knee_joint_connector", side, (0, 0, L_shank))
                    + exo("exo_shank_link", side, (0, 0, L_shank)),
                )
            )
            + _indent(_sphere(f"knee_cap_{side}", (0.0, 0.0, 0.0), KNEE_SPHERE_RADIUS))
            + _indent(foot)
            + "</body>\n"
        )
        legs += (
            f'<body name="thigh_{side}" pos="0 {y:.9g} 0">\n'
            f'  <joint name="hip_{side}" axis="0 -1 0" {_range("hip")}/>\n'
            + _indent(
                frame(
                    (0.0, 0.0, -L_thigh),
                    welded("thigh", side)
                    + exo("exo_hip_joint_connector", side, (0, 0, L_thigh))
                    + exo("exo_thigh_link", side, (0, 0, L_thigh)),
                )
            )
            + _indent(_sphere(f"thigh_pad_{side}", (thigh_pad[0], 0.0, thigh_pad[1]), PELVIS_SPHERE_RADIUS))
            + _indent(shank)
            + "</body>\n"
        )
    pelvis = (
        f'<body name="pelvis" pos="0 0 {standing_hip_z:.9g}">\n'
        '  <joint name="base_x" type="slide" axis="1 0 0"/>\n'
        '  <joint name="base_z" type="slide" axis="0 0 1"/>\n'
        '  <joint name="base_pitch" axis="0 1 0"/>\n'
        + _indent(pelvis_parts)
        + _indent(pelvis_spheres)
        + _indent(legs)
        + "</body>\n"
    )
    seat_x = hip_x + 0.5 * (SEAT_AHEAD_OF_HIP - SEAT_BEHIND_HIP)
    seat = (
        f'<geom name="seat" type="box" pos="{_f(seat_x, 0.0, 0.5 * seat_top)}" '
        f'size="{_f(0.5 * (SEAT_AHEAD_OF_HIP + SEAT_BEHIND_HIP), 0.25, 0.5 * seat_top)}" rgba="0.5 0.4 0.3 0.4" '
        'group="0"/>\n'
    )
    body = (
        _header("human_exo_contact", doc, CONTACT_OPTION, CONTACT_COMPILER)
        + "  <worldbody>\n"
        + "    "
        + FLOOR
        + "    "
        + seat
        + "    "
        + _side_camera()
        + _indent(pelvis, 4)
        + "  </worldbody>\n"
    )
    floor_geoms = [f"{g}_{s}" for s in LATERAL_SIGN for g in ("heel", "toe", "knee_cap")]
    floor_geoms += ["pelvis_back", "pelvis_front", "shoulders", "head"]
    seat_geoms = ["pelvis_back", "pelvis_front"] + [f"thigh_pad_{s}" for s in LATERAL_SIGN]
    pairs = [f'    <pair geom1="floor" geom2="{g}" {PAIR}/>' for g in floor_geoms]
    pairs += [f'    <pair geom1="seat" geom2="{g}" {PAIR}/>' for g in seat_geoms]
    contact = "  <contact>\n" + "\n".join(pairs) + "\n  </contact>\n"
    base = (hip_x, hip_z - standing_hip_z, seated.pelvis_pitch)
    joints = re.findall(r'<joint name="([a-z]+)_[rl]"', body)
    qpos = list(base) + [math.radians(anth.SEATED_POSE_DEG[j]) for j in joints]
    key = f'  <keyframe>\n    <key name="seated" qpos="{_f(*qpos)}"/>\n  </keyframe>\n'
    return body + contact + _actuators() + key + "</mujoco>\n"


MODELS: dict[str, Callable[..., str]] = {
    "exo": exo_xml,
    "human_exo": human_exo_xml,
    "human_exo_contact": human_exo_contact_xml,
}

WEARER_MODELS = ("human_exo", "human_exo_contact")
"""The models that carry a wearer (their builders take ``body_mass`` and ``height``)."""


def with_segment_factors(
    xml: str, factors: anth.SegmentFactors, side_mass_scale: tuple[float, float] = (1.0, 1.0)
) -> str:
    """A welded plant's MJCF (``human_exo_xml``'s) with a wearer's per-segment factors written into its bodies,
    by the rules :func:`sts_jax.plant.model.body_properties` applies to ``PlantParams``' factors.

    Each moving body follows the length factor of its heaviest wearer part's segment (pelvis: trunk; thigh;
    shank): its welded parts' places, its wearer parts' CoMs (times their own segment's CoM factor) and inertias
    (x length^2), and the joint at its far end (the next moving body's origin). Wearer masses take the mass
    factors, renormalised so the wearer's total is unchanged, and the side factors; inertias follow the mass.
    The exoskeleton links keep their masses, CoMs and inertias; the welded foot keeps its geometry. Capsules
    (for the eye) stretch with their segment. All factors 1 returns ``xml`` unchanged.
    """
    import mujoco
    import numpy as np

    if factors == anth.SegmentFactors() and tuple(side_mass_scale) == (1.0, 1.0):
        return xml
    spec = mujoco.MjSpec.from_string(xml)
    segments = tuple(anth.DE_LEVA_MALE)
    world = spec.worldbody

    def carrier(b):  # the nearest body with a joint at or above b (the world for the welded feet)
        while b.name != world.name and not b.joints:
            b = b.parent
        return b

    wearer = [b for b in spec.bodies if b.name.startswith("human_")]
    if not wearer:
        raise ValueError("the model has no wearer bodies (human_<segment>_<side>) to scale")
    seg_of = {b.name: segments.index(b.name[len("human_") :].rpartition("_")[0]) for b in wearer}
    side_of = {b.name: ("r", "l").index(b.name.rpartition("_")[2]) for b in wearer}
    seg_mass = np.zeros(len(segments))
    for b in wearer:
        seg_mass[seg_of[b.name]] += b.mass
    raw = np.asarray(factors.mass, dtype=float)
    mass_scale = raw if np.all(raw == 1.0) else raw * seg_mass.sum() / (raw @ seg_mass)
    heaviest: dict[str, tuple[float, int]] = {}
    for b in wearer:
        c = carrier(b)
        if c.name != world.name and b.mass > heaviest.get(c.name, (-1.0, 0))[0]:
            heaviest[c.name] = (b.mass, seg_of[b.name])

    def length(body) -> float:
        return factors.length[heaviest[body.name][1]] if body.name in heaviest else 1.0

    # New values by body, from the unedited spec; written into the generator's own text (9 significant digits,
    # its comments kept), not through MjSpec.to_xml (6 digits).
    places: dict[str, np.ndarray] = {}  # body origin in its parent
    inertials: dict[str, tuple[np.ndarray, float, np.ndarray, list[np.ndarray]]] = {}  # ipos, mass, inertia, fromtos
    for b in spec.bodies:
        if b.name == world.name:
            continue
        if b.joints:
            places[b.name] = b.pos * (length(b.parent) if b.parent.joints else 1.0)
            continue
        c = carrier(b)
        L = 1.0 if c.name == world.name else length(c)
        places[b.name] = b.pos * L
        if b.name in seg_of:
            k = mass_scale[seg_of[b.name]] * side_mass_scale[side_of[b.name]]
            ipos = b.ipos * L * factors.com[seg_of[b.name]]
            inertials[b.name] = (ipos, b.mass * k, b.inertia * k * L**2, [g.fromto * L for g in b.geoms])
    out, at = [], 0
    for name, place in places.items():  # spec.bodies is in the document's order
        m = re.compile(rf'<body name="{name}"( pos="[^"]*")?').search(xml, at)
        if m is None:
            raise ValueError(f"body {name!r} not found in the model's text")
        own_end = min(i for i in (xml.find("<body", m.end()), xml.find("</body>", m.end())) if i >= 0)
        own = xml[m.end() : own_end]  # the body's own elements, up to its first child or its end
        if name in inertials:
            ipos, mass, inertia, fromtos = inertials[name]
            own = re.sub(
                r'<inertial pos="[^"]*" mass="[^"]*" diaginertia="[^"]*"/>',
                f'<inertial pos="{_f(*ipos)}" mass="{mass:.9g}" diaginertia="{_f(*inertia)}"/>',
                own,
                count=1,
            )
            for fromto in fromtos:
                own = re.sub(r'fromto="[^"]*"', f'fromto="{_f(*fromto)}"', own, count=1)
        out += [xml[at : m.start()], f'<body name="{name}"' + (f' pos="{_f(*place)}"' if m.group(1) else ""), own]
        at = own_end
    out.append(xml[at:])
    note = (
        "<!-- Written by `python -m sts_jax.plant.mjcf_build` with the wearer's segment factors (head, trunk, "
        "upper_arm, forearm, hand, thigh, shank, foot):\n"
        f"  mass {list(factors.mass)} (renormalised to the body mass), length {list(factors.length)}, "
        f"CoM {list(factors.com)}, side mass (right, left) {list(side_mass_scale)}.\n"
        "  The nominal model's own notes follow; the masses, CoMs and inertias below are the factored ones. -->\n"
    )
    text = "".join(out)
    first, _, rest = text.partition("\n")
    return first + "\n" + note + rest


def main(argv: list[str] | None = None) -> None:
    """Write the models: the shipped ones (no options), or those of a wearer of your own into ``--out``."""
    from sts_jax.config import loader as config  # the wearer's keys, with their checks and one-line messages

    parser = argparse.ArgumentParser(
        prog="python -m sts_jax.plant.mjcf_build",
        description="Write the package's MJCF models (exo.xml, human_exo.xml, human_exo_contact.xml) from the "
        "numbers in sts_jax.plant.anthropometry; with no option, the shipped files in the repo's mjcf/. With wearer "
        "options, write a wearer of your own instead: its mass, stature and per-segment factors "
        "(as the [wearer] keys of a config, with the same checks and messages) built into human_exo.xml (and, for "
        "mass and stature alone, human_exo_contact.xml); exo.xml, the exoskeleton alone, is the link table's "
        "(there is no link-table option: the table is sts_jax.plant.anthropometry.EXO_LINKS).",
        epilog="Example: python -m sts_jax.plant.mjcf_build --out my_models --body-mass-kg 82 --height-m 1.81 "
        "--anthropometrics wearer_07.csv. A model built with length factors reads its own stature as 1.75 m x "
        "its ankle-to-hip length over the shipped human_exo's (Plant.nominal_height): run it with that height_m "
        "and the segment factors left at 1 in the config, or run the shipped model with the factors as [wearer] "
        "keys instead (the same plant).",
    )
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: the repo's mjcf/)")
    parser.add_argument(
        "--config", type=Path, help="take the wearer from this config's [wearer] (the options below override it)"
    )
    parser.add_argument("--body-mass-kg", type=float, help="wearer body mass, kg (default 75)")
    parser.add_argument("--height-m", type=float, help="wearer stature, m (default 1.75)")
    per_segment = "8 factors, one per de Leva segment: head trunk upper_arm forearm hand thigh shank foot"
    parser.add_argument(
        "--segment-mass-scale", type=float, nargs="+", metavar="F", help=f"{per_segment} (renormalised)"
    )
    parser.add_argument("--segment-length-scale", type=float, nargs="+", metavar="F", help=per_segment)
    parser.add_argument("--segment-com-scale", type=float, nargs="+", metavar="F", help=per_segment)
    parser.add_argument("--side-mass-scale", type=float, nargs=2, metavar=("RIGHT", "LEFT"), help="side factors")
    parser.add_argument(
        "--anthropometrics",
        type=Path,
        help="CSV of per-segment factors: columns segment, mass_scale, length_scale, com_scale (docs: own data)",
    )
    parser.add_argument(
        "--allow-implausible", action="store_true", help="accept a mass or stature outside the plausible range"
    )
    parser.add_argument(
        "--models",
        nargs="+",
        choices=tuple(MODELS),
        help="which models to write (default: all three; with segment or side factors, exo and human_exo: the "
        "contact plant takes body mass and stature only)",
    )
    args = parser.parse_args(argv)
    keys: dict[str, object] = {}
    try:
        if args.config is not None:
            keys = {k: list(v) if isinstance(v, tuple) else v for k, v in vars(config.load(args.config).wearer).items()}
        for key in ("body_mass_kg", "height_m", "segment_mass_scale", "segment_length_scale", "segment_com_scale"):
            if getattr(args, key) is not None:
                keys[key] = getattr(args, key)
        if args.side_mass_scale is not None:
            keys["side_mass_scale"] = args.side_mass_scale
        if args.anthropometrics is not None:
            keys["anthropometrics"] = str(args.anthropometrics)
        if args.allow_implausible:
            keys["allow_implausible"] = True
        wearer = config.from_dict({"wearer": keys}).wearer
        factors = (
            anth.read_anthropometrics(wearer.anthropometrics)
            if wearer.anthropometrics
            else anth.SegmentFactors(wearer.segment_mass_scale, wearer.segment_length_scale, wearer.segment_com_scale)
        )
    except ValueError as e:  # ConfigError and AnthropometricsError: one line naming the key or the file
        parser.error(str(e))
    nominal = config.Config().wearer
    shaped = factors != anth.SegmentFactors() or tuple(wearer.side_mass_scale) != (1.0, 1.0)
    own = shaped or (wearer.body_mass_kg, wearer.height_m) != (nominal.body_mass_kg, nominal.height_m)
    if own and args.out is None:
        parser.error("a wearer of your own needs --out (the repo's mjcf/ holds the shipped models)")
    models = args.models or (("exo", "human_exo") if shaped else tuple(MODELS))
    if shaped and "human_exo_contact" in models:
        parser.error("human_exo_contact takes --body-mass-kg and --height-m only, not segment or side factors")
    side = (float(wearer.side_mass_scale[0]), float(wearer.side_mass_scale[1]))
    for name in models:
        build = MODELS[name]
        if name not in WEARER_MODELS or not own:
            xml = build()
        else:
            xml = build(wearer.body_mass_kg, wearer.height_m)
            if name == "human_exo":
                xml = with_segment_factors(xml, factors, side)
        write_text((args.out or MJCF_DIR) / f"{name}.xml", xml)


if __name__ == "__main__":
    main()
