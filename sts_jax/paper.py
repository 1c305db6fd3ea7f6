"""Every number the paper reports (Kumbhar, Singh, Gadade, Singla & Hussain 2026), in one place.

Values per joint type are in hip / knee / ankle order (:data:`sts_jax.conventions.JOINT_TYPES`) and apply
to both sides. Gains are SI (N m/rad, N m/(rad s), N m s/rad); results in deg, %, s as the paper gives them.
:mod:`sts_jax.controllers.presets` turns the gains into controller parameters; :mod:`sts_jax.report.tables`
sets the results
beside ours.
"""

from __future__ import annotations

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

PAPER_RESULTS: dict[str, dict[str, dict[str, float]]] = {
    "rmse_deg": {
        "PID": {"hip": 3.82, "knee": 4.67, "ankle": 1.93},
        "LQR": {"hip": 2.14, "knee": 2.89, "ankle": 1.21},
        "Hybrid": {"hip": 1.06, "knee": 1.38, "ankle": 0.58},
    },
    "mae_deg": {  # the paper gives MAE for PID and Hybrid only
        "PID": {"hip": 3.14, "knee": 3.91, "ankle": 1.62},
        "Hybrid": {"hip": 0.89, "knee": 1.12, "ankle": 0.47},
    },
    "overshoot_pct": {
        "PID": {"hip": 9.73, "knee": 12.85, "ankle": 20.32},
        "LQR": {"hip": 6.73, "knee": 8.94, "ankle": 14.47},
        "Hybrid": {"hip": 2.72, "knee": 2.39, "ankle": 6.10},
    },
    "rise_time_s": {
        "PID": {"hip": 0.843, "knee": 0.923, "ankle": 1.706},
        "LQR": {"hip": 0.863, "knee": 0.943, "ankle": 1.666},
        "Hybrid": {"hip": 0.883, "knee": 0.943, "ankle": 1.645},
    },
    "settling_time_s": {  # shorter than the rise times: the paper never says from when it is measured
        "PID": {"hip": 0.773, "knee": 1.043, "ankle": 2.849},
        "LQR": {"hip": 0.271, "knee": 0.642, "ankle": 0.642},
        "Hybrid": {"hip": 0.070, "knee": 0.040, "ankle": 0.140},
    },
}
"""Kumbhar et al. (2026) reported results, ``PAPER_RESULTS[metric][controller][joint_type]``.

Units: deg, %, s. Gains, weights, alpha and the LQR "K" row live in :mod:`sts_jax.controllers.presets`.
"""

PAPER_RMSE_REDUCTION_PCT: dict[str, float] = {"PID": 72.3, "LQR": 52.2}
"""The paper's claim: Hybrid RMSE "up to" this much (%, best joint type) below PID and LQR."""
