"""Generate the shipped sit-to-stand reference with OpenSim Moco (needs the ``opensim`` extra).

Usage::

    python -m sts_jax.reference.generate      # full solve; rewrites sts_jax/reference/data/default.*
    python -m sts_jax.reference.generate --balance  # the free-footed wearer's reference: data/balance.*
    python -m sts_jax.reference.generate --coarse --out /tmp/coarse.csv      # fast check (CI runs this)

This module poses the problem, solves it and writes the result; the OpenSim model it is solved on (and its
inverse dynamics) is built by :mod:`sts_jax.reference.moco_model`.

Model (``moco_model.build_model``): a torque-driven planar chain from
``sts_jax.plant.anthropometry.lumped_chain(75, 1.75, sides=2)``: ground -> foot (welded) -> shank (ankle pin) ->
thigh (knee pin) -> pelvis with head, arms and trunk (hip pin). Both legs and the whole upper body are on the
one chain, which is exact for symmetric motion, so its joint torques are the SUM of the two sides. Each
coordinate has an ``ActivationCoordinateActuator`` (torque = activation x optimal force, activation a
first-order lag of the control, both in [-1, 1]) whose optimal force is twice the exoskeleton's per-side limit
(``sts_jax.plant.anthropometry.TORQUE_LIMITS_NM``: hip 150, knee 200, ankle 150 N m per side), so the solution is
feasible for the exoskeleton by construction. Coordinates (``hip_flexion``, ``knee_angle``, ``ankle_angle``)
are flexion / dorsiflexion positive, the project's convention; no sign mapping is needed anywhere downstream.

Problem (the choices the paper leaves open; all in :class:`~sts_jax.reference.settings.MocoSettings`):

* Goal: minimise the integral of the summed squared controls (``MocoControlGoal``), i.e. effort relative to
  each actuator's capacity.
* Start: seated, hip 88, knee 98, ankle 15 deg (the trunk then leans 5 deg forward), at rest and in static
  equilibrium (q' = 0 and, through the initial activations, q'' = 0).
* End: at rest and in static equilibrium (final activations = static torques) at the standing pose of least
  static effort with every joint in 1-5 deg (the paper's 0-5 deg residual flexion, kept 1 deg off full
  extension so the filtered reference never crosses zero); it comes out as hip 1.0, knee 2.9, ankle 1.0 deg.
* Duration: 1.3 s, then normalised to the paper's 3.0 s. An effort-minimising solve over a long horizon stands
  up early and then waits (holding the crouch costs effort, standing almost none); at 1.3 s the motion fills
  the window and the phases fall near 33 / 66 %.
* Torque lag 0.05 s (0.115 s after normalisation): without it the optimum starts and stops with a jump in
  torque, i.e. in acceleration, which the 6 Hz filter smears into ~2 deg/s at the ends.
* Path bounds: hip and knee 0-130 deg, ankle -15 to 25 deg; none is active. The ankle peak (about 19 deg, at
  the 33 % boundary) comes out of the optimisation, not off a bound.
* Solver: CasADi/IPOPT, Hermite-Simpson, 100 mesh intervals (25 with ``--coarse``), tolerance 1e-6. The
  tolerance matters more than the mesh: at 1e-4 the slow final extension stops wherever IPOPT does (several
  degrees apart between meshes); at 1e-6 25 and 200 intervals agree within 0.5 deg.

With ``--balance`` (:class:`~sts_jax.reference.settings.BalanceSettings`, the reference ``balance`` that the
contact plant's studies use): two more path constraints. Until a third of the motion (the end of the
flexion-momentum phase) the hip joint centre stays within 5 mm of its seated height (the pelvis on the seat,
the trunk leaning forward); from then on the whole-body centre of mass stays over the heel-toe support, 2 cm
inside it. Every reference's metadata has a ``balance_check``: the floor's reaction by whole-body Newton-Euler
and its centre of pressure after that instant (the default reference's CoM is behind the heels there).

Post-processing (``processing.process``): cubic-Hermite resampling of Moco's (q, q') on the stretched time,
1 kHz, 4th-order zero-lag Butterworth at 6 Hz, q' and q'' by central differences of the filtered q.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import logging
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..conventions import JOINT_TYPES, MOTION_DURATION_S, PHASE_FRACTIONS
from ..plant import anthropometry as anth
from . import moco_model, processing
from .io import write_reference
from .loader import DATA_DIR
from .moco_model import build_model, coordinate_path, inverse_dynamics, require_opensim, static_torques
from .settings import COARSE_MESH_INTERVALS, FULL_MESH_INTERVALS, BalanceSettings, MocoSettings

log = logging.getLogger(__name__)

DEFAULT_OUT = DATA_DIR / "default.csv"
BALANCE_OUT = DATA_DIR / "balance.csv"

_POSE_KEYS = ("final_pose_deg", "static_torque_nm_start", "static_torque_nm_end")
_PROBLEM_KEYS = (
    "solve_duration_s",
    "initial_deg",
    "final_range_deg",
    "path_bounds_deg",
    "speed_bound",
    "activation_time_constant_s",
)


@contextlib.contextmanager
def _silenced_stdout(enabled: bool):
    """Send the process's C-level stdout to /dev/null: IPOPT and CasADi print there, not via Python."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@dataclass(frozen=True)
