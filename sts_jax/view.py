"""Replay a study's rollouts: ``python -m sts_jax.view RESULTS_DIR [--controller NAME] [--speed X] [--gif PATH]``.

``RESULTS_DIR`` is one study's results folder (``results/paper``, ``results/retuned``, ``results/paper_exo``):
its ``rollouts/<controller>.csv`` (or ``.sto``) tables are read (:mod:`sts_jax.report.replay` says what they
may look like) and its plant is taken from ``summary.json`` (``--model`` overrides it).

* With a display: MuJoCo's own viewer (``mujoco.viewer.launch_passive``) opens the model at its ``seated``
  keyframe and plays one controller (``--controller``, default Hybrid) in real time (``--speed``) with the
  reference as a translucent ghost, looping until the window is closed. On macOS run it with ``mjpython``.
* Without one (no ``DISPLAY`` or ``WAYLAND_DISPLAY`` on Linux), or with ``--gif PATH``: it renders the rollout
  offscreen with MuJoCo (EGL or OSMesa) and writes a GIF (``.mp4`` with the ``video`` extra) instead, every
  controller side by side unless ``--controller`` names one, by default ``<study>_<controller or all>.gif`` in
  the current folder, and prints the path. Where no rollout tables are there but the study's own
  ``rollouts.gif`` is, it prints that path.

The reference ghost: the tables' reference columns (``q_ref_*``), else a ``rollouts/reference.csv`` table, else
the shipped reference where ``summary.json`` says the study ran on it with the same motion duration.

Exit status: 0 shown or written; 1 nothing could be shown or rendered here (one line says why); 2 bad input
(a folder without rollouts, an unknown controller, an unreadable table).
"""

from __future__ import annotations

import argparse
import ctypes.util
import json
import os
import sys
from pathlib import Path
from typing import Any

