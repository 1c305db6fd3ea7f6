"""The exported controller's format, ``sts_jax.controller/1``: its keys, the law it states, and its structure.

An export is two files side by side: ``<stem>.json`` (everything small: the law in words, conventions,
timing, gains, limits, provenance) and ``<stem>.npz`` (the arrays indexed by control sample: the reference
and, for TVLQR, K(t) and u_ff(t)); the JSON's ``"arrays"`` names the ``.npz`` and describes every array in
it. Units are SI (rad, rad/s, N m, s) and every per-joint array is in the order of ``"joints"``.

:data:`KEYS` describes every top-level key (the table of the docs' "Taking a controller to hardware" is this one);
:data:`LAW` is the control law in words, exactly as :mod:`sts_jax.controllers` computes it; :func:`structure` reduces an
export to its keys and the shapes and types of their values (what the schema's golden file in ``tests/data`` pins down).

This module imports only NumPy.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

SCHEMA = "sts_jax.controller/1"
"""The format's name and version; a reader refuses any other."""

KINDS: tuple[str, ...] = ("pid", "lqr", "hybrid", "tvlqr")
"""Exported laws: PID, the fixed LQR, the Hybrid blend of the two, and the time-varying LQR."""

SECTIONS: dict[str, tuple[str, ...]] = {
    "pid": ("pid",),
    "lqr": ("lqr",),
    "hybrid": ("pid", "lqr"),
    "tvlqr": ("tvlqr",),
}
"""The gain sections each kind carries (``"pid"``, ``"lqr"``, ``"tvlqr"``)."""

KEYS: dict[str, str] = {
    "schema": 'format and version, "sts_jax.controller/1"',
    "name": "the controller's name in the study that exported it (e.g. Hybrid, TVLQR (paper Q,R))",
    "kind": "pid, lqr, hybrid or tvlqr: which terms of the law are present",
    "law": "the law, step by step, in words and formulas (integrator, anti-windup, derivative, saturation)",
    "joints": "joint order of every per-joint array: hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l",
    "conventions": "units, sign convention, the state vector x = [q, qd] (12 names), the error e = q_ref - q",
    "timing": "control period dt (s) and rate (Hz), physics step and substeps of the loop it was tuned in, samples",
    "torque_limit_Nm": "per-joint motor limit (6,), N m: the command is clipped to +-limit",
    "alpha": "blend weight: 0 for pid, 1 for lqr and tvlqr, the tuned alpha for hybrid (scalar or (6,))",
    "pid": "Kp (N m/rad), Ki (N m/(rad s)), Kd (N m s/rad), each (6,) (pid, hybrid)",
    "lqr": "K (6, 12) (N m/rad | N m s/rad), u_op (6,) N m, q_op (6,) rad, and how K was designed (lqr, hybrid)",
    "tvlqr": "where K(t) (N, 6, 12) and u_ff(t) (N, 6) are in the .npz, and how they were designed (tvlqr)",
    "reference": "where t, q_ref, qd_ref at the control rate are in the .npz, and what to do past the last sample",
    "arrays": "the .npz file beside the json and every array in it: shape, unit, meaning",
    "safety": "the limits the runtime enforces (joint range less a margin, joint speed, torque rate), its safe "
    "state and when it trips, and the package's fall criterion",
    "start": "what starts the law (a command or the trunk's lean), its sample at the start, before and past the end",
    "provenance": "package version, study, plant, backend, precision, wearer and the loop it was tuned in",
}
"""Every top-level key of an export, with what it holds."""

