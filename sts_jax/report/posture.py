"""The model's posture in the sagittal plane: a stick figure, and MuJoCo's own rendering (paper's Fig. 3 inset).

:func:`posture_points` sets joint angles on a ``mujoco.MjModel`` (``human_exo.xml``'s chain foot -> shank ->
thigh -> pelvis) and reads the sagittal key points (ankle, knee, hip, heel, toe, shoulder, head) off the
forward kinematics; :func:`plot_posture_sequence` draws them as stick figures side by side, with the floor
and the seat. :func:`render_posture_sequence` renders the same postures with MuJoCo's offscreen renderer
instead: it needs a GL backend (``MUJOCO_GL=egl`` or ``osmesa`` set before ``mujoco`` is first imported)
and returns None otherwise, or on any other failure, so callers fall back to the stick figure.

Units: joint angles in rad (the model's ``qpos``, flexion / dorsiflexion positive in the shipped models),
positions in m, world frame (x anterior, z up). Figures follow :mod:`sts_jax.report.figures`: object-oriented
Matplotlib, the :class:`~matplotlib.figure.Figure` returned and, when ``path`` is given, written as PNG
atomically.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from numpy.typing import ArrayLike

from sts_jax.conventions import JOINT_TYPES
from sts_jax.report.figures import FigurePath, finish_figure

if TYPE_CHECKING:
    import mujoco  # imported where it is used: the caller picks MuJoCo's GL backend first

QposIndex = Sequence[int] | Mapping[str, int] | np.ndarray
"""qpos index per column of the joint angles: a sequence, an array, or a mapping joint name -> index."""


def _qpos_indices(joints_qpos_index) -> list[int]:
    if isinstance(joints_qpos_index, Mapping):
        return [int(v) for v in joints_qpos_index.values()]
    return [int(v) for v in np.asarray(joints_qpos_index).ravel()]


def _body_id(m, name: str):
    try:
        return m.body(name).id
    except KeyError:
        return None


def posture_points(
    mj_model: mujoco.MjModel,
    joints_qpos_index: QposIndex,
    q_frames: ArrayLike,
    side: str = "r",
    trunk_body: str | None = None,
    trunk_length: float = 0.55,
    head_length: float = 0.75,
    toe: Sequence[float] = (0.21, 0.0, -0.08),
    heel: Sequence[float] = (-0.05, 0.0, -0.08),
) -> list[dict[str, np.ndarray]]:
    """Sagittal (x, z) key points of the model for each posture, in m (world frame).

    For each frame ``qpos[joints_qpos_index] = q_frame`` (rad, model convention) is set on top of
    ``qpos0`` and ``mujoco.mj_kinematics`` run. Points: ``ankle``, ``knee``, ``hip`` (joint anchors of
    ``{ankle,knee,hip}_{side}``), ``heel`` and ``toe`` (``heel``/``toe`` offsets in the frame of the body that
    carries the ankle, i.e. the foot), ``shoulder`` and ``head`` (``trunk_length``/``head_length`` along the
    z axis of ``trunk_body``, default ``pelvis_{side}``, else the hip joint's body). Written for
    ``human_exo.xml``'s chain (foot -> shank -> thigh -> pelvis).

    Args:
        mj_model: ``mujoco.MjModel``.
        joints_qpos_index: qpos index per column of ``q_frames`` (sequence, or mapping name -> index).
        q_frames: (F, k) or (k,) joint angles, rad.

    Returns:
        One dict per frame, each value an (x, z) array.
    """
    import mujoco

    m = mj_model
    idx = _qpos_indices(joints_qpos_index)
    frames = np.atleast_2d(np.asarray(q_frames, float))
    if frames.shape[1] != len(idx):
        raise ValueError(f"q_frames has {frames.shape[1]} columns but {len(idx)} qpos indices were given")
    jid = {jt: m.joint(f"{jt}_{side}").id for jt in JOINT_TYPES}
    foot = int(m.body_parentid[m.jnt_bodyid[jid["ankle"]]])
    trunk = _body_id(m, trunk_body or f"pelvis_{side}")
    if trunk is None:
        trunk = int(m.jnt_bodyid[jid["hip"]])
    d = mujoco.MjData(m)
    out = []
    for q in frames:
        d.qpos[:] = m.qpos0
        d.qpos[idx] = q
        mujoco.mj_kinematics(m, d)
        foot_R, trunk_R = d.xmat[foot].reshape(3, 3), d.xmat[trunk].reshape(3, 3)
        p3 = {jt: d.xanchor[jid[jt]].copy() for jt in ("ankle", "knee", "hip")}
        p3["heel"] = d.xpos[foot] + foot_R @ np.asarray(heel, float)
        p3["toe"] = d.xpos[foot] + foot_R @ np.asarray(toe, float)
        p3["shoulder"] = d.xpos[trunk] + trunk_R[:, 2] * trunk_length
        p3["head"] = d.xpos[trunk] + trunk_R[:, 2] * head_length
        out.append({k: v[[0, 2]].astype(float) for k, v in p3.items()})
    return out


def _seat_box(m):
    """(x, z, half_x, half_z) of a static box geom named ``seat``, or None."""
    try:
        g = m.geom("seat").id
    except KeyError:
        return None
    import mujoco

    if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX or m.geom_bodyid[g] != 0:
        return None
    return (*m.geom_pos[g][[0, 2]], *m.geom_size[g][[0, 2]])


def plot_posture_sequence(
    mj_model: mujoco.MjModel,
    joints_qpos_index: QposIndex,
    q_frames: ArrayLike,
    labels: Sequence[str] | None = None,
    path: FigurePath = None,
    side: str = "r",
    spacing: float | None = None,
    **points_kw: Any,
) -> Figure:
    """Stick figure of the model at several postures side by side (sagittal plane; paper's Fig. 3 inset).

    Draws the floor, the seat (a static box geom named ``seat``, if any), the foot (heel-toe-ankle), the
    leg ankle -> knee -> hip, and the trunk and head, frame ``i`` shifted by ``i * spacing`` in x. The lines
    carry gids ``leg_i``, ``foot_i``, ``trunk_i`` (unshifted coordinates are in :func:`posture_points`).

    Args:
        mj_model: ``mujoco.MjModel`` (e.g. ``mjcf/human_exo.xml``).
        joints_qpos_index: qpos index per column of ``q_frames`` (sequence, or mapping name -> index).
        q_frames: (F, k) joint angles, rad (flexion-positive qpos in the shipped models).
        labels: One label per frame (default ``"0"``, ``"1"``, ...), e.g. ``"0 %"``, ``"25 %"``.
        path: Optional PNG path.
        side: Which leg to draw.
        spacing: x offset between frames, m (default: widest frame + 0.25 m).
        **points_kw: Passed to :func:`posture_points`.
    """
    pts = posture_points(mj_model, joints_qpos_index, q_frames, side=side, **points_kw)
    labels = list(labels) if labels is not None else [str(i) for i in range(len(pts))]
    if len(labels) != len(pts):
        raise ValueError(f"{len(labels)} labels for {len(pts)} frames")
    seat = _seat_box(mj_model)
    xs = np.array([[p[0] for p in f.values()] for f in pts])
    x_lo, x_hi = xs.min(), xs.max()
    if seat is not None:
        x_lo, x_hi = min(x_lo, seat[0] - seat[2]), max(x_hi, seat[0] + seat[2])
    spacing = float(spacing) if spacing is not None else (x_hi - x_lo) + 0.25
    z_hi = max(f["head"][1] for f in pts) + 0.15
    fig = Figure(figsize=(max(4.0, 1.9 * len(pts) * spacing), 4.2), layout="constrained")
    ax = fig.subplots()
    ax.axhspan(-0.06, 0.0, color="0.85", zorder=0)
    ax.axhline(0.0, color="0.3", lw=1)
    for i, (f, label) in enumerate(zip(pts, labels)):
        off = np.array([i * spacing, 0.0])
        p = {k: v + off for k, v in f.items()}
        if seat is not None:
            ax.add_patch(
                Rectangle(
                    (seat[0] - seat[2] + off[0], seat[1] - seat[3]),
                    2 * seat[2],
                    2 * seat[3],
                    color="tab:brown",
                    alpha=0.25,
                    lw=0,
                )
            )
        foot = np.array([p["ankle"], p["heel"], p["toe"], p["ankle"]])
        leg = np.array([p["ankle"], p["knee"], p["hip"]])
        trunk = np.array([p["hip"], p["shoulder"]])
        ax.plot(*foot.T, color="0.25", lw=2, gid=f"foot_{i}")
        ax.plot(*leg.T, "-o", color="tab:blue", lw=3, ms=5, gid=f"leg_{i}")
        ax.plot(*trunk.T, "-", color="tab:orange", lw=4, gid=f"trunk_{i}")
        r_head = 0.09
        up = (p["head"] - p["shoulder"]) / max(np.linalg.norm(p["head"] - p["shoulder"]), 1e-9)
        ax.plot(*np.array([p["shoulder"], p["head"] - up * r_head]).T, color="tab:orange", lw=2)
        ax.add_patch(Circle(tuple(p["head"]), r_head, fill=False, ec="tab:orange", lw=2))
        ax.text(off[0] + (x_lo + x_hi) / 2, -0.12, label, ha="center", va="top", fontsize=10)
    ax.set_xlim(x_lo - 0.05, x_lo - 0.05 + spacing * len(pts))
    ax.set_ylim(-0.25, z_hi)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m; frames offset by {spacing:.2f} m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"Posture sequence, {'right' if side == 'r' else 'left'} side (sagittal plane)")
    return finish_figure(fig, path)


def render_posture_images(
    mj_model: mujoco.MjModel, joints_qpos_index: QposIndex, q_frames: ArrayLike, width: int = 320, height: int = 480
) -> np.ndarray | None:
    """Postures rendered by MuJoCo (side view) as RGB images ``(frames, height, width, 3)``, or None on any
    failure (e.g. no GL backend).

    Only the given qpos indices move (pass both sides' indices to move both legs). Needs ``MUJOCO_GL``
    (``egl``/``osmesa``) set before ``mujoco`` is first imported (``python -m sts_jax.tune`` does so when
    libEGL is found); returns None otherwise, and callers fall back to :func:`plot_posture_sequence`.
    """
    # Without an offscreen backend chosen at import (MUJOCO_GL=egl/osmesa), MuJoCo falls back to GLFW,
    # which aborts the whole process on a machine without a display: don't even try.
    if os.environ.get("MUJOCO_GL", "").strip().lower() not in ("egl", "osmesa"):
        return None
    try:
        import mujoco

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            idx = _qpos_indices(joints_qpos_index)
            frames = np.atleast_2d(np.asarray(q_frames, float))
            d = mujoco.MjData(mj_model)
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = (-0.1, 0.0, 0.85), 2.7, 90.0, -5.0
            images = []
            with mujoco.Renderer(mj_model, height=height, width=width) as renderer:
                for q in frames:
                    d.qpos[:] = mj_model.qpos0
                    d.qpos[idx] = q
                    mujoco.mj_forward(mj_model, d)
                    renderer.update_scene(d, camera=cam)
                    images.append(renderer.render().copy())
        return np.stack(images)
    except Exception:
        return None


def plot_posture_images(images: np.ndarray, labels: Sequence[str] | None = None, path: FigurePath = None) -> Figure:
    """A row of rendered postures (:func:`render_posture_images`) with their labels."""
    labels = list(labels) if labels is not None else [str(i) for i in range(len(images))]
    fig = Figure(figsize=(2.2 * len(images), 3.8), layout="constrained")
    for ax, img, label in zip(np.atleast_1d(fig.subplots(1, len(images))), images, labels):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(label)
    return finish_figure(fig, path)


def render_posture_sequence(
    mj_model: mujoco.MjModel,
    joints_qpos_index: QposIndex,
    q_frames: ArrayLike,
    labels: Sequence[str] | None = None,
    path: FigurePath = None,
    width: int = 320,
    height: int = 480,
) -> Figure | None:
    """Posture sequence rendered by MuJoCo (side view) as a figure, or None where it cannot be rendered."""
    images = render_posture_images(mj_model, joints_qpos_index, q_frames, width, height)
    return None if images is None else plot_posture_images(images, labels, path)
