"""Control laws (PID, LQR, Hybrid, TVLQR, TVLQR-Hybrid, phase-scheduled Hybrid) as pure functions over pytrees,
the paper's presets, and LQR design (``jax.jacfwd`` linearisation, differentiable continuous and discrete Riccati
solves, zero-order-hold discretisation, discrete TVLQR).
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "base": "", "discrete": "", "linearize": "", "phase_hybrid": "", "pid_lqr": "", "presets": "", "registry": "",
    "riccati": "", "tvlqr": "",
    "Observation": "base", "Controller": "base", "PIDState": "base", "saturate": "base",
    "saturate_and_integrate": "base",
    "DISCRETE_FINAL_COSTS": "discrete", "design_dlqr": "discrete", "design_dtvlqr_from": "discrete",
    "riccati_recursion": "discrete", "zoh": "discrete",
    "Linearization": "linearize", "continuous_dynamics": "linearize", "holding_torque": "linearize",
    "inverse_dynamics": "linearize", "joint_inertia": "linearize", "lqr_weights": "linearize",
    "design_lqr": "linearize", "SampledPDStability": "linearize", "sampled_pd_stability": "linearize",
    "PhaseHybridParams": "phase_hybrid", "alpha_at": "phase_hybrid", "from_hybrid": "phase_hybrid",
    "with_logits": "phase_hybrid",
    "HybridParams": "pid_lqr", "LQRParams": "pid_lqr", "PIDParams": "pid_lqr", "blend": "pid_lqr",
    "check_pid": "pid_lqr", "hybrid": "pid_lqr", "lqr": "pid_lqr", "pid": "pid_lqr",
    "per_joint": "presets", "paper_pid": "presets", "paper_lqr_weights": "presets",
    "Factory": "registry", "Entry": "registry", "CONTROLLERS": "registry", "register": "registry",
    "names": "registry", "entry": "registry", "get": "registry", "CONTROLLER_NAMES": "registry",
    "dlqr_gain": "riccati", "is_hurwitz": "riccati", "is_schur": "riccati", "lqr_gain": "riccati",
    "solve_continuous_are": "riccati", "solve_discrete_are": "riccati",
    "FINAL_COSTS": "tvlqr", "TVLQRParams": "tvlqr", "TVLQRHybridParams": "tvlqr", "TVLQRDesign": "tvlqr",
    "tvlqr_hybrid": "tvlqr", "constant": "tvlqr", "feedforward": "tvlqr", "linearize_along": "tvlqr",
    "riccati_backward": "tvlqr", "gains": "tvlqr", "final_cost": "tvlqr", "design_from": "tvlqr",
    "design_full": "tvlqr", "design": "tvlqr",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
