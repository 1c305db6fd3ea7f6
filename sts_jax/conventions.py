"""The package's conventions, each stated once: joint order, joint types, shipped models, motion timing.

This module imports nothing heavy (no JAX, no MuJoCo), so configuration parsing and the CLI's ``--help`` can
use it. Every other module takes these names from here.

Joints
    Canonical order :data:`JOINTS` (right side first). Angles are in rad inside the package, flexion (hip,
    knee) and dorsiflexion (ankle) positive, zero standing; degrees only at the user-facing edge.

Timing
    A reference is a motion of ``t_motion_end`` seconds (the paper normalises it to
    :data:`MOTION_DURATION_S`) sampled at :data:`FS_HZ`, followed by a hold at the final pose. The motion
    window (what RMSE, MAE and J score) is :func:`motion_mask`; phases split the motion at
    :data:`PHASE_FRACTIONS`.
"""

from __future__ import annotations

from typing import Any

JOINT_TYPES: tuple[str, ...] = ("hip", "knee", "ankle")
"""Joint types, proximal to distal: the order of every per-joint-type (3-element) value."""

SIDES: tuple[str, ...] = ("r", "l")
"""Sides, in the order they appear in :data:`JOINTS`."""

SEGMENTS: tuple[str, ...] = ("head", "trunk", "upper_arm", "forearm", "hand", "thigh", "shank", "foot")
"""The de Leva body segments, in the order of every per-segment list (``[wearer]``'s ``segment_*_scale`` keys,
:class:`sts_jax.plant.anthropometry.SegmentFactors`)."""

JOINTS: tuple[str, ...] = tuple(f"{jt}_{side}" for side in SIDES for jt in JOINT_TYPES)
"""Canonical joint order of every (6,)-shaped array: hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l."""

N_JOINTS: int = len(JOINTS)
"""Number of actuated joints (6)."""

MODELS: tuple[str, ...] = ("human_exo", "exo")
"""Plants shipped in ``mjcf/``; the first is the default."""

CONTACT_MODELS: dict[str, str] = {"human_exo": "human_exo_contact"}
"""The contact plant shipped beside a welded plant (``[scenario] contact = true`` simulates on it): the same
wearer and exoskeleton on a sagittal floating base, on a floor and a seat. The welded plant stays the design
model (linearisation, holding torques)."""

BASE_JOINTS: tuple[str, ...] = ("base_x", "base_z", "base_pitch")
"""A contact plant's floating base, in qpos order: slide forward (m), slide up (m), and the pelvis's pitch
about +y (rad, positive leaning forward); zero: standing with the ankles at x = 0."""

BACKENDS: tuple[str, ...] = ("mjx", "planar")
"""Simulator backends: MuJoCo MJX (the reference, the default) and the closed-form planar chain."""

MOTION_DURATION_S: float = 3.0
"""Duration the paper normalises the sit-to-stand motion to, s (a user's reference may differ)."""

FS_HZ: float = 1000.0
"""Sample rate of the shipped reference, Hz (the paper's 1 kHz)."""

HOLD_S: float = 1.0
"""Default hold at the final pose after the motion, s (settling metrics need it)."""

PHASE_FRACTIONS: tuple[float, float] = (0.33, 0.66)
"""Phase boundaries as fractions of the motion: flexion momentum | momentum transfer | extension."""

PHASE_NAMES: tuple[str, str, str] = ("flexion momentum", "momentum transfer", "extension")

MOTION_TOLERANCE: float = 1e-3
"""Fraction of a sample interval added to ``t_motion_end`` so the sample nominally at the end is included."""


def joint_type(joint: str) -> str:
    """Joint type of a canonical joint name (``"knee_l"`` -> ``"knee"``); a clear error for an unknown one."""
    if joint not in JOINTS:
        raise ValueError(f"unknown joint {joint!r}; joints are {', '.join(JOINTS)}")
    return joint.rsplit("_", 1)[0]


def joint_index(joint_type_name: str, side: str) -> int:
    """Canonical index of a joint type on one side (``("knee", "l")`` -> 4)."""
    return JOINTS.index(f"{joint_type_name}_{side}")


def motion_mask(t: Any, t_motion_end: Any) -> Any:
    """Boolean mask of the motion window ``t <= t_motion_end`` (numpy or JAX arrays alike).

    Args:
        t: Time stamps, shape ``(T,)``, s, uniformly sampled.
        t_motion_end: End of the reference motion, s (scalar; may be traced).

    Returns:
        Boolean array of shape ``(T,)``; ``MOTION_TOLERANCE * dt`` absorbs round-off in the time stamps.
    """
    dt = t[1] - t[0]
    return t <= t_motion_end + MOTION_TOLERANCE * dt


def phase_times(t_motion_end: float) -> tuple[float, float]:
    """Phase boundaries in s for a motion ending at ``t_motion_end``."""
    return (PHASE_FRACTIONS[0] * t_motion_end, PHASE_FRACTIONS[1] * t_motion_end)


STUDIES: dict[str, str] = {
    "default": "the default job: the paper protocol and the retuned study side by side (no --config)",
    "alpha": "one alpha study: PID, LQR and the Hybrid tuned on J (a config without [realism] or [experiment])",
    "realism": "alpha studies ideal and realistic, and alpha* against noise and delay ([realism] studies)",
    "full_gain": "every Hybrid parameter tuned jointly, by gradient and by CMA-ES",
    "robust": "tuning over a seeded population of wearers for the mean J or a tail risk",
    "tvlqr": "time-varying LQR along the reference with inverse-dynamics feed-forward",
    "phase_alpha": "one alpha per sit-to-stand phase, tuned by gradient",
    "wearer_effort": "alpha* and the metrics against the wearer's share of the torque",
    "contact_design": "an LQG law designed on the contact plant about a nominal found by shooting",
    "contact_robust": "one law for the population on the contact plant: the LQG blended with a PD tuned over wearers",
}
"""Every study kind, each one module ``sts_jax.studies.<kind>`` with ``run(...) -> Output``: the one table
the dispatcher (:mod:`sts_jax.studies`) and the config's choices read."""

EXPERIMENT_KINDS: tuple[str, ...] = tuple(k for k in STUDIES if k not in ("default", "alpha", "realism"))
"""The research studies a config names in ``[experiment] kind`` (the others are chosen by the config's
shape). ``tuning/cmaes.toml`` is a ``full_gain`` study with CMA-ES among its methods."""
