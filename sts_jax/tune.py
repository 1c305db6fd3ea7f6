"""The main job: ``python -m sts_jax.tune [--config FILE] [--set KEY=VALUE] [--out DIR] [--quick] [--seed N]``.

Without ``--config`` it runs the default job: the ``paper`` protocol and the ``retuned`` study side by side
(:func:`sts_jax.job.run_default`); with ``--config`` one study, the realism study for a config with a
``[realism]`` section, or a research experiment for a config with ``[experiment] kind``
(:mod:`sts_jax.studies`: ``tuning/full_gain.toml``, ``cmaes.toml``, ``robust.toml``, ``tvlqr.toml``,
``phase_alpha.toml``, ``wearer_effort.toml``). ``--set section.key=value`` (repeatable) overrides one key
of every config the run reads, validated exactly as the file's own value
(:func:`sts_jax.config.loader.with_overrides`). The CLI only parses arguments, checks everything it can
before the first rollout (configs, model files, references, the output folder: :func:`sts_jax.job.preflight`),
calls the library, shows progress and prints the headline numbers.

JAX's persistent compilation cache is on (``~/.cache/sts_jax/jax``; ``STS_JAX_CACHE=0`` switches it off:
:mod:`sts_jax.compile_cache`). Every alpha study writes ``rollouts.gif`` where MuJoCo can render offscreen
(:mod:`sts_jax.report.video`); ``--no-video`` (or ``STS_JAX_VIDEO=0``) skips it, and the summary says so.

Exit status: 0 done; 1 the run finished but a tuned controller diverged, or an experiment reports a failure
(results are written and say so);
2 bad input (one line naming the file, key or line), or another run is writing into the same ``--out``;
130 interrupted (Ctrl-C), 143 terminated (SIGTERM): the previous results are untouched, or, where the signal
came after the swap, the new ones are complete.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes.util
import errno
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sts_jax.config import loader as config_mod
from sts_jax.conventions import BACKENDS

if TYPE_CHECKING:
    from sts_jax.tuning.evaluator import ProgressFn


def _parser() -> argparse.ArgumentParser:
    first = (__doc__ or "").splitlines()[0].replace("``", "")
    parser = argparse.ArgumentParser(
        prog="python -m sts_jax.tune",
        description=first,
        epilog="shipped configs (--config NAME): " + ", ".join(_shipped()),
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        help="a TOML config to run alone, a path or a shipped config's name (e.g. robust); "
        "default: the paper and retuned studies side by side",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config key (repeatable), validated like the file's own; VALUE is a TOML value and a "
        "bare word a string: --set alpha_grid.step=0.05 --set 'gradient.starts=[0.3, 0.7]' --set scenario.model=exo. "
        "It applies to every config the run reads (both default studies, a realism config's studies); "
        "--seed and --backend are applied after it",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: results/ for the default job, results/<name>/ for --config)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="coarse grids and few gradient steps (config.QUICK, applied after validation)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="override scenario.backend: mjx (MuJoCo MJX, the reference) or planar (closed form)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=None,
        help="override run.seed: it seeds the sensing noise (ideal sensing draws none)",
    )
    parser.add_argument(
        "--no-video",
        action="store_true",
        help="skip the rollout videos (rollouts.gif) of the alpha studies; the same as STS_JAX_VIDEO=0",
    )
    parser.add_argument(
        "--list-controllers",
        action="store_true",
        help="print the registered control laws (sts_jax.controllers.registry) and exit",
    )
    return parser


def _list_controllers() -> None:
    from sts_jax.controllers import registry  # light: names and descriptions only, no JAX

    width = max(map(len, registry.names()))
    for name, e in registry.CONTROLLERS.items():
        print(f"{name:{width}s}  {'paper  ' if e.paper else '       '}{e.description}")


class _Terminated(BaseException):
    """SIGTERM, raised like KeyboardInterrupt so the run stops the same way."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise _Terminated


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.list_controllers:
        _list_controllers()
        return 0
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    video_switch = os.environ.get(_VIDEO_ENV)
    if args.no_video:
        os.environ[_VIDEO_ENV] = "0"  # read where each study renders its video (sts_jax.report.video)
    try:
        return _run(args)
    except (KeyboardInterrupt, _Terminated) as e:
        from sts_jax.report import write

        code = 143 if isinstance(e, _Terminated) else 130
        what = "terminated" if code == 143 else "interrupted"
        if _OUT_DIR and write.written_by(Path(_OUT_DIR[0]), os.getpid()):
            print(f"{what}: after the results were complete; {_OUT_DIR[0]} holds this run", file=sys.stderr)
        else:
            print(f"{what}: previous results are untouched", file=sys.stderr)
        return code
    finally:
        signal.signal(signal.SIGTERM, previous)
        _OUT_DIR.clear()
        if args.no_video:  # this run's switch only: the caller's environment as it was
            if video_switch is None:
                os.environ.pop(_VIDEO_ENV, None)
            else:
                os.environ[_VIDEO_ENV] = video_switch


