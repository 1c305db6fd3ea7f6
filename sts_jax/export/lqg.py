"""Export of the contact-designed LQG law: a JSON that says what it is and an ``.npz`` with its arrays.

Format ``sts_jax.contact_lqg/1``. The JSON names every joint and actuator of the contact MJCF the law was
designed on (by name, never by position), the state's and the measurement's layout, the loop it was designed
for (delay samples, motor lag), the time step, the torque limits and the law in words; the ``.npz`` holds, per
control sample k (N samples), the gains ``K`` (N, 6, nz), the Kalman gains ``L`` (N, nx, 10), the
linearisation ``A`` (N, nx, nx) and ``B`` (N, nx, 6), the nominal states ``X`` (N, nx), torques ``U`` (N, 6)
and commands ``command`` (N, 6), the measurement matrix ``C`` (10, nx), the lag ``a`` (6,), the nominal's heel
positions ``heels`` (N, 2, 2) that the kinematic base is anchored at, and the start state ``start_qpos``,
``start_qvel`` and ``start_warmstart`` of the nominal rollout. :mod:`sts_jax.export.lqg_runtime` runs it with
NumPy alone (and replays it on native MuJoCo).

Coordinates are the MJCF's (``qpos``/``qvel`` order and sign; x = [qpos, qvel]), torques per actuator in the
MJCF's actuator order, SI units.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import mujoco
import mujoco.mjx as mjx
import numpy as np

from sts_jax.controllers import lqg_law
from sts_jax.export.controller import npz_bytes
from sts_jax.fileio import write_bytes
from sts_jax.loop.estimated import N_MEASURED
from sts_jax.plant.contact import ContactSimulator
from sts_jax.report.tables import write_json
from sts_jax.report.write import Renderer

if TYPE_CHECKING:
    from sts_jax.scenario import Scenario

FORMAT = "sts_jax.contact_lqg/1"
"""The export's format name and version."""

ARRAYS = ("K", "L", "A", "B", "X", "U", "command", "C", "a", "heels", "start_qpos", "start_qvel", "start_warmstart")
"""The ``.npz``'s arrays."""

LAW = (
    "per sample k, with y the measurement (10: the 6 joint angles, pelvis pitch, pelvis pitch rate, base x, z "
    "from the legs' kinematics about heels[k]): post = prior + L[k] (y - C X[k] - C prior); "
    "z = [post, tau_prev - U[k-1], held - command[k .. k+d-1]]; c = command[k+d] - K[k] z, sent clipped to "
    "+-limit (the law's model assumes it unclipped); tau = (1 - a) tau_prev + a held[0] (the command d samples "
    "old, c itself for d = 0); prior = A[k] post + B[k] (tau - U[k]); held <- held[1:] + [c]; tau_prev <- tau. "
    "Before sample 0 tau_prev = U[0], held = command[0 .. d-1], prior = 0. Past the last sample the last "
    "sample's arrays are used."
)


class LQGExport(NamedTuple):
    """An export: ``doc`` (the JSON) and ``arrays`` (the ``.npz``)."""

    doc: dict[str, Any]
    arrays: dict[str, np.ndarray]


def _names(m: mujoco.MjModel, kind: mujoco.mjtObj, ids: Any) -> list[str]:
    return [str(mujoco.mj_id2name(m, kind, int(i))) for i in np.asarray(ids).ravel()]


def build(
    law: lqg_law.LQGParams,
    sim: ContactSimulator,
    model: mjx.Model,
    scn: Scenario,
    *,
    loop: str,
    start: Any = None,
) -> LQGExport:
    """The export of ``law`` (designed for loop ``loop``) on ``sim``'s contact plant as ``model``.
    ``start``: the nominal's start state (an ``mjx.Data``; default: the law's first state with the
    nominal's warm start unknown, zeros)."""
    m = sim.plant.sim_model
    arrays = {k: np.asarray(v, dtype=float) for k, v in law._asdict().items()}
    heels = jax.jit(jax.vmap(lambda x: sim.heel_points(model, x[: model.nq])))(law.X)
    arrays["heels"] = np.asarray(heels, dtype=float)
    arrays["a"] = np.broadcast_to(arrays["a"], (6,)).copy()
    nq = model.nq
    arrays["start_qpos"] = arrays["X"][0, :nq].copy()
    arrays["start_qvel"] = arrays["X"][0, nq:].copy()
    ws = np.zeros(model.nv) if start is None else np.asarray(start.qacc_warmstart, dtype=float)
    arrays["start_warmstart"] = ws
    j = sim.joints
    canon = list(j.names)
    qpos_names = [_qpos_name(m, i) for i in range(m.nq)]
    measured = [f"{n} (encoder, rad)" for n in qpos_names if n in _joint_names(m, j)]
    measured += [
        "base_pitch (IMU, rad)",
        "base_pitch rate (IMU, rad/s)",
        "base_x (kinematics, m)",
        "base_z (kinematics, m)",
    ]
    if len(measured) != N_MEASURED:
        raise ValueError(f"the contact plant's measurement has {len(measured)} entries, the loop's {N_MEASURED}")
    doc = {
        "format": FORMAT,
        "law": LAW,
        "designed_for_loop": loop,
        "delay_samples": int(lqg_law.delay_of(law)),
        "dt_s": float(sim.dt),
        "samples": int(law.X.shape[0]),
        "model": Path(sim.plant.name).name,
        "mjcf_qpos": qpos_names,
        "mjcf_qvel": qpos_names,
        "joints": [
            {
                "name": canon[i],
                "mjcf_joint": _names(m, mujoco.mjtObj.mjOBJ_JOINT, [m.dof_jntid[int(j.qvel[i])]])[0],
                "actuator": _names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, [j.actuator[i]])[0],
                "sign": float(j.sign[i]),
            }
            for i in range(6)
        ],
        "measurement": measured,
        "torque_limit_Nm": [float(v) for v in np.asarray(scn.plant_params.torque_limit)],
        "arrays": {"file": "", "names": list(ARRAYS), "shapes": {k: list(arrays[k].shape) for k in ARRAYS}},
    }
    return LQGExport(doc, {k: arrays[k] for k in ARRAYS})


def _qpos_name(m: mujoco.MjModel, i: int) -> str:
    joint = int(np.flatnonzero(m.jnt_qposadr <= i)[-1])
    return str(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, joint))


def _joint_names(m: mujoco.MjModel, j: Any) -> set[str]:
    return {_qpos_name(m, int(i)) for i in np.asarray(j.qpos)}


def describe(export: LQGExport) -> dict[str, Any]:
    """What ``summary.json`` records about an export: its format, loop, samples and array shapes."""
    d = export.doc
    return {
        "format": d["format"],
        "designed_for_loop": d["designed_for_loop"],
        "delay_samples": d["delay_samples"],
        "samples": d["samples"],
        "shapes": d["arrays"]["shapes"],
    }


def files(export: LQGExport, stem: str, folder: str = "controllers") -> dict[str, Renderer]:
    """``{folder/<stem>.json, folder/<stem>.npz}``: renderers of the export."""
    doc: Mapping[str, Any] = {**export.doc, "arrays": {**export.doc["arrays"], "file": f"{stem}.npz"}}
    arrays = export.arrays

    def render_npz(path: Path) -> None:
        write_bytes(path, npz_bytes(arrays))

    return {f"{folder}/{stem}.json": lambda p: write_json(p, dict(doc)), f"{folder}/{stem}.npz": render_npz}
