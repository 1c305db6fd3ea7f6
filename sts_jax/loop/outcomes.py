"""Sit-to-stand outcome metrics beside joint tracking: seat-off, the centre-of-mass path and its margin over
the feet, and the exoskeleton's mechanical power.

Definitions (the plant's world frame: x forward, z up; the feet are welded to the floor):

* **Seat-off** (s): the first instant the hip-joint centre (mean of both sides) has risen
  :data:`SEAT_OFF_RISE_M` above its height at t = 0, i.e. the thighs have left the seat. The same rule on the
  reference trajectory gives the reference's own seat-off, so ``seat_off_delay_s`` is how late the wearer
  leaves the seat under the controller.
* **Centre of mass** (m): of the whole plant (wearer + exoskeleton, with the wearer's mass, stature and
  asymmetry of the plant parameters), from MuJoCo MJX kinematics of the recorded joint angles; the welded feet
  enter at their MJCF positions, their mass scaled with the wearer's.
* **Horizontal margin over the feet** (m): the base of support is the foot from heel to toe
  (the wearer's foot capsule, de Leva's HEEL-TTIP length); the margin is the signed distance of the CoM's
  forward coordinate inside it, min(x - heel, toe - x): positive inside, negative outside. Reported as its
  minimum from seat-off to the end of the motion (before seat-off the seat carries the body) and at the end.
* **Power** (W): the exoskeleton's mechanical power P = sum_j tau_j q'_j over all six joints; its peak |P|
  and RMS over the motion window, and the positive work (J) it does.

All computed after the rollout from its records (numpy in, floats out); the rollout itself is unchanged.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from sts_jax import conventions
from sts_jax.plant.mjx import apply_params, mjx  # mjx as sim_mjx imports it (quietly)
from sts_jax.plant.model import SEGMENTS, MJCFError, Plant, PlantParams

SEAT_OFF_RISE_M = 0.01
"""Rise of the hip-joint centre above its seated height that marks seat-off, m."""


def _hip_joint_ids(plant: Plant) -> np.ndarray:
    m = plant.sim_model
    return np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hip_{s}") for s in conventions.SIDES])


def _fixed_parts(plant: Plant) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bodies welded to the world in the detailed model (the feet): mass kg, world CoM m, is-wearer, de Leva
    segment index, side index."""
    m = plant.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    rows = []
    for b in range(1, m.nbody):
        if m.body_weldid[b] != 0 or m.body_mass[b] == 0:
            continue
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        wearer = name.startswith("human_")
        segment, side_name = name[len("human_") :].rsplit("_", 1) if wearer else ("", "")
        seg_i = SEGMENTS.index(segment) if wearer else 0
        side_i = conventions.SIDES.index(side_name) if wearer else 0
        rows.append((m.body_mass[b], d.xipos[b].copy(), float(wearer), seg_i, side_i))
    if not rows:
        return np.zeros(0), np.zeros((0, 3)), np.zeros(0), np.zeros(0, int), np.zeros(0, int)
    mass, pos, is_wearer, seg, side = zip(*rows)
    return np.array(mass), np.array(pos), np.array(is_wearer), np.array(seg, int), np.array(side, int)


@functools.cache
def base_of_support(plant: Plant) -> tuple[float, float]:
    """(heel, toe) forward coordinates of the feet, m: the ends of the wearer's foot capsule (both feet are
    level with each other; the exo-alone plant, without a human foot, uses its exo foot plates' extent)."""
    m = plant.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    heel, toe = np.inf, -np.inf
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]) or ""
        if "foot" not in name or (plant.has_wearer and not name.startswith("human_")):
            continue
        axis = d.geom_xmat[g].reshape(3, 3)
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            half = axis[:, 2] * m.geom_size[g, 1]  # a capsule's segment runs along its local z
            ends = [d.geom_xpos[g, 0] - abs(half[0]), d.geom_xpos[g, 0] + abs(half[0])]
        else:
            extent = np.abs(axis[0]) @ m.geom_size[g]
            ends = [d.geom_xpos[g, 0] - extent, d.geom_xpos[g, 0] + extent]
        heel, toe = min(heel, ends[0]), max(toe, ends[1])
    if not np.isfinite(heel):
        raise MJCFError(
            f"plant {plant.name!r} has no foot geometry (no geom on a body named *foot*): no base of support"
        )
    return float(heel), float(toe)