def _sets_nothing(path: Path) -> bool:
    import tomllib

    try:
        return not tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False  # the loader says what is wrong with it


_VIDEO_ENV = "STS_JAX_VIDEO"
"""Switches the studies' videos off when 0 (``sts_jax.report.video.ENV_SWITCH``; not imported here, so the CLI
parses its arguments before anything imports MuJoCo)."""

_OUT_DIR: list[Path] = []
"""The output folder of the run in progress (for the interrupt message)."""


def _shipped() -> list[str]:
    return sorted(p.stem for p in config_mod.config_dir().glob("*.toml"))


def _exists(path: Path, kind: str = "any") -> bool:
    """``path.exists()`` (``kind="file"``: ``is_file()``), False where the system refuses even to look (a name
    too long, say): the config loader then says what is wrong with it."""
    try:
        return path.is_file() if kind == "file" else path.exists()
    except (OSError, ValueError):
        return False


def _resolve_config(path: Path) -> Path:
    """A config given by path, or the shipped config of that name (``robust`` or ``robust.toml``)."""
    if _exists(path) or path.parent != Path("."):
        return path
    shipped = config_mod.config_dir() / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    if not _exists(shipped, "file"):
        return path
    try:  # run from the checkout, a shipped config is recorded as tuning/<name>.toml, not this machine's path
        return shipped.relative_to(Path.cwd())
    except ValueError:
        return shipped


