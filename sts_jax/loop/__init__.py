"""The closed loop, one control sample at a time: sensing -> controller -> actuation -> physics
(``rollout``), the wearer's own torque, the metrics and sit-to-stand outcomes of a rollout, and the stability
margins of the linearised sampled loop (``margins``; its function of that name is ``margins.margins``).
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "actuation": "", "margins": "", "metrics": "", "outcomes": "", "rollout": "", "sensing": "", "wearer": "",
    "ActuatorParams": "actuation", "ActuatorState": "actuation", "Actuation": "actuation",
    "reflected_inertia": "actuation", "motor": "actuation", "MOTOR": "actuation",
    "D_MAX": "margins", "K_MAX": "margins", "GAIN_RTOL": "margins", "GAIN_ATOL": "margins", "zoh": "margins",
    "with_motor_lag": "margins", "feedback_gains": "margins", "closed_loop": "margins", "sampled_loop": "margins",
    "SampledPlant": "margins", "sampled_plant": "margins",
    "spectral_radius": "margins", "delay_margin": "margins", "GainMargin": "margins", "gain_margin": "margins",
    "Margins": "margins",
    "T_MOTION_END": "metrics", "motion_mask": "metrics", "rmse": "metrics", "mae": "metrics",
    "peak_abs_error": "metrics", "rmse_total": "metrics", "StepInfo": "metrics", "step_info": "metrics",
    "effort": "metrics", "peak_torque": "metrics", "composite_index": "metrics", "TrackingMetrics": "metrics",
    "tracking_metrics": "metrics",
    "SEAT_OFF_RISE_M": "outcomes", "base_of_support": "outcomes", "from_rollout": "outcomes",
    "OUTCOME_COLUMNS": "outcomes", "table_rows": "outcomes",
    "Trajectory": "rollout", "Rollout": "rollout", "Loop": "rollout", "IDEAL_LOOP": "rollout",
    "LoopParams": "rollout", "LoopCarry": "rollout", "rollout_closed_loop": "rollout", "composite_cost": "rollout",
    "SensorParams": "sensing", "SensorState": "sensing", "Sensing": "sensing", "quantize": "sensing",
    "encoder": "sensing", "ENCODER": "sensing",
    "check_fraction": "wearer", "wearer_torque": "wearer", "exo_linearization": "wearer",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
