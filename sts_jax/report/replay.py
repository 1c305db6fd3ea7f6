"""Replaying a study's rollouts: read them back from a results folder, and show them in MuJoCo's own viewer.

Where the time series come from. A study writes each controller's rollout into its results folder as
``rollouts/<controller>.csv`` (or ``.sto``); :func:`find_rollouts` lists them and :func:`read_rollout` reads
one. Replaying what was written (rather than re-simulating the controller from ``summary.json``) shows exactly
the motion the study scored, needs no JAX compile, and does not depend on rebuilding every tuned gain, the
reference file of the machine that ran it and the loop's realism settings from the summary.

What :func:`read_rollout` accepts (tolerant, so that any simple table of angles over time works):

* CSV (``#`` comment lines allowed, comma or tab separated) or OpenSim ``.sto``/``.mot`` (a header up to
  ``endheader``);
* a time column named ``time``, ``t``, ``time_s`` or ``t_s`` (s);
* one angle column per joint: a name whose words (split at ``_``, ``/``, spaces, ...) include the joint type
  (``hip``, ``knee``, ``ankle``) and the side (``r``/``l`` or ``right``/``left``), such as ``q_hip_r``,
  ``hip_r_deg``, ``q_knee_l_rad`` or ``/jointset/hip_r/hip_flexion_r/value``; a column without a side serves
  both sides (a symmetric table); columns of velocities, accelerations, torques, commands or errors (a word
  such as ``qd``, ``vel``, ``speed``, ``acc``, ``tau``, ``torque``, ``u``, ``err``) are skipped, and columns
  with ``ref``, ``reference``, ``des`` or ``target`` among their words are the reference (the ghost);
* angles flexion/dorsiflexion positive (the package's convention), in degrees or radians: a ``deg``/``rad``
  word in the column name decides, else the ``.sto`` header's ``inDegrees``, else a ``#`` comment that names
  one unit (``# units: ... angles deg``), else the magnitude (a sit-to-stand starts ~90 deg flexed: values
  beyond 2 pi are degrees).

Anything else raises :class:`RolloutFileError` naming the file and the column.

:func:`replay` plays one clip in ``mujoco.viewer.launch_passive`` at the recorded speed (or ``speed`` times
it), the model first shown at its ``seated`` keyframe, the reference as a translucent ghost
(:func:`sts_jax.report.video.add_ghost` into the viewer's user scene). It needs a display.
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sts_jax.conventions import JOINT_TYPES, JOINTS
from sts_jax.report import video

if TYPE_CHECKING:
    import mujoco

    from sts_jax.plant.model import JointMap

ROLLOUT_DIR = "rollouts"
"""The sub-folder of a study's results that holds one table per controller."""
SUFFIXES = (".csv", ".sto", ".mot", ".txt")
"""Rollout table formats read (any case)."""
KEYFRAME = "seated"
"""The keyframe the viewer opens the model at."""

_TIME = ("time", "t", "time_s", "t_s")
_SIDES = {"r": ("r", "right"), "l": ("l", "left")}
_SKIP = frozenset(
    "qd dq qdot vel velocity velocities speed qdd ddq acc accel acceleration tau torque torques moment force u "
    "ctrl control cmd command err error power".split()
)
_REFERENCE = frozenset(("ref", "reference", "des", "desired", "target"))


class RolloutFileError(ValueError):
    """A rollout table that cannot be read as angles over time; the message names the file and the column."""


def find_rollouts(results_dir: str | Path) -> dict[str, Path]:
    """``{controller: file}`` of the rollout tables in ``results_dir/rollouts/`` (name = file stem), sorted by
    name; empty when there are none. Where one controller has several formats, CSV wins."""
    folder = Path(results_dir) / ROLLOUT_DIR
    if not folder.is_dir():
        return {}
    tables = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in SUFFIXES]
    found: dict[str, Path] = {}
    for p in sorted(tables, key=lambda p: (SUFFIXES.index(p.suffix.lower()), p.name)):
        found.setdefault(p.stem, p)
    return dict(sorted(found.items()))


def _words(column: str) -> list[str]:
    return [w for w in re.split(r"[^a-z0-9]+", column.lower()) if w]


