"""sts_jax: differentiable simulation and auto-tuning of sit-to-stand exoskeleton controllers."""

__version__ = "0.1.0"