def _error(message: object) -> int:
    """Print ``error: message`` as one line (a control character or line break in a path is escaped, not
    written) on stderr; return the exit status of bad input, 2."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(message))
    print(f"error: {text}", file=sys.stderr)
    return 2


def _run(args: argparse.Namespace) -> int:
    try:
        cfg = None
        overrides = [config_mod.parse_override(text) for text in args.overrides]  # keys checked before any work
        if args.seed is not None:
            config_mod.with_seed(config_mod.Config(), args.seed)  # checks it before any work
        if args.config is not None:
            args.config = _resolve_config(args.config)
            if _exists(args.config, "file") and not overrides and _sets_nothing(args.config):
                print(
                    f"note: {args.config} sets no key: running the built-in defaults (those of tuning/retuned.toml)",
                    file=sys.stderr,
                )
            cfg = config_mod.load(args.config, quick=args.quick)
            cfg = config_mod.with_seed(config_mod.with_overrides(cfg, overrides, args.quick), args.seed, args.backend)
    except config_mod.ConfigError as e:
        return _error(e)
    # MuJoCo picks its GL backend when first imported: on a headless machine with EGL, ask for it so the
    # posture figure and the rollout videos are rendered by MuJoCo itself (a stick figure is drawn either way).
    if "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules and ctypes.util.find_library("EGL"):
        os.environ["MUJOCO_GL"] = "egl"
    from sts_jax import environment

    try:
        environment.check_mujoco_gl()
        environment.check_jax_platforms()
    except environment.EnvironmentFault as e:
        return _error(e)
    import jax

    from sts_jax import compile_cache
    from sts_jax.tuning import distributed

    try:  # STS_JAX_COORDINATOR, ... (or STS_JAX_DISTRIBUTED=1): one of the processes of a multi-process run
        multi = distributed.initialize(shutdown_timeout_seconds=_SHUTDOWN_TIMEOUT_S)
    except ValueError as e:
        return _error(e)
    jax.config.update("jax_enable_x64", (cfg.scenario.precision if cfg else "float64") == "float64")
    # float32 matrix products in full float32 on a GPU too (JAX's default there rounds their inputs to
    # TF32, 10-bit mantissas; on the CPU this changes nothing)
    jax.config.update("jax_default_matmul_precision", "highest")
    compile_cache.enable()
    from sts_jax import job, studies  # the heavy stages, after the argument checks
    from sts_jax.report.write import OutputBusy

    if cfg is None:
        out_dir = args.out or Path("results")
    else:
        out_dir = args.out or Path("results") / cfg.scenario.name
    kind = studies.kind_of(cfg)
    label = None if args.config is None else (_label(args.config) if kind == "alpha" else args.config)
    if multi:
        return _run_processes(args, cfg, overrides, out_dir, kind, label)
    _OUT_DIR[:] = [out_dir]
    try:
        plan = job.preflight(
            cfg, args.config, out_dir, quick=args.quick, seed=args.seed, backend=args.backend, overrides=overrides
        )
    except job.InputError as e:
        return _error(e)

    progress = _tqdm_progress()
    t0 = time.perf_counter()
    try:
        out = job.run(cfg, label, out_dir, progress, quick=args.quick, plan=plan)
    except OutputBusy as e:
        return _error(e)
    except OSError as e:  # the disk filled, or the folder went away, while the results were written
        if e.errno not in _WRITE_ERRNOS:
            raise
        print(
            f"error: writing the results to {out_dir}: {e.strerror or e}; nothing of this run was kept "
            f"(the results already there are as they were)",
            file=sys.stderr,
        )
        return 1
    return _report(out, kind, out_dir, t0)


_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.ENOENT, errno.EIO})
"""Errors of writing the results that end the run in one line (exit 1) instead of a traceback."""


_SHUTDOWN_TIMEOUT_S = 3600
"""How long the processes of a multi-process run wait for each other at exit (JAX's shutdown barrier, 300 s by
default): the others are done when the rollouts are, process 0 only once it has written the results."""


def _run_processes(
    args: argparse.Namespace, cfg: Any, overrides: list[Any], out_dir: Path, kind: str, label: Any
) -> int:
    """One process of a multi-process run (``jax.distributed``). Every process checks its input and computes the
    whole run, its batches split over every process's devices; process 0 alone takes the output folder's lock,
    writes the results and prints them; the others exit 0 once computed.

    Every process must run the same computations, so where any one refuses its input (the preflight, or the
    output folder busy for process 0) every one stops before the first rollout, with status 2.
    """
    import tempfile

    import jax

    from sts_jax import job, studies
    from sts_jax.report import write
    from sts_jax.tuning import distributed
    from sts_jax.tuning.evaluator import no_progress

    primary = distributed.is_primary()
    with contextlib.ExitStack() as stack:
        refused: Exception | None = None
        try:
            # The others never touch the output folder: their preflight checks a scratch one.
            scratch = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="sts_jax-")))
            plan = job.preflight(
                cfg,
                args.config,
                out_dir if primary else scratch / "out",
                quick=args.quick,
                seed=args.seed,
                backend=args.backend,
                overrides=overrides,
            )
            if primary:
                _OUT_DIR[:] = [out_dir]
                stack.enter_context(write.locked(out_dir))  # held to the end of the write, as job.run holds it
        except (job.InputError, write.OutputBusy) as e:
            refused = e
        if distributed.any_process(refused is not None):
            if refused is not None:
                return _error(f"process {jax.process_index()} of {jax.process_count()}: {refused}")
            if primary:
                return _error("another process of this run refused its input (its error says why); nothing ran")
            return 2
        t0 = time.perf_counter()
        out = studies.run(cfg, label, _tqdm_progress() if primary else no_progress, args.quick, plan)
        if not primary:
            return 0
        write.write_run(out_dir, out.summary, out.files, lock=False)
    return _report(out, kind, out_dir, t0)


def _report(out: Any, kind: str, out_dir: Path, t0: float) -> int:
    """Print a finished run's headline numbers and what failed; the exit status (0, or 1 where a study failed)."""
    from sts_jax import job
    from sts_jax.controllers.registry import CONTROLLER_NAMES
    from sts_jax.studies.alpha_report import alpha_text as _alpha

    s = out.summary
    if kind == "default":
        for name, st in out.parts.items():
            _print_study(name, st, CONTROLLER_NAMES)
    elif kind == "alpha":
        _print_study(s["study"], s, CONTROLLER_NAMES)
    elif kind == "realism":
        for name, st in s["studies"].items():
            for run in ("ideal", "realistic"):
                h = st[run]
                print(
                    f"[{name} {run}] alpha* grid = {_alpha(h['alpha_star_grid'], 2)}; GD = "
                    + ", ".join(f"{x:.3f}" for x in h["alpha_star_gd"])
                    + "   "
                    + "   ".join(f"J {n} = {h['controllers'][n]['J']:.4g}" for n in CONTROLLER_NAMES)
                )
    else:
        for line in s.get("headline", []):
            print(f"[{s['study']}] {line}")
    print(f"wrote {out_dir}/ in {time.perf_counter() - t0:.0f} s")
    failed = job.failures(out)
    for line in failed:
        print(f"failed: {line}", file=sys.stderr)
    return 1 if failed else 0


