"""``sts-jax`` / ``python -m sts_jax``: one command for the package's command lines.

``sts-jax <subcommand> [flags]`` forwards the flags to that subcommand's own ``main``, so ``sts-jax tune
--quick`` is ``python -m sts_jax.tune --quick`` (which keeps working, as do the other ``python -m`` forms).
``sts-jax --help`` lists the subcommands, ``sts-jax <subcommand> --help`` shows its flags. The subcommand's
module is imported only once chosen, so ``tune`` can still pick MuJoCo's rendering backend before MuJoCo loads.

Exit status: the subcommand's own; 2 for a missing or unknown subcommand.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

# subcommand -> (module whose ``main(argv)`` it runs, one line of help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "tune": ("sts_jax.tune", "run the main job, or one study with --config (python -m sts_jax.tune)"),
    "view": ("sts_jax.view", "replay a study's rollout in MuJoCo's viewer or to a GIF (python -m sts_jax.view)"),
    "bench": ("sts_jax.bench.cli", "speed, compile times and memory of the closed loop (python -m sts_jax.bench)"),
    "bench-gpu": ("sts_jax.bench.gpu", "the GPU measurement as one command (python -m sts_jax.bench.gpu)"),
    "bench-scaling": ("sts_jax.bench.scaling", "scaling over devices (python -m sts_jax.bench.scaling)"),
    "bench-contact-population": (
        "sts_jax.bench.contact_population",
        "the contact_robust laws on a large held-out population (python -m sts_jax.bench.contact_population)",
    ),
    "bench-per-wearer": (
        "sts_jax.bench.per_wearer",
        "per-wearer design against one law for all on held-out wearers (python -m sts_jax.bench.per_wearer)",
    ),
    "bench-c-law": ("sts_jax.bench.c_law", "the exported laws' C time per sample (python -m sts_jax.bench.c_law)"),
    "export-c": ("sts_jax.export.c_source", "a study's export as C99 source (python -m sts_jax.export.c_source)"),
    "export-lqg-c": ("sts_jax.export.lqg_c", "the contact LQG as C99 source (python -m sts_jax.export.lqg_c)"),
    "export-ros2": (
        "sts_jax.export.ros2",
        "a study's export as ros2_control parameters (python -m sts_jax.export.ros2)",
    ),
    "sil": ("sts_jax.export.sil", "software in the loop at 1 kHz against native MuJoCo (python -m sts_jax.export.sil)"),
    "mjcf-build": ("sts_jax.plant.mjcf_build", "write the package's MJCF models (python -m sts_jax.plant.mjcf_build)"),
    "reference-generate": (
        "sts_jax.reference.generate",
        "solve the OpenSim Moco reference (python -m sts_jax.reference.generate; the opensim extra)",
    ),
}


def usage() -> str:
    """The ``--help`` text: the usage line and one line per subcommand."""
    width = max(len(name) for name in SUBCOMMANDS)
    lines = [
        "usage: sts-jax <subcommand> [flags]   (or: python -m sts_jax <subcommand> [flags])",
        "",
        "Differentiable simulation and auto-tuning of sit-to-stand exoskeleton controllers.",
        "",
        "subcommands:",
        *(f"  {name:<{width}}  {text}" for name, (_, text) in SUBCOMMANDS.items()),
        "",
        "sts-jax <subcommand> --help shows that subcommand's flags.",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the subcommand named by ``argv[0]`` with the rest of ``argv``.

    Args:
        argv: The arguments (``None``: ``sys.argv[1:]``).

    Returns:
        The subcommand's exit status; 0 for ``--help``; 2 for a missing or unknown subcommand.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print(usage(), file=sys.stderr)
        return 2
    if args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"sts-jax: unknown subcommand {name!r}; choose from {', '.join(SUBCOMMANDS)}", file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    sys.argv[0] = f"sts-jax {name}"  # argparse's default prog: the subcommand's usage line names the command typed
    status = module.main(rest)
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
