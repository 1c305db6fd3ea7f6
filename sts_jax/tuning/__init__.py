"""Tuners: one compiled, vmapped batch of rollouts per (simulator, controller, loop) (``evaluator``), grids and
gradient descent, the full-gain space and its searches, wearer populations and risk measures.
"""

from sts_jax._exports import lazy

_EXPORTS = {
    "evaluator": "", "gain_space": "", "population": "", "risk": "", "robust_descent": "", "search": "",
    "ProgressFn": "evaluator", "no_progress": "evaluator", "Costs": "evaluator", "batch_sharding": "evaluator",
    "Static": "evaluator", "Case": "evaluator", "rollout_case": "evaluator", "Evaluator": "evaluator",
    "stack": "evaluator",
    "as_hybrid": "evaluator", "broadcast": "evaluator", "grid_search": "evaluator", "PIDSearch": "evaluator",
    "tune_pid": "evaluator", "hybrid_pid_part": "evaluator", "lqr_weights_by_rule": "evaluator",
    "tune_lqr_scale": "evaluator", "alpha_grid_search": "evaluator", "GDPath": "evaluator",
    "make_optimizer": "evaluator", "FORWARD_MODE_MAX_PARAMS": "evaluator", "gradient_mode": "evaluator",
    "value_and_grad_fn": "evaluator", "gradient_descent": "evaluator", "alpha_gradient_descent": "evaluator",
    "alpha_star_vs_weight_ratio": "evaluator", "alpha_band": "evaluator",
    "GROUPS": "gain_space", "GainBase": "gain_space", "make_base": "gain_space", "initial_theta": "gain_space",
    "n_params": "gain_space", "multiplier": "gain_space", "to_params": "gain_space", "describe": "gain_space",
    "Population": "population", "members": "population", "sample": "population", "wearer_torques": "population",
    "Members": "population", "batch": "population", "cases": "population", "table": "population",
    "RISKS": "risk", "check_level": "risk", "cvar": "risk", "one_hot": "risk", "mixture": "risk",
    "quantiles": "risk",
    "PopulationCosts": "robust_descent", "population_costs": "robust_descent", "Objective": "robust_descent",
    "RobustPath": "robust_descent", "tune": "robust_descent", "member_cases": "robust_descent",
    "Theta": "search", "BatchFitness": "search", "Search": "search", "batch_objective": "search",
    "ranking_fitness": "search", "cmaes_minimize": "search", "start_points": "search", "tune_gradient": "search",
    "tune_cmaes": "search", "tune_alpha": "search", "adam_minimize": "search", "at_log_bound": "search",
    "bound_use": "search",
}
__getattr__, __dir__ = lazy(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