def _read_table(path: Path) -> tuple[list[str], np.ndarray, list[str]]:
    """Column names, the numbers (rows x columns) and the header/comment lines of a CSV or .sto table."""
    try:
        lines = path.read_text(encoding="utf-8", errors="strict").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise RolloutFileError(f"{path}: cannot read it ({e})") from None
    header: list[str] = []
    if any(line.strip().lower() == "endheader" for line in lines):
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
        header, lines = lines[:end], lines[end + 1 :]
    header += [line for line in lines if line.lstrip().startswith("#")]
    body = [line for line in lines if line.strip() and not line.lstrip().startswith("#")]
    if len(body) < 3:
        raise RolloutFileError(f"{path}: needs a header row and at least two rows of numbers")
    sep = "," if "," in body[0] else None  # else tabs or spaces
    columns = [c.strip() for c in (body[0].split(sep) if sep else body[0].split())]
    rows = []
    for n, line in enumerate(body[1:], start=2):
        cells = line.split(sep) if sep else line.split()
        if len(cells) != len(columns):
            raise RolloutFileError(f"{path}: data row {n} has {len(cells)} values for {len(columns)} columns")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise RolloutFileError(f"{path}: data row {n} holds a value that is not a number") from None
    return columns, np.asarray(rows, float), header


def _unit(path: Path, words: list[str], header: list[str], values: np.ndarray) -> str:
    if "deg" in words or "degrees" in words:
        return "deg"
    if "rad" in words or "radians" in words:
        return "rad"
    for line in header:
        m = re.match(r"\s*indegrees\s*=\s*(\w+)", line.lower())
        if m:
            return "deg" if m.group(1) in ("yes", "true", "1") else "rad"
    comment = " ".join(line.lower() for line in header if line.lstrip().startswith("#"))
    has_deg, has_rad = bool(re.search(r"\bdeg", comment)), bool(re.search(r"\brad", comment))
    if has_deg != has_rad:
        return "deg" if has_deg else "rad"
    return "deg" if np.nanmax(np.abs(values)) > 2 * math.pi else "rad"


def _joint_columns(path: Path, columns: list[str], reference: bool) -> dict[str, int]:
    """``{canonical joint: column index}`` of the angle columns (the reference's, if ``reference``)."""
    out: dict[str, int] = {}
    for jt in JOINT_TYPES:
        per_side: dict[str, list[int]] = {"r": [], "l": [], "": []}
        for i, col in enumerate(columns):
            w = set(_words(col))
            if jt not in w or w & _SKIP or bool(w & _REFERENCE) != reference:
                continue
            sides = [s for s, names in _SIDES.items() if w & set(names)]
            per_side[sides[0] if len(sides) == 1 else ""].append(i)
        for side in _SIDES:
            hits = per_side[side] or per_side[""]
            if len(hits) > 1:
                names = ", ".join(repr(columns[i]) for i in hits)
                raise RolloutFileError(f"{path}: {names} all look like the {jt}_{side} angle; keep one")
            if hits:
                out[f"{jt}_{side}"] = hits[0]
    return out


def read_rollout(path: str | Path, name: str | None = None) -> tuple[video.Clip, video.Clip | None]:
    """One rollout table (see the module docstring) as a clip of angles in rad, and the reference in it, if any.

    Args:
        path: The table.
        name: The clip's name (default: the file's stem).

    Returns:
        ``(clip, reference)``: ``reference`` is None where the table has no reference columns.
    """
    path = Path(path)
    columns, data, header = _read_table(path)
    words = [_words(c) for c in columns]
    t_col = next((i for i, c in enumerate(columns) if "_".join(_words(c)) in _TIME), None)
    if t_col is None:
        raise RolloutFileError(f"{path}: no time column (one of {', '.join(_TIME)}); columns are {columns}")
    t = data[:, t_col]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise RolloutFileError(f"{path}: column {columns[t_col]!r} must increase at every row")

    def angles(reference: bool) -> np.ndarray | None:
        cols = _joint_columns(path, columns, reference)
        if not cols:
            return None
        missing = [j for j in JOINTS if j not in cols]
        if missing:
            raise RolloutFileError(f"{path}: no angle column for {', '.join(missing)}; columns are {columns}")
        q = np.empty((len(t), len(JOINTS)))
        for k, j in enumerate(JOINTS):
            i = cols[j]
            x = data[:, i]
            if not np.all(np.isfinite(x)):
                row = int(np.flatnonzero(~np.isfinite(x))[0]) + 2
                raise RolloutFileError(f"{path}: column {columns[i]!r} is not finite at data row {row}")
            q[:, k] = np.deg2rad(x) if _unit(path, words[i], header, x) == "deg" else x
        return q

    q = angles(False)
    if q is None:
        raise RolloutFileError(f"{path}: no joint-angle columns (such as q_hip_r, knee_l_deg); columns are {columns}")
    q_ref = angles(True)
    label = name or path.stem
    return video.Clip(label, t, q), None if q_ref is None else video.Clip("reference", t, q_ref)


