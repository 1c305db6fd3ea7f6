"""The paper's tuned gains (Kumbhar et al. 2026, Table 3) as named presets, and per-joint helpers.

Values are per joint type (hip / knee / ankle) and apply to both sides. They were tuned for the paper's
own Simscape plant; on our plants they are reported as they are (the paper protocol), not re-tuned.
"""

from __future__ import annotations

from collections.abc import Mapping

import jax.numpy as jnp
from jax import Array

from sts_jax.controllers.pid_lqr import PIDParams
from sts_jax.conventions import JOINT_TYPES, SIDES
from sts_jax.paper import PAPER, PAPER_ALPHA, PAPER_LQR_K  # noqa: F401  (re-exported)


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
        values = tuple(float(values[k]) for k in JOINT_TYPES)  # type: ignore[assignment]
    v = jnp.broadcast_to(jnp.asarray(values, dtype=float), (len(JOINT_TYPES),))
    return jnp.tile(v, len(SIDES))


def paper_pid(name: str = "pid") -> PIDParams:
    """The paper's PID gains (``"pid"``) or the PID part of its Hybrid (``"hybrid_pid"``)."""
    g = PAPER[name]
    return PIDParams(kp=per_joint(g["kp"]), ki=per_joint(g["ki"]), kd=per_joint(g["kd"]))


def paper_lqr_weights() -> tuple[Array, Array, Array]:
    """The paper's (Q11, Q22, R) per joint, each (6,)."""
    g = PAPER["lqr"]
    return per_joint(g["q11"]), per_joint(g["q22"]), per_joint(g["r"])