LAW: dict[str, str] = {
    "sample": "at control sample k (t = t[k], k = 0, 1, ...): read q, qd (rad, rad/s); compute tau with the "
    "integrator state I[k]; update I; apply tau, held constant over the control period (zero-order hold)",
    "error": "e = q_ref[k] - q (rad); e_dot = qd_ref[k] - qd (rad/s): the derivative acts on the error, from the "
    "reference velocity and the measured velocity (no numerical difference, no filter)",
    "pid": "tau_pid = Kp * e + Ki * I[k] + Kd * e_dot (per joint)",
    "lqr": "tau_lqr = u_op - K @ (x - x_ref[k]), x = [q, qd], x_ref[k] = [q_ref[k], qd_ref[k]] (12,)",
    "tvlqr": "tau_lqr = u_ff[k] - K[k] @ (x - x_ref[k]): the fixed law with the gain and feed-forward of sample k",
    "blend": "tau_cmd = alpha * tau_lqr + (1 - alpha) * tau_pid (kind pid: tau_pid; lqr and tvlqr: tau_lqr)",
    "saturation": "tau = clip(tau_cmd, -torque_limit, +torque_limit), per joint",
    "integrator": "I[0] = 0 (rad s); I[k+1] = I[k] + e * dt (forward Euler, the error of sample k) unless the "
    "joint winds up, then I[k+1] = I[k]; only kinds pid and hybrid have one",
    "anti_windup": "conditional integration: a joint winds up when |tau_cmd| > torque_limit and e * tau_cmd > 0 "
    "(tau_cmd: the unsaturated, blended command of that joint)",
    "past_the_end": "past the last sample the last row of every array indexed by k is used",
}
"""The law of every kind, as :mod:`sts_jax.controllers.pid_lqr` and :mod:`sts_jax.controllers.tvlqr` compute
it (``blend`` and ``saturate_and_integrate`` of :mod:`sts_jax.controllers.base`)."""

LAW_TERMS: dict[str, tuple[str, ...]] = {
    "pid": ("sample", "error", "pid", "blend", "saturation", "integrator", "anti_windup", "past_the_end"),
    "lqr": ("sample", "error", "lqr", "blend", "saturation", "past_the_end"),
    "hybrid": ("sample", "error", "pid", "lqr", "blend", "saturation", "integrator", "anti_windup", "past_the_end"),
    "tvlqr": ("sample", "error", "tvlqr", "blend", "saturation", "past_the_end"),
}
"""The entries of :data:`LAW` each kind's ``"law"`` holds."""


def _describe(value: Any) -> str:
    """A JSON value's type and shape: ``str``, ``bool``, ``int``, ``float``, ``null``, ``list[str]``,
    ``array[6]``, ``array[6,12]``, ``list[int]`` or ``list[0]`` (empty)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, list):
        if not value:
            return "list[0]"
        if all(isinstance(v, str) for v in value):
            return "list[str]"
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return "list[int]"
        a = np.asarray(value, dtype=float)
        return f"array[{','.join(str(n) for n in a.shape)}]"
    raise TypeError(f"not a JSON value: {type(value).__name__}")


def structure(doc: Mapping[str, Any], arrays: Mapping[str, np.ndarray] | None = None) -> dict[str, str]:
    """The keys of an export and the type and shape of each value, numbers left out.

    Args:
        doc: The JSON document (as loaded: dicts, lists, numbers, strings).
        arrays: The ``.npz`` arrays; listed as ``npz:<name>`` with their dtype and shape, the number of
            control samples written ``N``.

    Returns:
        ``{dotted key: type}``, e.g. ``{"lqr.K": "array[6,12]", "npz:K": "float64[N,6,12]", ...}``, sorted.
    """
    out: dict[str, str] = {}

    def walk(prefix: str, v: Any) -> None:
        if isinstance(v, Mapping):
            for k, x in v.items():
                walk(f"{prefix}.{k}" if prefix else str(k), x)
        else:
            out[prefix] = _describe(v)

    walk("", doc)
    n = int(doc["timing"]["samples"])
    for name, a in (arrays or {}).items():
        dims = ",".join("N" if d == n else str(d) for d in np.shape(a))
        out[f"npz:{name}"] = f"{np.asarray(a).dtype}[{dims}]"
    return dict(sorted(out.items()))