def free_camera_like_side(cam: mujoco.MjvCamera) -> None:
    """Point a free (orbitable) camera like the shipped ``side`` camera: from the wearer's right, slightly above."""
    import mujoco

    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = (-0.08, 0.0, 0.86), 2.6, 90.0, -8.0


def replay(
    mj_model: mujoco.MjModel,
    joints: JointMap,
    clip: video.Clip,
    reference: video.Clip | None = None,
    speed: float = 1.0,
    loop: bool = True,
    launch: Callable[..., Any] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Play ``clip`` in MuJoCo's passive viewer until the window is closed (``loop``) or once; returns the
    number of frames shown.

    The model is shown at its ``seated`` keyframe for a second, then posed at the clip's angles in real time
    times ``speed``, the reference as a translucent ghost. ``launch`` (default ``mujoco.viewer.launch_passive``),
    ``clock`` and ``sleep`` are for tests.
    """
    import mujoco

    if launch is None:
        import mujoco.viewer

        launch = mujoco.viewer.launch_passive
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    m = mj_model
    d, ghost = mujoco.MjData(m), mujoco.MjData(m)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, KEYFRAME)
    if key >= 0:
        mujoco.mj_resetDataKeyframe(m, d, key)
    mujoco.mj_forward(m, d)
    t, q = np.asarray(clip.t), np.asarray(clip.q)
    frames = 0
    before = set(threading.enumerate())
    with launch(m, d, show_left_ui=False, show_right_ui=False) as viewer:
        free_camera_like_side(viewer.cam)
        viewer.sync()
        start = clock()
        while viewer.is_running() and clock() - start < 1.0:
            sleep(0.02)
        while viewer.is_running():
            start = clock()
            while viewer.is_running():
                now = t[0] + (clock() - start) * speed
                if now > t[-1]:
                    break
                _pose(m, d, joints, video.at_times(t, q, np.array([now]))[0])
                with viewer.lock():
                    scene = viewer.user_scn
                    if scene is not None:
                        scene.ngeom = 0
                        if reference is not None:
                            _pose(m, ghost, joints, video.at_times(reference.t, reference.q, np.array([now]))[0])
                            video.add_ghost(m, ghost, scene, viewer.opt)
                viewer.sync()
                frames += 1
                sleep(1.0 / 60.0)
            if not loop:
                break
            sleep(1.0)
    # The viewer renders in a daemon thread: let it finish closing, or the interpreter's exit kills it mid-frame
    # (a segfault in glXSwapBuffers, seen about once in three runs under Xvfb).
    for thread in set(threading.enumerate()) - before:
        thread.join(timeout=5.0)
    return frames


def _pose(m: mujoco.MjModel, d: mujoco.MjData, joints: JointMap, q: np.ndarray) -> None:
    import mujoco

    d.qpos[:] = m.qpos0
    d.qpos[joints.qpos] = np.asarray(q, float) * joints.sign
    mujoco.mj_forward(m, d)


def study_model(summary: Mapping[str, Any] | None) -> str:
    """The plant a study ran on, from its ``summary.json`` (``scenario.model``), else ``human_exo``."""
    name = ((summary or {}).get("scenario") or {}).get("model")
    return str(name) if name else "human_exo"
