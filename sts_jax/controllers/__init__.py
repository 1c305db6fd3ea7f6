"""Control laws (PID, LQR, Hybrid, TVLQR, TVLQR-Hybrid, phase-scheduled Hybrid) as pure functions over pytrees,
their registry, the paper's presets, and LQR design (``jax.jacfwd`` linearisation, differentiable Riccati solves).

``base``: the Controller protocol, the Observation, saturation and anti-windup; ``pid_lqr``: PID, LQR, Hybrid;
``tvlqr``, ``phase_hybrid``: the other laws and TVLQR's design; ``registry``: every law by name.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "base": "", "linearize": "", "phase_hybrid": "", "pid_lqr": "", "presets": "", "registry": "", "riccati": "",
    "tvlqr": "",
    "Observation": "base", "Controller": "base", "PIDState": "base", "saturate": "base",
    "saturate_and_integrate": "base",
    "Linearization": "linearize", "continuous_dynamics": "linearize", "holding_torque": "linearize",
    "inverse_dynamics": "linearize", "joint_inertia": "linearize", "lqr_weights": "linearize",
    "design_lqr": "linearize", "SampledPDStability": "linearize", "sampled_pd_stability": "linearize",
    "PhaseHybridParams": "phase_hybrid", "alpha_at": "phase_hybrid", "from_hybrid": "phase_hybrid",
    "with_logits": "phase_hybrid",
    "PIDParams": "pid_lqr", "LQRParams": "pid_lqr", "HybridParams": "pid_lqr", "pid": "pid_lqr", "lqr": "pid_lqr",
    "hybrid": "pid_lqr", "blend": "pid_lqr", "check_pid": "pid_lqr",
    "per_joint": "presets", "paper_pid": "presets", "paper_lqr_weights": "presets",
    "Entry": "registry", "CONTROLLERS": "registry", "CONTROLLER_NAMES": "registry", "register": "registry",
    "names": "registry", "entry": "registry", "get": "registry",
    "is_hurwitz": "riccati", "lqr_gain": "riccati", "solve_continuous_are": "riccati",
    "FINAL_COSTS": "tvlqr", "TVLQRParams": "tvlqr", "TVLQRHybridParams": "tvlqr", "TVLQRDesign": "tvlqr",
    "tvlqr_hybrid": "tvlqr", "constant": "tvlqr", "feedforward": "tvlqr", "linearize_along": "tvlqr",
    "riccati_backward": "tvlqr", "gains": "tvlqr", "final_cost": "tvlqr", "design_from": "tvlqr",
    "design_full": "tvlqr", "design": "tvlqr",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