class MocoResult:
    """A solved problem, hip/knee/ankle columns, flexion positive.

    Attributes:
        t: Solution times (mesh and Hermite-Simpson midpoints), s.
        q: Angles, rad, shape ``(N, 3)``.
        qd: Velocities, rad/s, shape ``(N, 3)``.
        tau: Actuator torques of the two-sided chain, N m, shape ``(N, 3)``.
        info: Solver status, iterations, objective, wall time.
        solution: The ``opensim.MocoSolution``.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    info: dict[str, Any]
    solution: Any


def solve(settings: MocoSettings, verbose: bool = False) -> MocoResult:
    """Build and solve the predictive sit-to-stand problem.

    Raises:
        RuntimeError: the solver did not converge.
    """
    osim = require_opensim()
    osim.Logger.setLevelString("Info" if verbose else "Warn")
    model = build_model(settings)
    study = osim.MocoStudy()
    study.setName("sts_predictive")
    problem = study.updProblem()
    problem.setModel(model)
    problem.setTimeBounds(osim.MocoInitialBounds(0.0), osim.MocoFinalBounds(settings.solve_duration_s))
    rad = math.radians
    lagged = settings.activation_time_constant_s is not None
    q_start = np.radians([settings.initial_deg[j] for j in JOINT_TYPES])
    if lagged:
        # "At rest" includes q'' = 0 at both ends: start and end in static equilibrium, so the torques there
        # are the static ones (inverse dynamics at zero velocity and acceleration) and the torque lag makes
        # the accelerations rise from and decay to zero. That needs a fixed final pose: the standing pose of
        # least static effort within the allowed residual flexion.
        q_end = standing_pose(settings)
        tau_start, tau_end = static_torques(settings, np.stack([q_start, q_end]))
        log.info(
            "static torques (N m): seated %s, standing %s at %s deg",
            np.round(tau_start, 1).tolist(),
            np.round(tau_end, 1).tolist(),
            np.degrees(q_end).round(2).tolist(),
        )
    for i, joint in enumerate(JOINT_TYPES):
        lo, hi = settings.path_bounds_deg[joint]
        if lagged:
            limit = settings.torque_limits_nm[joint]
            problem.setStateInfo(
                f"/forceset/tau_{joint}/activation", [-1.0, 1.0], float(tau_start[i] / limit), float(tau_end[i] / limit)
            )
            final: float | list[float] = float(q_end[i])
        else:
            final = [rad(v) for v in settings.final_range_deg]
        problem.setStateInfo(f"{coordinate_path(joint)}/value", [rad(lo), rad(hi)], float(q_start[i]), final)
        problem.setStateInfo(f"{coordinate_path(joint)}/speed", [-settings.speed_bound, settings.speed_bound], 0.0, 0.0)
        problem.setControlInfo(f"/forceset/tau_{joint}", [-1.0, 1.0])
    problem.addGoal(osim.MocoControlGoal("effort", 1.0))
    if settings.balance is not None:
        _add_balance(osim, problem, settings, q_start)

    solver = study.initCasADiSolver()
    solver.set_num_mesh_intervals(settings.mesh_intervals)
    solver.set_transcription_scheme(settings.transcription)
    solver.set_optim_convergence_tolerance(settings.tolerance)
    solver.set_optim_constraint_tolerance(settings.tolerance)
    solver.set_optim_max_iterations(settings.max_iterations)
    solver.set_verbosity(2 if verbose else 0)
    solver.set_optim_ipopt_print_level(5 if verbose else 0)

    log.info(
        "solving: %.2f s horizon, %d mesh intervals, %s",
        settings.solve_duration_s,
        settings.mesh_intervals,
        settings.transcription,
    )
    t0 = time.perf_counter()
    with _silenced_stdout(not verbose):
        solution = study.solve()
    wall = time.perf_counter() - t0
    info = {
        "status": solution.getStatus(),
        "success": bool(solution.success()),
        "iterations": int(solution.getNumIterations()),
        "objective": float(solution.getObjective()),
        "solve_wall_s": round(wall, 2),
    }
    if lagged:
        info["final_pose_deg"] = dict(zip(JOINT_TYPES, np.round(np.degrees(q_end), 2).tolist()))
        info["static_torque_nm_start"] = dict(zip(JOINT_TYPES, np.round(np.asarray(tau_start), 2).tolist()))
        info["static_torque_nm_end"] = dict(zip(JOINT_TYPES, np.round(np.asarray(tau_end), 2).tolist()))
    log.info(
        "solver: %s after %d iterations, objective %.6f, %.1f s",
        info["status"],
        info["iterations"],
        info["objective"],
        wall,
    )
    if not solution.success():
        raise RuntimeError(f"Moco did not converge: {info}")

    def column(values) -> np.ndarray:
        return np.array(values).ravel()

    t = column(solution.getTimeMat())
    q = np.column_stack([column(solution.getStateMat(f"{coordinate_path(j)}/value")) for j in JOINT_TYPES])
    qd = np.column_stack([column(solution.getStateMat(f"{coordinate_path(j)}/speed")) for j in JOINT_TYPES])
    # torque = activation (or, without the lag, control) x optimal force
    tau = np.column_stack(
        [
            column(
                solution.getStateMat(f"/forceset/tau_{j}/activation")
                if lagged
                else solution.getControlMat(f"/forceset/tau_{j}")
            )
            * settings.torque_limits_nm[j]
            for j in JOINT_TYPES
        ]
    )
    return MocoResult(t, q, qd, tau, info, solution)


BIG_M = 10.0
"""A bound that never binds, m: the inactive side of a balance path constraint."""


def _add_balance(osim: Any, problem: Any, settings: MocoSettings, q_start: np.ndarray) -> None:
    """The two path constraints of :class:`~sts_jax.reference.settings.BalanceSettings` (see there)."""
    bal = settings.balance
    assert bal is not None
    t_end = settings.solve_duration_s
    t_b = bal.from_fraction * t_end
    step = 1e-3 * t_end  # the bound switches over this time, between two collocation points

    def switching(before: float, after: float):
        f = osim.PiecewiseLinearFunction()
        for t, v in ((0.0, before), (t_b - step, before), (t_b, after), (t_end, after)):
            f.addPoint(t, v)
        return f

    hip_seated = float(moco_model.mass_kinematics(settings, q_start)["hip"][0, 1])
    seat = osim.MocoOutputBoundConstraint()
    seat.setName("pelvis_on_seat")
    seat.setOutputPath("/bodyset/pelvis|position")
    seat.setOutputIndex(1)
    seat.setLowerBound(switching(hip_seated - bal.seat_clearance_m, hip_seated - bal.seat_clearance_m))
    seat.setUpperBound(switching(hip_seated + bal.seat_clearance_m, BIG_M))
    problem.addPathConstraint(seat)
    heel, toe = bal.support_m
    com = osim.MocoOutputBoundConstraint()
    com.setName("com_over_feet")
    com.setOutputPath("|com_position")
    com.setOutputIndex(0)
    com.setLowerBound(switching(-BIG_M, heel + bal.margin_m))
    com.setUpperBound(switching(BIG_M, toe - bal.margin_m))
    problem.addPathConstraint(com)
    log.info(
        "balance: pelvis on the seat (hip %.3f +- %.3f m) until %.3f s, then the CoM in [%.3f, %.3f] m",
        hip_seated,
        bal.seat_clearance_m,
        t_b,
        heel + bal.margin_m,
        toe - bal.margin_m,
    )


def balance_check(
    settings: MocoSettings, t: np.ndarray, q: np.ndarray, balance: BalanceSettings | None = None
) -> dict[str, Any]:
    """How a motion would stand a free-footed wearer: the floor's reaction and its centre of pressure.

    From ``balance.from_fraction`` of the motion on (the pelvis off the seat), by whole-body Newton-Euler
    (:func:`~sts_jax.reference.moco_model.ground_reaction`): the least distance of the CoM and of the centre
    of pressure inside the heel-toe support (negative: outside, a free foot would tip; m), the least vertical
    force (negative: the feet would have to be pulled down; N) and the largest ``|F_x / F_y|`` (the friction
    a floor must supply). The default reference (no balance constraint) is checked with the default
    :class:`~sts_jax.reference.settings.BalanceSettings`.
    """
    bal = balance or settings.balance or BalanceSettings()
    gr = moco_model.ground_reaction(settings, t, q)
    after = t >= t[0] + bal.from_fraction * (t[-1] - t[0])
    heel, toe = bal.support_m

    def inside(x: np.ndarray) -> float:
        return round(float(np.min(np.minimum(x[after] - heel, toe - x[after]))), 4)

    fx, fy = gr["force"][after, 0], gr["force"][after, 1]
    return {
        "from_s": round(float(t[after][0]), 4),
        "support_m": [round(heel, 4), round(toe, 4)],
        "com_inside_support_min_m": inside(gr["com_x"]),
        "cop_inside_support_min_m": inside(gr["cop_x"]),
        "vertical_force_min_n": round(float(np.min(fy)), 1),
        "friction_ratio_max": round(float(np.max(np.abs(fx / fy))), 3),
        "com_x_at_from_m": round(float(gr["com_x"][after][0]), 4),
        "method": "whole-body Newton-Euler of the model's bodies (central differences of the 1 kHz poses); "
        "the centre of pressure is where the floor's moment vanishes",
    }


def standing_pose(settings: MocoSettings) -> np.ndarray:
    """Standing pose (rad, hip/knee/ankle) of least static effort with every joint in ``final_range_deg``.

    Minimises the sum over joints of (static torque / limit)^2, the same measure as the effort goal, and
    rounds to 0.1 deg so the pose is a plain number in the metadata.
    """
    from scipy.optimize import minimize

    limits = np.array([settings.torque_limits_nm[j] for j in JOINT_TYPES])
    lo, hi = settings.final_range_deg

    def cost(q_deg: np.ndarray) -> float:
        return float(np.sum((static_torques(settings, np.radians(q_deg))[0] / limits) ** 2))

    n = len(JOINT_TYPES)
    res = minimize(cost, x0=np.full(n, 0.5 * (lo + hi)), bounds=[(lo, hi)] * n, method="L-BFGS-B")
    return np.radians(np.round(res.x, 1))


def angle_table(t: np.ndarray, q: np.ndarray, percents: Sequence[float] = range(0, 101, 10)) -> dict[str, list]:
    """Hip/knee/ankle angles in degrees at given % of the motion (rounded to 0.01 deg)."""
    t_pct = 100.0 * (t - t[0]) / (t[-1] - t[0])
    table: dict[str, list] = {"percent": [float(p) for p in percents]}
    for i, joint in enumerate(JOINT_TYPES):
        table[joint] = [round(float(np.degrees(np.interp(p, t_pct, q[:, i]))), 2) for p in percents]
    return table


def _peaks(tau: np.ndarray) -> dict[str, float]:
    return {j: round(float(np.max(np.abs(tau[:, i]))), 1) for i, j in enumerate(JOINT_TYPES)}


def generate(settings: MocoSettings, out: str | Path = DEFAULT_OUT, verbose: bool = False) -> dict[str, Any]:
    """Solve, post-process and write ``out`` (CSV, degrees), ``out.json`` and ``<stem>_moco_solution.sto``.

    Returns:
        The metadata written to the sidecar.
    """
    osim = require_opensim()
    out = Path(out)
    t_start = time.perf_counter()
    res = solve(settings, verbose=verbose)
    t, q, qd, qdd = processing.process(res.t, res.q, res.qd, duration=MOTION_DURATION_S)
    log.info("post-processed: %d samples over %.3f s", t.size, t[-1])
    tau_id = inverse_dynamics(settings, q, qd, qdd)
    sto = out.with_name(out.stem + "_moco_solution.sto")
    sto.parent.mkdir(parents=True, exist_ok=True)
    res.solution.write(str(sto))

    limits = dict(settings.torque_limits_nm)
    meta: dict[str, Any] = {
        "name": out.stem,
        "description": f"Predictive torque-driven sit-to-stand (OpenSim Moco), normalised to {MOTION_DURATION_S} "
        "s, 1 kHz, 6 Hz zero-lag Butterworth; symmetric (one side listed, same for both legs)."
        + (
            ""
            if settings.balance is None
            else " Balance-constrained for free feet: the pelvis on the seat for the first "
            f"{settings.balance.from_fraction:.0%} of the motion, then the centre of mass over the feet."
        ),
        "generator": "python -m sts_jax.reference.generate"
        + (" --balance" if settings.balance is not None else "")
        + (f" --mesh-intervals {settings.mesh_intervals}" if settings.mesh_intervals != FULL_MESH_INTERVALS else ""),
        "opensim_version": osim.GetVersionAndDate(),
        "date_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "units": "time s; angles deg, velocities deg/s, accelerations deg/s^2 in the CSV; flexion positive",
        "model": {
            "source": "sts_jax.plant.anthropometry.lumped_chain (de Leva 1996)",
            "body_mass_kg": settings.body_mass,
            "height_m": settings.height,
            "sides": settings.sides,
            "bodies": {
                k: v._asdict()
                for k, v in anth.lumped_chain(settings.body_mass, settings.height, settings.sides).items()
            },
            "shank_length_m": anth.segment_length("shank", settings.height),
            "thigh_length_m": anth.segment_length("thigh", settings.height),
            "ankle_height_m": anth.ANKLE_HEIGHT,
            "feet": "welded to the ground"
            + ("" if settings.balance is None else " in the solve; the balance constraint asks what free feet need"),
            "coordinates": "hip_flexion, knee_angle, ankle_angle; all flexion/dorsiflexion positive",
        },
        "actuators": {
            "type": (
                "CoordinateActuator" if settings.activation_time_constant_s is None else "ActivationCoordinateActuator"
            )
            + ", controls and activations in [-1, 1]",
            "optimal_force_nm_two_sided": limits,
            "exo_limit_nm_per_side": dict(anth.TORQUE_LIMITS_NM),
        },
        "problem": {
            "goal": "MocoControlGoal 'effort' (integral of summed squared controls), weight 1",
            **{k: v for k, v in asdict(settings).items() if k in _PROBLEM_KEYS},
            "ends": "at rest (q' = 0) at both ends; with the torque lag also in static equilibrium (initial "
            "and final activations = static torques / optimal force), the final pose being the pose "
            "of least static effort in final_range_deg",
            **{k: v for k, v in res.info.items() if k in _POSE_KEYS},
            **(
                {}
                if settings.balance is None
                else {
                    "balance": {
                        **asdict(settings.balance),
                        "constraints": "MocoOutputBoundConstraint 'pelvis_on_seat' (hip joint centre height "
                        "within seat_clearance_m of its seated value before from_fraction, never below it less "
                        "the clearance) and 'com_over_feet' (whole-body CoM x within support_m, margin_m inside, "
                        "from from_fraction on)",
                    }
                }
            ),
        },
        "solver": {
            "name": "MocoCasADiSolver (IPOPT)",
            "transcription": settings.transcription,
            "mesh_intervals": settings.mesh_intervals,
            "convergence_tolerance": settings.tolerance,
            "constraint_tolerance": settings.tolerance,
            "max_iterations": settings.max_iterations,
            "guess": "Moco default (from bounds)",
            **{k: v for k, v in res.info.items() if k not in _POSE_KEYS},
        },
        "processing": {
            "duration_s": MOTION_DURATION_S,
            "time_scale": MOTION_DURATION_S / settings.solve_duration_s,
            "fs_hz": processing.FS,
            "interpolation": "cubic Hermite through Moco's q and q' (velocities divided by the time scale)",
            "filter": f"scipy.signal.butter({processing.ORDER}, {processing.CUTOFF_HZ} Hz) + sosfiltfilt "
            f"(zero lag), {processing.PAD_S} s hold padding at both ends",
            "derivatives": "q', q'' by second-order central differences of the filtered q (numpy.gradient)",
        },
        "peak_torque_nm_two_sided": {
            "moco_solution": _peaks(res.tau),
            "inverse_dynamics_of_3s_reference": _peaks(tau_id),
            "limits": limits,
            "note": "sum of both sides; per side half of it (exo limits per side: exo_limit_nm_per_side)",
        },
        "balance_check": balance_check(settings, t, q),
        "phase_fractions": list(PHASE_FRACTIONS),
        "angles_deg_at_percent": angle_table(t, q),
        "wall_s": None,  # filled below
    }
    meta["wall_s"] = round(time.perf_counter() - t_start, 1)
    write_reference(
        out,
        t,
        q,
        qd,
        qdd,
        meta,
        comments=[
            f"sts_jax reference '{out.stem}' from OpenSim Moco ({osim.GetVersion()}), "
            f"solved over {settings.solve_duration_s} s, {settings.mesh_intervals} mesh "
            f"intervals, normalised to {MOTION_DURATION_S} s"
        ],
    )
    log.info(
        "wrote %s (+ .json, %s); peak torques (N m, two-sided): Moco %s, inverse dynamics %s",
        out,
        sto.name,
        meta["peak_torque_nm_two_sided"]["moco_solution"],
        meta["peak_torque_nm_two_sided"]["inverse_dynamics_of_3s_reference"],
    )
    return meta


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (``python -m sts_jax.reference.generate --help``)."""
    parser = argparse.ArgumentParser(prog="python -m sts_jax.reference.generate", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output CSV; a .json sidecar and a _moco_solution.sto go beside it (default "
        f"{DEFAULT_OUT}, with --balance {BALANCE_OUT})",
    )
    parser.add_argument(
        "--balance",
        action="store_true",
        help="the reference of a free-footed wearer: the pelvis stays on the seat until a third of the motion, "
        "then the centre of mass stays over the feet (reference.settings.BalanceSettings)",
    )
    parser.add_argument(
        "--coarse", action="store_true", help=f"coarse mesh ({COARSE_MESH_INTERVALS} intervals) for a fast check"
    )
    parser.add_argument(
        "--mesh-intervals",
        type=int,
        default=None,
        help=f"mesh intervals (default {FULL_MESH_INTERVALS}, or {COARSE_MESH_INTERVALS} with --coarse)",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="show OpenSim / IPOPT output")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s %(name)s: %(message)s")
    mesh = args.mesh_intervals or (COARSE_MESH_INTERVALS if args.coarse else FULL_MESH_INTERVALS)
    settings = MocoSettings(mesh_intervals=mesh, balance=BalanceSettings() if args.balance else None)
    out = args.out or (BALANCE_OUT if args.balance else DEFAULT_OUT)
    meta = generate(settings, out=out, verbose=args.verbose)
    table = meta["angles_deg_at_percent"]
    log.info(
        "angles (deg) at %% of motion:\n%s",
        "\n".join(
            f"{p:5.0f} %  hip {h:7.2f}  knee {k:7.2f}  ankle {a:6.2f}"
            for p, h, k, a in zip(table["percent"], table["hip"], table["knee"], table["ankle"])
        ),
    )
    log.info("total wall time %.1f s", meta["wall_s"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