DEFAULT_CONTROLLER = "Hybrid"
REFERENCE_TABLES = ("reference", "ref", "q_ref")
"""Names (any case) of a rollout table that holds the reference rather than a controller."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m sts_jax.view", description=(__doc__ or "").splitlines()[0].replace("``", "")
    )
    parser.add_argument("results_dir", type=Path, help="one study's results folder, e.g. results/paper")
    parser.add_argument(
        "--controller", default=None, help=f"the rollout to play (a table's name; default {DEFAULT_CONTROLLER})"
    )
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed, x real time (default 1)")
    parser.add_argument("--once", action="store_true", help="play once instead of looping")
    parser.add_argument("--model", default=None, help="plant (shipped name or MJCF path); default from summary.json")
    parser.add_argument(
        "--gif", type=Path, default=None, help="write this .gif (or .mp4) instead of opening the viewer"
    )
    return parser


def _fail(message: str, code: int) -> int:
    print(message, file=sys.stderr)
    return code


def _summary(results_dir: Path) -> dict[str, Any] | None:
    try:
        data = json.loads((results_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if not args.speed > 0:
        return _fail(f"error: --speed must be > 0, got {args.speed}", 2)
    from sts_jax import environment

    try:
        environment.check_mujoco_gl()
    except environment.EnvironmentFault as e:
        return _fail(f"error: {e}", 2)
    from sts_jax.report import replay, video
    from sts_jax.report.write import OutputError, check_file_writable

    if args.gif is not None:  # before any work: the video's format and folder
        if args.gif.suffix.lower() not in (".gif", ".mp4"):
            return _fail(
                f"error: --gif {args.gif}: a video is written as .gif or .mp4, not {args.gif.suffix or 'no suffix'!r}",
                2,
            )
        try:
            check_file_writable(args.gif, "--gif")
        except OutputError as e:
            return _fail(f"error: {e}", 2)
    results = args.results_dir
    if not results.is_dir():
        return _fail(f"error: {results}: not a folder (give one study's results, e.g. results/paper)", 2)
    headless = not video.has_display()
    to_file = args.gif is not None or headless
    tables = replay.find_rollouts(results)
    # A table of the reference itself (rollouts/reference.csv) is the ghost, not a controller.
    ref_tables = [tables.pop(n) for n in list(tables) if n.lower() in REFERENCE_TABLES]
    if not tables:
        studies = sorted(p for p in results.iterdir() if p.is_dir() and replay.find_rollouts(p))
        if studies:
            listed = ", ".join(str(p) for p in studies)
            return _fail(f"error: {results}: no {replay.ROLLOUT_DIR}/ here; choose a study folder: {listed}", 2)
        gif = results / "rollouts.gif"
        if to_file and args.gif is None and gif.is_file():
            print(f"no display: not opening the viewer; this study's video is {gif}")
            return 0
        return _fail(
            f"error: {results}: no {replay.ROLLOUT_DIR}/<controller>.csv or .sto to replay ({_why_none(results)})", 2
        )
    names = {n.lower(): n for n in tables}
    chosen = args.controller
    if chosen is not None and chosen.lower() not in names:
        return _fail(f"error: --controller {chosen}: no such rollout in {results}; there are {', '.join(tables)}", 2)
    if not to_file and chosen is None:
        chosen = names.get(DEFAULT_CONTROLLER.lower(), next(iter(tables)))
    picked = [names[chosen.lower()]] if chosen is not None else list(tables)
    try:
        read = [replay.read_rollout(tables[n], n) for n in picked]
    except replay.RolloutFileError as e:
        return _fail(f"error: {e}", 2)
    clips = [c for c, _ in read]
    reference = next((r for _, r in read if r is not None), None)
    if reference is None and ref_tables:
        try:
            reference = replay.read_rollout(ref_tables[0], "reference")[0]
        except replay.RolloutFileError as e:
            return _fail(f"error: {e}", 2)

    # MuJoCo picks its GL backend when first imported: headless, ask for EGL so it can render offscreen.
    if to_file and "MUJOCO_GL" not in os.environ and "mujoco" not in sys.modules and ctypes.util.find_library("EGL"):
        os.environ["MUJOCO_GL"] = "egl"
    from sts_jax.plant import model

    try:
        plant = model.load(args.model or replay.study_model(_summary(results)))
    except (ValueError, FileNotFoundError) as e:
        return _fail(f"error: --model: {' '.join(str(e).split())}", 2)
    except Exception as e:  # MuJoCo's XML parser raises plain exceptions for broken files
        return _fail(f"error: --model: cannot load it: {' '.join(str(e).split())}", 2)
    if reference is None:
        reference = _shipped_reference(_summary(results), clips[0])

    if not to_file:
        replay.replay(plant.mj_model, plant.joints, clips[0], reference, args.speed, loop=not args.once)
        return 0
    reason = video.unavailable()
    if reason is not None:
        why = "no display to open the viewer" if headless else "--gif"
        return _fail(f"error: {why}, and no offscreen rendering either: {reason}", 1)
    out = args.gif or Path(f"{results.resolve().name}_{picked[0] if chosen is not None else 'all'}.gif")
    try:
        fps = video.gif_fps(video.FPS) if out.suffix.lower() == ".gif" else video.FPS
        frames = video.render_frames(plant.mj_model, plant.joints, clips, reference, fps)
        video.write_video(out, frames, fps)
    except (ValueError, RuntimeError, OSError) as e:
        return _fail(f"error: {' '.join(str(e).split())}", 1)
    what = "no display: not opening the viewer; " if headless and args.gif is None else ""
    print(f"{what}wrote {out} ({', '.join(c.name for c in clips)}; reference ghost: {reference is not None})")
    return 0


def _why_none(results: Path) -> str:
    """Why a folder holds no rollouts: a study that writes none (its summary names it), benchmark results, or
    results written before rollouts were saved."""
    study = (_summary(results) or {}).get("study")
    if isinstance(study, str) and study:
        return f"its study, {study}, writes tables and figures, not rollouts; replay one that does, e.g. results/paper"
    if any(p.suffix == ".json" for p in results.iterdir()) and not (results / "summary.json").exists():
        return "these are benchmark results, not rollouts; replay a study folder, e.g. results/paper"
    return "results written before rollouts were saved: regenerate them with `python -m sts_jax.tune`"


def _shipped_reference(summary: dict[str, Any] | None, clip: Any) -> Any:
    """The shipped reference as the ghost where the study ran on it and its tables carry no reference."""
    scenario = (summary or {}).get("scenario") or {}
    if scenario.get("reference") != "default":
        return None
    import numpy as np

    from sts_jax import reference
    from sts_jax.report import video

    ref = reference.load()
    t = np.asarray(ref.t)
    same_motion = abs(float(scenario.get("t_motion_end_s", -1.0)) - float(ref.t_motion_end)) < 1e-6
    if not same_motion or t[-1] + 1e-9 < float(np.asarray(clip.t)[-1]):
        return None  # another duration or hold than the rollout's: no ghost rather than a wrong one
    return video.Clip("reference", t, np.asarray(ref.q))


if __name__ == "__main__":
    sys.exit(main())
