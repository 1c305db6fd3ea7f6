"""The small problem the CLI tests run (the planar backend, whose dynamics equal MJX's to ~1e-10, a shorter
motion and hold, a few ensemble members): what is under test there is each study's pipeline, not the backend
or the numbers. One definition for tests/test_tune.py and tests/test_experiments_cli.py."""

from pathlib import Path

REFERENCE = Path(__file__).resolve().parents[1] / "sts_jax" / "reference" / "data" / "default.csv"
"""The shipped reference as a file, so that it can be resampled."""

QUICK_MEMBERS = 4
"""[ensemble] size of these runs."""

SMALL_JOB = [
    "--backend",
    "planar",
    "--set",
    f"scenario.reference='{REFERENCE}'",
    "--set",
    "scenario.motion_duration_s=1.5",  # the rise in 1.5 s instead of its 3 s
    "--set",
    "scenario.hold_s=0.25",
    "--set",
    f"ensemble.size={QUICK_MEMBERS}",
]
"""``python -m sts_jax.tune`` arguments of the small problem."""
