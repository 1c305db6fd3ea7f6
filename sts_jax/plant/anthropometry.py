"""Body-segment data: the exoskeleton link table and de Leva (1996) human segment parameters.

This module is the single source of the numbers that the MJCF models (``mjcf/``), the reference
generator and the tests use. Everything is SI (kg, m, kg m^2).

Sources
-------
* Exoskeleton: the link table of Kumbhar et al. (2026), Table 1 (extracted from CAD, aluminium 6061-T6).
* Human: de Leva P. (1996) "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
  J. Biomech. 29(9):1223-1230, Table 4 (male column). Reference subject: stature 1.741 m, mass 73.0 kg.
  Lengths are scaled by stature / 1.741 and masses by the subject's body mass.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import NamedTuple

RHO_ALUMINIUM_6061 = 2700.0
"""Density of aluminium 6061-T6 in kg/m^3 (the paper's material)."""

G = 9.81
"""Gravitational acceleration in m/s^2 (MuJoCo's default)."""

TORQUE_LIMITS_NM: dict[str, float] = {"hip": 150.0, "knee": 200.0, "ankle": 150.0}
"""Per-side exoskeleton motor torque limits in N m (MJCF motors and the reference generator's actuators).
Chosen to cover the 75 kg wearer's gravity torques over the sit-to-stand (knee about 120 N m and ankle about
80 N m per side when seated) with margin, and in the range of powered knee/hip exoskeleton drives
(100-200 N m peak). They are defaults: ``PlantParams.torque_limit`` overrides them per rollout."""

JOINT_RANGES_DEG: dict[str, tuple[float, float]] = {
    "hip": (-30.0, 140.0),
    "knee": (-10.0, 160.0),
    "ankle": (-50.0, 45.0),
}
"""Range of motion in degrees (flexion/dorsiflexion positive): a generous band around adult ranges
(hip -20..125, knee 0..140, ankle -50..20 (weight-bearing dorsiflexion up to ~40)). Stored in the MJCF
as unenforced ranges (``limited="false"``); a rollout leaving them is flagged as failed (the wearer fell)."""


SEATED_POSE_DEG: dict[str, float] = {"hip": 88.0, "knee": 98.0, "ankle": 15.0}
"""The seated start of the sit-to-stand in degrees (flexion/dorsiflexion positive): the paper's initial
posture (hip ~88, knee ~98 deg flexion), the shipped reference's first sample (the Moco solve starts here,
``reference.settings``) and the MJCF models' ``seated`` keyframe."""


class ExoLink(NamedTuple):
    """One row of the paper's link table.

    Attributes:
        name: Body name used in the MJCF models.
        label: The paper's label and description.
        length: Link length in m, or ``None`` where the table gives none (joint connectors).
        mass: Mass in kg.
        com: Centre of mass ``(x, y, z)`` in m in the link's CAD frame (see ``CAD_FRAME``).
        bilateral: ``True`` for L2-L9, which exist once per side; ``False`` for the shared L1.
    """

    name: str
    label: str
    length: float | None
    mass: float
    com: tuple[float, float, float]
    bilateral: bool


CAD_FRAME = (
    "Each exo link's CAD frame has its origin on its proximal joint axis; at the standing pose x points "
    "to the wearer's left (the flexion axis), y points down along the limb from the proximal towards the "
    "distal joint (for the foot: from the ankle axis down to the sole plate) and z = x cross y points "
    "posterior. Lateral (x) offsets do not enter sagittal dynamics, so the left side uses the same frame "
    "(no mirroring)."
)

EXO_LINKS: tuple[ExoLink, ...] = (
    ExoLink("exo_backboard", "L1 backboard", 0.380, 0.358, (0.0, 0.010, 0.086), False),
    ExoLink("exo_hip_rotation_bracket", "L2 hip rotation bracket", None, 0.182, (0.0, 0.059, 0.0), True),
    ExoLink("exo_hip_flexion_connector", "L3 hip flexion connector", None, 0.054, (0.003, 0.011, 0.003), True),
    ExoLink("exo_hip_joint_connector", "L4 hip joint connector", None, 0.068, (0.003, 0.030, 0.007), True),
    ExoLink("exo_thigh_link", "L5 thigh link", 0.395, 0.459, (0.0, 0.148, 0.0), True),
    ExoLink("exo_knee_joint_connector", "L6 knee joint connector", None, 0.068, (0.003, 0.030, 0.007), True),
    ExoLink("exo_shank_link", "L7 shank link", 0.330, 0.347, (0.0, 0.113, 0.0), True),
    ExoLink("exo_ankle_joint_connector", "L8 ankle joint connector", None, 0.068, (0.003, 0.031, 0.007), True),
    ExoLink("exo_foot", "L9 foot", 0.080, 0.366, (0.046, 0.064, -0.05), True),
)

EXO_TOTAL_MASS = sum(link.mass * (2 if link.bilateral else 1) for link in EXO_LINKS)
"""Total exoskeleton mass in kg: L1 + 2 x (L2..L9) = 3.582 kg."""

# Which rigid segment each exo link moves with. Joint connectors sit just distal of their joint
# (L4 = L6 = L8 is the same part, CoM 30 mm along the distal segment); L2 and L3 ride on the pelvis.
EXO_LINK_SEGMENT = {
    "exo_backboard": "pelvis",
    "exo_hip_rotation_bracket": "pelvis",
    "exo_hip_flexion_connector": "pelvis",
    "exo_hip_joint_connector": "thigh",
    "exo_thigh_link": "thigh",
    "exo_knee_joint_connector": "shank",
    "exo_shank_link": "shank",
    "exo_ankle_joint_connector": "foot",
    "exo_foot": "foot",
}


def exo_box_dimensions(link: ExoLink) -> tuple[float, float, float]:
    """Solid-body approximation of an exo link, as box edge lengths ``(x, y, z)`` in m (CAD frame).

    A uniform solid rectangular prism of aluminium (rho = 2700 kg/m^3) centred on the listed CoM, whose
    volume times rho equals the listed mass. Links with a length are prisms of that length with a square
    cross-section (along y for the limb links, along x, i.e. across the back, for the 380 mm backboard);
    connectors without a length are cubes.
    """
    volume = link.mass / RHO_ALUMINIUM_6061
    if link.length is None:
        side = volume ** (1.0 / 3.0)
        return (side, side, side)
    side = math.sqrt(volume / link.length)
    if link.name == "exo_backboard":
        return (link.length, side, side)
    return (side, link.length, side)


def box_inertia(mass: float, dims: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal moments of inertia (kg m^2) of a uniform solid box about its centre."""
    a, b, c = dims
    return (mass * (b * b + c * c) / 12.0, mass * (a * a + c * c) / 12.0, mass * (a * a + b * b) / 12.0)


class Segment(NamedTuple):
    """One row of de Leva (1996) Table 4, male.

    Attributes:
        name: Segment name.
        endpoints: de Leva's proximal and distal landmarks.
        length: Segment length in m for the reference subject (stature 1.741 m).
        mass_fraction: Segment mass / body mass.
        com_fraction: CoM distance from the proximal landmark / length.
        r_sagittal: Radius of gyration about the sagittal (antero-posterior) axis / length.
        r_transverse: Radius of gyration about the transverse (medio-lateral, flexion) axis / length.
        r_longitudinal: Radius of gyration about the longitudinal axis / length.
    """

    name: str
    endpoints: tuple[str, str]
    length: float
    mass_fraction: float
    com_fraction: float
    r_sagittal: float
    r_transverse: float
    r_longitudinal: float


DE_LEVA_STATURE = 1.741
"""Stature in m of de Leva's male reference subject; segment lengths scale with stature / this."""

# de Leva (1996), Table 4, male values. Lengths in mm converted to m; percentages converted to fractions.
DE_LEVA_MALE: dict[str, Segment] = {
    s.name: s
    for s in (
        Segment("head", ("VERT", "CERV"), 0.2033, 0.0694, 0.5976, 0.362, 0.376, 0.312),
        Segment("trunk", ("CERV", "MIDH"), 0.5319, 0.4346, 0.4486, 0.372, 0.347, 0.191),
        Segment("upper_arm", ("SJC", "EJC"), 0.2817, 0.0271, 0.5772, 0.285, 0.269, 0.158),
        Segment("forearm", ("EJC", "WJC"), 0.2689, 0.0162, 0.4574, 0.276, 0.265, 0.121),
        Segment("hand", ("WJC", "MET3"), 0.0862, 0.0061, 0.7900, 0.628, 0.513, 0.401),
        Segment("thigh", ("HJC", "KJC"), 0.4222, 0.1416, 0.4095, 0.329, 0.329, 0.149),
        Segment("shank", ("KJC", "LMAL"), 0.4340, 0.0433, 0.4459, 0.255, 0.249, 0.103),
        Segment("foot", ("HEEL", "TTIP"), 0.2581, 0.0137, 0.4415, 0.257, 0.245, 0.124),
    )
}

SUBJECT_MASS = 75.0
"""Default wearer body mass in kg (the paper's 50th-percentile subject)."""

SUBJECT_HEIGHT = 1.75
"""Default wearer stature in m."""

ANKLE_HEIGHT = 0.080
"""Ankle joint axis above the floor in m: the exo foot strut (L9, 80 mm) from ankle axis to sole."""

ARMS_POSTURE = (
    "Arms folded across the chest (the usual sit-to-stand protocol): upper arm hanging from the shoulder "
    "along the trunk, forearm and hand horizontal and pointing forward, rigid with the trunk."
)


def segment_mass(name: str, body_mass: float = SUBJECT_MASS) -> float:
    """Mass in kg of one de Leva segment for a subject of ``body_mass`` kg."""
    return DE_LEVA_MALE[name].mass_fraction * body_mass


def segment_length(name: str, height: float = SUBJECT_HEIGHT) -> float:
    """Length in m of one de Leva segment scaled to a subject of stature ``height`` m."""
    return DE_LEVA_MALE[name].length * height / DE_LEVA_STATURE


def segment_inertia(name: str, body_mass: float = SUBJECT_MASS, height: float = SUBJECT_HEIGHT):
    """Principal moments (kg m^2) about the segment CoM: (sagittal, transverse, longitudinal) axes."""
    seg = DE_LEVA_MALE[name]
    m, L = segment_mass(name, body_mass), segment_length(name, height)
    return tuple(m * (r * L) ** 2 for r in (seg.r_sagittal, seg.r_transverse, seg.r_longitudinal))


SHOULDER_BELOW_CERVICALE = 0.052
"""Shoulder joint centre below cervicale, as a fraction of stature (0.870 H neck base vs 0.818 H shoulder in
Winter (2009), Biomechanics and Motor Control of Human Movement, Fig. 4.1). An assumption: de Leva gives
no trunk-to-shoulder offset."""

HEEL_BEHIND_ANKLE = 0.05
"""Heel behind the ankle axis in m. Only places the (welded, so dynamically inert) foot."""


class SagittalPart(NamedTuple):
    """A de Leva segment placed on one rigid body of the sagittal chain, at the standing pose.

    Attributes:
        segment: de Leva segment name.
        carrier: The chain body that carries it: ``"foot"`` (welded), ``"shank"``, ``"thigh"`` or
            ``"pelvis"`` (head, arms and trunk rigid on the pelvis).
        proximal: de Leva proximal landmark ``(x, z)`` in m in the carrier frame (origin on the carrier's
            lower joint: ankle for foot and shank, knee for thigh, hip for pelvis; x anterior, z up).
        direction: Unit vector ``(x, z)`` from the proximal to the distal landmark.
        share: Fraction of the segment carried by one side's chain: 0.5 for midline head and trunk,
            1 for a limb segment of that side.
    """

    segment: str
    carrier: str
    proximal: tuple[float, float]
    direction: tuple[float, float]
    share: float

    def com(self, height: float = SUBJECT_HEIGHT) -> tuple[float, float]:
        """CoM ``(x, z)`` in m in the carrier frame."""
        seg, L = DE_LEVA_MALE[self.segment], segment_length(self.segment, height)
        d = seg.com_fraction * L
        return (self.proximal[0] + d * self.direction[0], self.proximal[1] + d * self.direction[1])

    def mass(self, body_mass: float = SUBJECT_MASS) -> float:
        """Mass in kg carried by one side's chain."""
        return self.share * segment_mass(self.segment, body_mass)

    def inertia(self, body_mass: float = SUBJECT_MASS, height: float = SUBJECT_HEIGHT):
        """Principal moments (kg m^2) about the CoM in the carrier's (x, y, z) axes, y = flexion axis."""
        i_sag, i_trans, i_long = (self.share * i for i in segment_inertia(self.segment, body_mass, height))
        along_z = abs(self.direction[1]) > abs(self.direction[0])
        return (i_sag, i_trans, i_long) if along_z else (i_long, i_trans, i_sag)


def sagittal_parts(height: float = SUBJECT_HEIGHT) -> tuple[SagittalPart, ...]:
    """The wearer's segments on one side's chain (two sagittal chains, each half the midline mass)."""
    L = {name: segment_length(name, height) for name in DE_LEVA_MALE}
    shoulder_z = L["trunk"] - SHOULDER_BELOW_CERVICALE * height
    elbow_z = shoulder_z - L["upper_arm"]
    down, forward = (0.0, -1.0), (1.0, 0.0)
    return (
        SagittalPart("foot", "foot", (-HEEL_BEHIND_ANKLE, -ANKLE_HEIGHT), forward, 1.0),
        SagittalPart("shank", "shank", (0.0, L["shank"]), down, 1.0),
        SagittalPart("thigh", "thigh", (0.0, L["thigh"]), down, 1.0),
        SagittalPart("trunk", "pelvis", (0.0, L["trunk"]), down, 0.5),
        SagittalPart("head", "pelvis", (0.0, L["trunk"] + L["head"]), down, 0.5),
        SagittalPart("upper_arm", "pelvis", (0.0, shoulder_z), down, 1.0),
        SagittalPart("forearm", "pelvis", (0.0, elbow_z), forward, 1.0),
        SagittalPart("hand", "pelvis", (L["forearm"], elbow_z), forward, 1.0),
    )


class LumpedBody(NamedTuple):
    """A rigid body of the sagittal chain with all its parts lumped (for planar models).

    Attributes:
        mass: kg.
        com: ``(x, z)`` in m in the carrier frame.
        inertia: Moment of inertia about the flexion (y) axis through the CoM, kg m^2.
    """

    mass: float
    com: tuple[float, float]
    inertia: float


def lumped_chain(
    body_mass: float = SUBJECT_MASS, height: float = SUBJECT_HEIGHT, sides: int = 2
) -> dict[str, LumpedBody]:
    """Human-only sagittal chain (``foot``, ``shank``, ``thigh``, ``pelvis``) with ``sides`` chains summed.

    ``sides=2`` gives the whole-body planar model used by the reference generator (both legs and the full
    upper body on one chain, which is exact for symmetric motion); ``sides=1`` gives one side's chain.
    """
    out = {}
    for carrier in ("foot", "shank", "thigh", "pelvis"):
        parts = [p for p in sagittal_parts(height) if p.carrier == carrier]
        masses = [sides * p.mass(body_mass) for p in parts]
        coms = [p.com(height) for p in parts]
        m = sum(masses)
        cx = sum(mi * c[0] for mi, c in zip(masses, coms)) / m
        cz = sum(mi * c[1] for mi, c in zip(masses, coms)) / m
        inertia = sum(
            sides * p.inertia(body_mass, height)[1] + mi * ((c[0] - cx) ** 2 + (c[1] - cz) ** 2)
            for p, mi, c in zip(parts, masses, coms)
        )
        out[carrier] = LumpedBody(m, (cx, cz), inertia)
    return out


# ---- A wearer's own segment factors (the ``[wearer]`` keys and the anthropometrics CSV) ---------------------

SEGMENT_FACTOR_COLUMNS: dict[str, str] = {
    "mass_scale": "factor on the segment's de Leva mass (the factors are renormalised so the wearer keeps the "
    "configured body mass)",
    "length_scale": "factor on the segment's length, on top of stature / 1.75 m (trunk, thigh and shank move "
    "the joints; the welded foot keeps its geometry; head and arms ride on the trunk and follow its length)",
    "com_scale": "factor on the segment's CoM offset from its body's origin joint (1.05: 5 % further along)",
}
"""The anthropometrics CSV's factor columns (dimensionless, finite, > 0; a column left out is all 1): each
one of :class:`~sts_jax.plant.model.PlantParams`' per-segment factors. The file's other column is ``segment``."""


class SegmentFactors(NamedTuple):
    """A wearer's per-segment factors, one per de Leva segment in :data:`DE_LEVA_MALE`'s order (head, trunk,
    upper_arm, forearm, hand, thigh, shank, foot); all 1 is de Leva's wearer scaled by mass and stature.

    Attributes:
        mass: Mass factors (``PlantParams.segment_mass_scale`` before renormalisation).
        length: Length factors (``PlantParams.segment_length_scale``).
        com: CoM-offset factors (``PlantParams.segment_com_scale``).
    """

    mass: tuple[float, ...] = (1.0,) * len(DE_LEVA_MALE)
    length: tuple[float, ...] = (1.0,) * len(DE_LEVA_MALE)
    com: tuple[float, ...] = (1.0,) * len(DE_LEVA_MALE)


class AnthropometricsError(ValueError):
    """A wearer anthropometrics CSV that cannot be read; the one-line message names the file, line and column."""


def read_anthropometrics(path: str | Path) -> SegmentFactors:
    """Read a wearer's per-segment factors from a CSV file.

    The first line that is not blank and not a ``#`` comment is the header: ``segment`` and one or more of
    :data:`SEGMENT_FACTOR_COLUMNS` (``mass_scale``, ``length_scale``, ``com_scale``), in any order. Each further
    line is one de Leva segment (``head``, ``trunk``, ``upper_arm``, ``forearm``, ``hand``, ``thigh``, ``shank``,
    ``foot``), at most once; a segment not listed, and a column left out, keep factor 1. Example::

        # wearer 07: long shanks, heavy thighs
        segment,mass_scale,length_scale,com_scale
        thigh,1.10,1.00,1.00
        shank,1.00,1.04,0.98

    Raises:
        AnthropometricsError: one line naming the file, the line (1-based, as an editor counts) and the column.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a spreadsheet's byte-order mark is not a column name
    except FileNotFoundError:
        raise AnthropometricsError(f"{path}: anthropometrics file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise AnthropometricsError(f"{path}: cannot read it as UTF-8 text ({e})") from None
    segments = tuple(DE_LEVA_MALE)
    allowed = ("segment", *SEGMENT_FACTOR_COLUMNS)
    header: list[str] | None = None
    values: dict[str, dict[str, float]] = {c: {} for c in SEGMENT_FACTOR_COLUMNS}
    seen: set[str] = set()
    for line_no, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row]
        if not any(cells) or cells[0].startswith("#"):
            continue
        where = f"{path}: line {line_no}"
        if header is None:
            for c in cells:
                if c not in allowed:
                    raise AnthropometricsError(
                        f"{where}, column {c!r}: unknown column; columns are {', '.join(allowed)}"
                    )
                if cells.count(c) > 1:
                    raise AnthropometricsError(f"{where}, column {c!r}: listed twice in the header")
            if "segment" not in cells or len(cells) < 2:
                raise AnthropometricsError(
                    f"{where}: the header needs column 'segment' and at least one of "
                    f"{', '.join(SEGMENT_FACTOR_COLUMNS)}"
                )
            header = cells
            continue
        if len(cells) != len(header):
            raise AnthropometricsError(f"{where}: {len(cells)} fields, the header has {len(header)}")
        row_of = dict(zip(header, cells))
        seg = row_of["segment"]
        if seg not in segments:
            raise AnthropometricsError(
                f"{where}, column 'segment': unknown segment {seg!r}; segments are {', '.join(segments)}"
            )
        if seg in seen:
            raise AnthropometricsError(f"{where}, column 'segment': segment {seg!r} listed twice")
        seen.add(seg)
        for col in (c for c in header if c != "segment"):
            raw = row_of[col]
            try:
                x = float(raw)
            except ValueError:
                raise AnthropometricsError(f"{where}, column {col!r}: {raw!r} is not a number") from None
            if not (math.isfinite(x) and x > 0):
                raise AnthropometricsError(f"{where}, column {col!r}: must be a finite factor > 0, got {raw}")
            values[col][seg] = x
    if header is None:
        raise AnthropometricsError(
            f"{path}: no header line; expected columns segment, {', '.join(SEGMENT_FACTOR_COLUMNS)}"
        )

    def column(col: str) -> tuple[float, ...]:
        return tuple(values[col].get(s, 1.0) for s in segments)

    return SegmentFactors(column("mass_scale"), column("length_scale"), column("com_scale"))