@functools.partial(jax.jit, static_argnums=0)
def _com_and_hip(plant: Plant, params: PlantParams, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Whole-plant CoM (T, 3) and mean hip-joint centre (T, 3) along joint angles q (T, 6), m."""
    mx = apply_params(plant, params)
    j = plant.joints
    hips = _hip_joint_ids(plant)
    f_mass0, f_pos, f_wearer, f_seg, f_side = _fixed_parts(plant)
    f_scale = jnp.where(
        f_wearer > 0,
        params.body_mass / plant.nominal_mass * params.segment_mass_scale[f_seg] * params.side_mass_scale[f_side],
        1.0,
    )
    f_mass = jnp.asarray(f_mass0) * f_scale
    moving_mass = jnp.sum(mx.body_mass)

    def one(qk):
        d = mjx.make_data(mx)
        d = mjx.com_pos(mx, mjx.kinematics(mx, d.replace(qpos=d.qpos.at[j.qpos].set(qk * j.sign))))
        com = (moving_mass * d.subtree_com[0] + f_mass @ f_pos) / (moving_mass + jnp.sum(f_mass))
        return com, jnp.mean(d.xanchor[hips], axis=0)

    return jax.vmap(one)(q)


def com_path(plant: Plant, params: PlantParams, q: Any) -> np.ndarray:
    """The whole-plant centre of mass along joint angles ``q`` (rad, (T, 6)), m, (T, 3): world frame, x forward,
    y left, z up (the CoM of the module docstring, the one :func:`outcomes` reports)."""
    return np.asarray(_com_and_hip(plant, params, jnp.asarray(q))[0])


def _seat_off(t: np.ndarray, hip_z: np.ndarray) -> float:
    rose = np.nonzero(hip_z - hip_z[0] >= SEAT_OFF_RISE_M)[0]
    return float(t[rose[0]]) if rose.size else float("nan")


def outcomes(
    plant: Plant, params: PlantParams, t: Any, q: Any, qd: Any, tau: Any, q_ref: Any, t_motion_end: float
) -> dict[str, Any]:
    """The outcome metrics of one rollout's records (see the module docstring).

    Args:
        plant: The plant the rollout ran on.
        params: The plant parameters it ran with.
        t: Record times, s, (T,).
        q: Joint angles, rad, (T, 6).
        qd: Joint velocities, rad/s, (T, 6).
        tau: Delivered exoskeleton torques, N m, (T, 6).
        q_ref: Reference angles, rad, (T, 6).
        t_motion_end: End of the motion window, s.

    Returns:
        ``seat_off_s``, ``seat_off_ref_s``, ``seat_off_delay_s``; ``com_margin_min_m`` (seat-off to motion
        end), ``com_margin_end_m`` (and both for the reference itself, ``..._ref_m``), ``com_forward_range_m``
        and ``com_rise_m`` of the CoM path;
        ``peak_power_W``, ``rms_power_W``, ``positive_work_J``; ``com_path_m``: the CoM path (x forward, z up)
        at every 10th record, for figures.
    """
    t, q, qd, tau, q_ref = (np.asarray(x, float) for x in (t, q, qd, tau, q_ref))
    com, hip = (np.asarray(x) for x in _com_and_hip(plant, params, jnp.asarray(q)))
    com_ref, hip_ref = (np.asarray(x) for x in _com_and_hip(plant, params, jnp.asarray(q_ref)))
    heel, toe = base_of_support(plant)
    margin = np.minimum(com[:, 0] - heel, toe - com[:, 0])
    in_motion = t <= t_motion_end + 1e-12
    seat_off, seat_off_ref = _seat_off(t, hip[:, 2]), _seat_off(t, hip_ref[:, 2])
    after = in_motion & (t >= seat_off) if np.isfinite(seat_off) else np.zeros_like(in_motion)
    margin_ref = np.minimum(com_ref[:, 0] - heel, toe - com_ref[:, 0])
    after_ref = in_motion & (t >= seat_off_ref) if np.isfinite(seat_off_ref) else np.zeros_like(in_motion)
    power = np.sum(tau * qd, axis=1)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    p_win = power[in_motion]
    return {
        "seat_off_s": seat_off,
        "seat_off_ref_s": seat_off_ref,
        "seat_off_delay_s": seat_off - seat_off_ref,
        "com_margin_min_m": float(margin[after].min()) if after.any() else float("nan"),
        "com_margin_end_m": float(margin[in_motion][-1]),
        "com_margin_min_ref_m": float(margin_ref[after_ref].min()) if after_ref.any() else float("nan"),
        "com_margin_end_ref_m": float(margin_ref[in_motion][-1]),
        "com_forward_range_m": float(np.ptp(com[in_motion, 0])),
        "com_rise_m": float(com[-1, 2] - com[0, 2]),
        "peak_power_W": float(np.max(np.abs(p_win))),
        "rms_power_W": float(np.sqrt(np.mean(p_win**2))),
        "positive_work_J": float(np.sum(np.clip(p_win, 0.0, None)) * dt),
        "base_of_support_m": [heel, toe],
        "com_path_m": com[::10][:, [0, 2]].tolist(),
    }


def from_rollout(plant: Plant, params: PlantParams, rollout: Any, t_motion_end: float) -> dict[str, Any]:
    """:func:`outcomes` of a :class:`~sts_jax.loop.rollout.Rollout` (records of every control sample)."""
    return outcomes(plant, params, rollout.t, rollout.q, rollout.qd, rollout.tau, rollout.q_ref, t_motion_end)


OUTCOME_COLUMNS: dict[str, str] = {
    "seat_off_s": "seat-off (s)",
    "seat_off_delay_s": "seat-off delay (s)",
    "com_margin_min_m": "min CoM margin after seat-off (m)",
    "com_margin_min_ref_m": "same, reference (m)",
    "com_margin_end_m": "CoM margin at end (m)",
    "peak_power_W": "peak power (W)",
    "rms_power_W": "RMS power (W)",
    "positive_work_J": "positive work (J)",
}
"""The outcome metrics a table shows, with their column titles."""


def table_rows(by_controller: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per controller of its outcome metrics (for CSV and Markdown tables)."""
    return [
        {"controller": name, **{title: o[key] for key, title in OUTCOME_COLUMNS.items()}}
        for name, o in by_controller.items()
    ]