def _tqdm_progress() -> ProgressFn:
    """A progress bar per stage on stderr (tqdm); a search's best J so far is shown beside its bar."""
    from tqdm.auto import tqdm

    bars: dict[str, Any] = {}

    def progress(stage: str, done: int, total: int, best_J: float | None = None) -> None:
        bar = bars.get(stage)
        if bar is None:
            unit = "step" if stage.startswith("gradient") else "generation" if "search" in stage else "rollout"
            bar = bars[stage] = tqdm(
                total=total, desc=stage, unit=unit, leave=True, file=sys.stderr, dynamic_ncols=True
            )
        if best_J is not None:
            bar.set_postfix_str(_best_J_text(best_J), refresh=False)  # drawn by the update below
        bar.update(done - bar.n)
        if done >= total:
            bar.close()
            del bars[stage]  # the next study's stage of the same name gets a bar of its own

    return progress


def _best_J_text(best_J: float) -> str:
    """What a bar shows of a search's best objective so far: ``best J 0.2398``, or that every candidate fell."""
    return f"best J {best_J:.4g}" if math.isfinite(best_J) else "best J inf (every candidate so far fell)"


def _label(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _print_study(name: str, s: dict[str, Any], controller_names) -> None:
    from sts_jax.conventions import JOINT_TYPES, JOINTS
    from sts_jax.studies.alpha_report import alpha_text as _alpha

    a = s["alpha"]
    print(
        f"[{name}] alpha* grid = {_alpha(a['alpha_star_grid'], 3)}; GD = "
        + ", ".join(f"{x:.3f}" for x in a["alpha_star_gd"])
    )
    sides = s.get("sides") or {}
    for ctrl in controller_names:
        c = s["controllers"][ctrl]
        J = (
            f"{c['J']:.4g}"
            if c["J"] is not None and math.isfinite(c["J"])
            else "inf (invalid parameters)"
            if c.get("invalid")
            else "inf (diverged)"
        )
        if sides.get("differ"):  # asymmetric: each side, never the right one for both
            rm = " ".join(
                f"{side} " + " / ".join(f"{c['joints'][f'{jt}_{s_}']['rmse_deg']:.2f}" for jt in JOINT_TYPES)
                for side, s_ in (("right", "r"), ("left", "l"))
            )
            print(f"[{name}] {ctrl:7s} RMSE hip/knee/ankle (deg): {rm}   J = {J}")
        else:
            rm_r = [c["joints"][j]["rmse_deg"] for j in JOINTS[: len(JOINT_TYPES)]]
            print(
                f"[{name}] {ctrl:7s} RMSE hip/knee/ankle (deg): {rm_r[0]:.2f} / {rm_r[1]:.2f} / {rm_r[2]:.2f}   J = {J}"
            )
    if sides.get("differ"):
        why = "the reference is asymmetric" if not sides["reference_symmetric"] else "the results differ"
        print(f"[{name}] the right and left sides differ ({why}): RMSE given per side")
    ens = s.get("ensemble")
    if ens:
        level = ens["cvar_level"]
        print(
            f"[{name}] held-out ensemble ({ens['test']['members']} members): alpha* = "
            f"{ens['alpha_star_ensemble']:.2f} (nominal {_alpha(a['alpha_star_grid'], 2)}); "
            f"stand rate, CVaR_{level:g} J: "
            + "; ".join(_ensemble_cell(n, r, level) for n, r in ens["test_results"].items())
        )


def _ensemble_cell(name: str, r: dict[str, Any], level: float) -> str:
    """``name stand-rate, CVaR J`` of one controller on the test ensemble (its invalid members apart)."""
    stand = "n/a" if r["stand_rate"] is None else f"{r['stand_rate']:.0%}"
    J = r["J"][f"cvar_{level:g}"]
    cell = f"{name} {stand}, {'n/a' if J is None else format(J, '.4g')}"
    return cell + (f" ({r['invalid']} invalid)" if r.get("invalid") else "")


if __name__ == "__main__":
    sys.exit(main())
