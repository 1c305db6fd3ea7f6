"""Export a tuned controller for an embedded loop: ``controllers/<stem>.json`` and ``controllers/<stem>.npz``.

:func:`build` turns a law's parameters (the pytrees of :mod:`sts_jax.controllers`) and the scenario they were
tuned on into the document of :mod:`sts_jax.export.schema` and its arrays; :func:`files` gives the study
renderers for both files (:mod:`sts_jax.studies.contract`). Everything the law needs is in them, already
computed: gains, K, u_op (or K(t), u_ff(t)), limits, the reference at the control rate, the rules of the
integrator, the anti-windup and the saturation. :mod:`sts_jax.export.runtime` is a NumPy implementation that
reads them.

Exported numbers are the parameters' own values as float64 (a float32 study's values widened exactly), so
nothing is rounded on the way out: the JSON keeps every float's shortest round-trip form.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from sts_jax import conventions
from sts_jax.controllers.pid_lqr import HybridParams, LQRParams, PIDParams
from sts_jax.controllers.tvlqr import TVLQRHybridParams, TVLQRParams
from sts_jax.export import limits
from sts_jax.export.schema import KINDS, LAW, LAW_TERMS, SCHEMA, SECTIONS
from sts_jax.fileio import write_bytes
from sts_jax.report.tables import write_json
from sts_jax.report.write import Renderer

if TYPE_CHECKING:
    from sts_jax.scenario import Scenario

QD_BOUND_RAD_S = limits.QD_FALL_RAD_S
"""Joint speed beyond which the package counts a fall (``rollout_closed_loop``'s default ``qd_bound``), rad/s."""


class ControllerExport(NamedTuple):
    """An exported controller.

    Attributes:
        doc: The JSON document (:mod:`sts_jax.export.schema`), JSON-ready except for numpy values.
        arrays: The ``.npz`` arrays by name (float64).
    """

    doc: dict[str, Any]
    arrays: dict[str, np.ndarray]


def _f64(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _parts(kind: str, params: Any) -> tuple[np.ndarray, PIDParams | None, LQRParams | None, TVLQRParams | None]:
    """(alpha, PID part, LQR part, TVLQR part) of ``params`` for ``kind``; the parts the kind does not use are
    ``None``. ``ValueError`` when the parameters are not of that kind (e.g. a "pid" whose alpha is not 0)."""
    if kind not in KINDS:
        raise ValueError(f"unknown controller kind {kind!r}; kinds are {', '.join(KINDS)}")
    want = {"pid": 0.0, "lqr": 1.0, "tvlqr": 1.0}.get(kind)
    if kind == "tvlqr":
        if isinstance(params, TVLQRParams):
            return _f64(1.0), None, None, params
        if isinstance(params, TVLQRHybridParams):
            alpha = _f64(params.alpha)
            if not np.all(alpha == 1.0):
                raise ValueError(f"a tvlqr export needs alpha = 1, got {alpha.tolist()}")
            return alpha, None, None, params.tvlqr
        raise ValueError(f"a tvlqr export needs TVLQRParams or TVLQRHybridParams, got {type(params).__name__}")
    if isinstance(params, PIDParams) and kind == "pid":
        return _f64(0.0), params, None, None
    if isinstance(params, LQRParams) and kind == "lqr":
        return _f64(1.0), None, params, None
    if not isinstance(params, HybridParams):
        raise ValueError(f"a {kind} export needs HybridParams (or its own part), got {type(params).__name__}")
    alpha = _f64(params.alpha)
    if want is not None and not np.all(alpha == want):
        raise ValueError(f"a {kind} export needs alpha = {want:g}, got {alpha.tolist()}")
    if not np.all((alpha >= 0.0) & (alpha <= 1.0)):
        raise ValueError(f"alpha must be in [0, 1], got {alpha.tolist()}")
    sections = SECTIONS[kind]
    return alpha, params.pid if "pid" in sections else None, params.lqr if "lqr" in sections else None, None


def _loop(scn: Scenario) -> dict[str, Any]:
    cfg = scn.config
    ideal = cfg.sensing.model == "ideal" and cfg.actuation.model == "ideal" and cfg.loop.delay_samples == 0
    return {
        "sensing": cfg.sensing.model,
        "actuation": cfg.actuation.model,
        "delay_samples": cfg.loop.delay_samples,
        "ideal": ideal,
        "note": "the law is the same in any loop; this is the loop the gains were tuned in (ideal: the exact "
        "state measured, the command delivered as computed in the same sample)",
    }


def build(
    name: str,
    kind: str,
    params: Any,
    scn: Scenario,
    *,
    stem: str | None = None,
    design: Mapping[str, Any] | None = None,
    source: Mapping[str, Any] | None = None,
) -> ControllerExport:
    """The export of one controller (see the module docstring).

    Args:
        name: The controller's name in its study (``"Hybrid"``, ``"TVLQR (paper Q,R)"``).
        kind: One of :data:`~sts_jax.export.schema.KINDS`.
        params: Its parameters: ``HybridParams`` (PID at alpha = 0, LQR at alpha = 1, Hybrid) or its own
            ``PIDParams`` / ``LQRParams``; ``TVLQRHybridParams`` at alpha = 1 or ``TVLQRParams`` for TVLQR.
        scn: The scenario it was tuned on (rates, reference, limits, joint range, loop, wearer); its config's
            ``[hardware]`` section (the defaults where the config has none) gives the ``safety`` and ``start``
            blocks (:mod:`sts_jax.export.limits`).
        stem: File name stem of the pair (default ``name``); the JSON names ``<stem>.npz``.
        design: How the LQR or TVLQR gains were made (method and weights), put under the law's section.
        source: Extra provenance (e.g. the study's config file).

    Returns:
        The document and its arrays.
    """
    alpha, pid, lqr, tv = _parts(kind, params)
    stem = name if stem is None else stem
    n_sub = scn.loop.physics_substeps
    traj = scn.trajectory
    t, q_ref, qd_ref = (_f64(x)[::n_sub] for x in (traj.t, traj.q, traj.qd))
    n = t.size
    dt = float(scn.sim.dt) * n_sub
    joints = list(conventions.JOINTS)
    arrays: dict[str, np.ndarray] = {"t": t, "q_ref": q_ref, "qd_ref": qd_ref}
    entries: dict[str, dict[str, Any]] = {
        "t": {"shape": [n], "unit": "s", "meaning": "time of control sample k, t[k] = t[0] + k dt"},
        "q_ref": {"shape": [n, 6], "unit": "rad", "meaning": "reference angles at control sample k"},
        "qd_ref": {"shape": [n, 6], "unit": "rad/s", "meaning": "reference velocities at control sample k"},
    }
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "name": name,
        "kind": kind,
        "law": {k: LAW[k] for k in LAW_TERMS[kind]},
        "joints": joints,
        "conventions": {
            "units": "SI: angles rad, velocities rad/s, torques N m, time s",
            "angles": "flexion (hip, knee) and dorsiflexion (ankle) positive, zero standing",
            "torque": "positive in the direction of positive angle (a flexion / dorsiflexion torque)",
            "state_vector": [f"q_{j}" for j in joints] + [f"qd_{j}" for j in joints],
            "error": "e = q_ref - q, e_dot = qd_ref - qd",
            "mjcf_sign": _f64(scn.plant.joints.sign),
            "mjcf_sign_note": "the MJCF's qpos, qvel and motor ctrl are these angles, velocities and torques "
            "times mjcf_sign (+1 for the shipped models)",
        },
        "timing": {
            "control_dt_s": dt,
            "control_hz": 1.0 / dt,
            "physics_dt_s": float(scn.sim.dt),
            "physics_substeps": int(n_sub),
            "samples": int(n),
        },
        "torque_limit_Nm": _f64(scn.plant_params.torque_limit),
        "alpha": alpha,
    }
    if pid is not None:
        doc["pid"] = {"kp_Nm_per_rad": _f64(pid.kp), "ki_Nm_per_rad_s": _f64(pid.ki), "kd_Nms_per_rad": _f64(pid.kd)}
    if lqr is not None:
        doc["lqr"] = {
            "K": _f64(lqr.K),
            "K_units": "rows: the torque of each joint; columns 0-5 (q) N m/rad, columns 6-11 (qd) N m s/rad",
            "u_op_Nm": _f64(lqr.u_op),
            "q_op_rad": _f64(scn.q_op),
            "q_op_note": "the pose the plant was linearised at (u_op holds it); the law does not use it",
            "design": dict(design or {}),
        }
    if tv is not None:
        K, u_ff = _f64(tv.K), _f64(tv.u_ff)
        if K.shape != (n, 6, 12) or u_ff.shape != (n, 6):
            raise ValueError(f"TVLQR arrays {K.shape}, {u_ff.shape} do not match the {n} control samples")
        arrays.update(K=K, u_ff=u_ff)
        entries["K"] = {
            "shape": [n, 6, 12],
            "unit": "N m/rad (columns 0-5), N m s/rad (columns 6-11)",
            "meaning": "TVLQR gain of control sample k",
        }
        entries["u_ff"] = {"shape": [n, 6], "unit": "N m", "meaning": "feed-forward torque of control sample k"}
        doc["tvlqr"] = {"K": "npz:K", "u_ff": "npz:u_ff", "design": dict(design or {})}
    doc["reference"] = {
        "t": "npz:t",
        "q_ref": "npz:q_ref",
        "qd_ref": "npz:qd_ref",
        "start": "the package's rollouts start the plant at q = q_ref[0], qd = qd_ref[0] (and the integrator, "
        "where there is one, at I = 0)",
        "past_the_end": LAW["past_the_end"],
    }
    doc["arrays"] = {"file": f"{stem}.npz", "format": "numpy .npz (numpy.load), float64", "entries": entries}
    cfg = scn.config
    doc["safety"] = limits.safety_block(cfg.hardware, scn.sim.joint_range, QD_BOUND_RAD_S)
    doc["start"] = limits.start_block(cfg.hardware, q_ref)
    doc["provenance"] = {
        "sts_jax_version": __import__("sts_jax").__version__,
        "study": cfg.scenario.name,
        "plant": scn.name,
        "backend": cfg.scenario.backend,
        "precision": cfg.scenario.precision,
        "wearer": {
            "body_mass_kg": cfg.wearer.body_mass_kg,
            "height_m": cfg.wearer.height_m,
            "effort_fraction": cfg.wearer.effort_fraction,
        },
        "reference": scn.reference.name,
        "loop": _loop(scn),
        **dict(source or {}),
    }
    return ControllerExport(doc, arrays)


CARE_METHOD = (
    "continuous-time LQR: the CARE on the jax.jacfwd linearisation of the plant at q_op, K = R^-1 B' P; "
    "u_op is the torque that holds q_op"
)
TVLQR_METHOD = (
    "TVLQR: A(t), B(t) by jax.jacfwd at every control sample of the reference and the inverse-dynamics torque "
    "there; -dP/dt = A'P + PA - P B R^-1 B'P + Q integrated backwards by diffrax (Tsit5) from P(T); "
    "K(t) = R^-1 B(t)' P(t); u_ff(t) = inverse dynamics along the reference"
)


def design_info(rule: str, q11: Any, q22: Any, r: Any, method: str = CARE_METHOD, **extra: Any) -> dict[str, Any]:
    """How an LQR or TVLQR gain was designed, as an export's ``design``: the method, the weight rule and the
    per-joint weights Q = diag(Q11, Q22) (1/rad^2, s^2/rad^2) and R = diag(R) (1/(N m)^2), each (6,), then
    ``extra`` (e.g. a TVLQR's final cost and tolerances)."""
    return {
        "method": method,
        "rule": rule,
        "Q11_per_rad2": _f64(q11),
        "Q22_s2_per_rad2": _f64(q22),
        "R_per_N2m2": _f64(r),
        **extra,
    }


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """The arrays as an uncompressed ``.npz`` (``numpy.savez``)."""
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})  # type: ignore[arg-type]  # names, not flags
    return buf.getvalue()


def files(export: ControllerExport, folder: str = "controllers") -> dict[str, Renderer]:
    """``{folder/<stem>.json: renderer, folder/<stem>.npz: renderer}`` of an export (the stem is the JSON's
    ``arrays.file``)."""
    npz = export.doc["arrays"]["file"]
    stem = npz[: -len(".npz")]

    def render_npz(path: Path) -> None:
        write_bytes(path, npz_bytes(export.arrays))

    return {f"{folder}/{stem}.json": lambda p: write_json(p, export.doc), f"{folder}/{npz}": render_npz}
