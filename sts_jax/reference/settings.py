"""What defines the shipped reference's Moco problem and its solver: :class:`MocoSettings`.

Read by the OpenSim model (:mod:`sts_jax.reference.moco_model`: subject and actuators) and by the solve
(:mod:`sts_jax.reference.generate`: problem and solver), neither of which the other imports back.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from sts_jax.plant import anthropometry as anth

COARSE_MESH_INTERVALS = 25
"""Collocation mesh intervals of ``python -m sts_jax.reference.generate --coarse`` (a fast check)."""
FULL_MESH_INTERVALS = 100
"""Collocation mesh intervals of the shipped reference (the default)."""


@dataclass(frozen=True)
class BalanceSettings:
    """A balance constraint for a wearer whose feet are free: the motion rises from the seat only once the
    whole-body centre of mass is over the feet (m, s; x anterior of the ankle axis, heights above the floor).

    Two path constraints (``MocoOutputBoundConstraint``) split the motion at ``from_fraction`` of it: before,
    the hip joint centre stays within ``seat_clearance_m`` of its seated height (the pelvis stays on the seat;
    the trunk leans forward, the flexion-momentum phase), and it never sinks further (the seat is rigid);
    from then on, the centre of mass lies within
    the heel-toe support, ``margin_m`` inside each end. The foot stays welded in the solve: the constraint
    only asks of the motion what free feet would need (the ground reaction's centre of pressure is checked
    afterwards, with inverse dynamics, in the reference's metadata).

    Attributes:
        from_fraction: Fraction of the motion at which the pelvis may leave the seat and from which the CoM
            must be over the feet (0.33: the end of the flexion-momentum phase, ``PHASE_FRACTIONS[0]``).
        support_m: Heel and toe x of the support relative to the ankle axis, m (the contact plant's heel
            and toe spheres: ``HEEL_BEHIND_ANKLE`` behind it, the foot's length ahead of the heel).
        margin_m: Distance the CoM keeps inside each end of the support, m.
        seat_clearance_m: Most the hip joint centre may move up or down from its seated height before
            ``from_fraction`` (and down at any time), m.
    """

    from_fraction: float = 0.33
    support_m: tuple[float, float] = (
        -anth.HEEL_BEHIND_ANKLE,
        anth.segment_length("foot") - anth.HEEL_BEHIND_ANKLE,
    )
    margin_m: float = 0.02
    seat_clearance_m: float = 0.005


@dataclass(frozen=True)
class MocoSettings:
    """Everything that defines the Moco problem and its solver (angles in degrees, SI otherwise).

    Attributes:
        body_mass: Subject mass, kg.
        height: Subject stature, m.
        sides: Chains lumped into the planar model (2: both legs, the whole upper body).
        solve_duration_s: Fixed duration of the optimal-control problem, s (stretched to 3.0 s later).
        initial_deg: Seated pose at t = 0 (velocities 0).
        final_range_deg: Range of final flexion of every joint; with a torque lag the standing pose is the
            pose of least static effort in it, without one the final pose is free in it.
        path_bounds_deg: Joint-angle bounds over the whole motion.
        speed_bound: |q'| bound, rad/s (loose; only helps the solver's scaling).
        torque_limits_nm: Actuator limits of the two-sided chain (controls in [-1, 1] times these).
        activation_time_constant_s: First-order lag from control to torque, s (in the solved horizon);
            ``None`` for torque = control x limit with no lag.
        mesh_intervals: Collocation mesh intervals.
        transcription: Moco transcription scheme.
        tolerance: IPOPT convergence and constraint tolerance.
        max_iterations: IPOPT iteration cap.
        balance: The balance constraint of a free-footed wearer, or ``None`` (the shipped ``default``
            reference: feet welded, no seat, no constraint on the centre of mass).
    """

    body_mass: float = anth.SUBJECT_MASS
    height: float = anth.SUBJECT_HEIGHT
    sides: int = 2
    solve_duration_s: float = 1.3
    initial_deg: Mapping[str, float] = field(default_factory=lambda: {"hip": 88.0, "knee": 98.0, "ankle": 15.0})
    final_range_deg: tuple[float, float] = (1.0, 5.0)
    path_bounds_deg: Mapping[str, tuple[float, float]] = field(
        default_factory=lambda: {"hip": (0.0, 130.0), "knee": (0.0, 130.0), "ankle": (-15.0, 25.0)}
    )
    speed_bound: float = 20.0
    torque_limits_nm: Mapping[str, float] = field(
        default_factory=lambda: {j: 2.0 * v for j, v in anth.TORQUE_LIMITS_NM.items()}
    )
    activation_time_constant_s: float | None = 0.05
    mesh_intervals: int = FULL_MESH_INTERVALS
    transcription: str = "hermite-simpson"
    tolerance: float = 1e-6
    max_iterations: int = 1000
    balance: BalanceSettings | None = None
