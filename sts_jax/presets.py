"""The paper's tuned gains (Kumbhar et al. 2026, Table 3) as named presets, and per-joint helpers.

Values are per joint type (hip / knee / ankle) and apply to both sides. They were tuned for the paper's
own Simscape plant; on our plants they are reported as they are (SPEC §7), not re-tuned.
"""

from __future__ import annotations

from collections.abc import Mapping

import jax.numpy as jnp
from jax import Array

from sts_jax.controllers import PIDParams
from sts_jax.model import JOINT_TYPES, JOINTS

PAPER: dict[str, dict[str, tuple[float, float, float]]] = {
    "pid": {"kp": (120.0, 150.0, 80.0), "ki": (8.5, 10.2, 5.4), "kd": (18.0, 22.0, 12.0)},
    "lqr": {"q11": (200.0, 280.0, 120.0), "q22": (10.0, 14.0, 6.0), "r": (0.10, 0.08, 0.15)},
    "hybrid_pid": {"kp": (90.0, 110.0, 60.0), "ki": (5.2, 6.8, 3.5), "kd": (12.0, 15.0, 8.0)},
}
"""Table 3: PID gains, LQR weights, and the PID part of the Hybrid controller."""

PAPER_ALPHA = 0.65
"""The paper's tuned blend weight (uniform over joints)."""

PAPER_LQR_K = (44.72, 59.16, 27.56)
"""The paper's reported LQR "K" row (hip / knee / ankle) — equal to sqrt(Q11/R) for hip and knee."""


def per_joint(values: Mapping[str, float] | tuple[float, float, float] | float) -> Array:
    """Expand per-joint-type values (hip, knee, ankle) to the canonical 6 joints (both sides).

    Accepts a 3-tuple in hip/knee/ankle order, a mapping with those keys, or a scalar.
    """
    if isinstance(values, Mapping):
        unknown = set(values) - set(JOINT_TYPES)
        if unknown:
            raise ValueError(f"unknown joint type(s) {sorted(unknown)}; expected {', '.join(JOINT_TYPES)}")
        missing = set(JOINT_TYPES) - set(values)
        if missing:
            raise ValueError(f"missing joint type(s) {sorted(missing)}")
        values = tuple(values[k] for k in JOINT_TYPES)
    v = jnp.broadcast_to(jnp.asarray(values, dtype=float), (len(JOINT_TYPES),))
    return jnp.concatenate([v, v]) if len(JOINTS) == 6 else v


def paper_pid(name: str = "pid") -> PIDParams:
    """The paper's PID gains (``"pid"``) or the PID part of its Hybrid (``"hybrid_pid"``)."""
    g = PAPER[name]
    return PIDParams(kp=per_joint(g["kp"]), ki=per_joint(g["ki"]), kd=per_joint(g["kd"]))


def paper_lqr_weights() -> tuple[Array, Array, Array]:
    """The paper's (Q11, Q22, R) per joint, each (6,)."""
    g = PAPER["lqr"]
    return per_joint(g["q11"]), per_joint(g["q22"]), per_joint(g["r"])
