"""Figures analogous to the paper's Figs 3-7 and the tuning plots (SPEC §8).

Matplotlib object-oriented API only (no pyplot state, safe in threads and headless jobs). Every function
returns the :class:`~matplotlib.figure.Figure` and, when ``path`` is given, also writes it as PNG
atomically (see :func:`sts_jax.report.write_bytes`). Units at this edge: degrees, seconds, N m; joint
angles flexion/dorsiflexion positive. Arrays of joints are in :data:`sts_jax.model.JOINTS` order.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from sts_jax.model import JOINT_TYPES, JOINTS
from sts_jax.presets import PAPER_ALPHA
from sts_jax.report import METRIC_LABELS, PAPER_RESULTS, joint_type_value, write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from sts_jax.reference import Reference

DPI = 120
CONTROLLER_COLORS = {"PID": "tab:red", "LQR": "tab:blue", "Hybrid": "tab:green"}
REFERENCE_COLORS = {"hip": "tab:blue", "knee": "tab:orange", "ankle": "tab:green"}
JOINT_TITLES = {"hip": "Hip flexion", "knee": "Knee flexion", "ankle": "Ankle dorsiflexion"}


def _color(name: str, i: int) -> str:
    return CONTROLLER_COLORS.get(name, f"C{(i + 3) % 10}")


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = DPI) -> None:
    """Render ``fig`` to PNG in memory and write it atomically to ``path``."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    write_bytes(path, buf.getvalue())


def _finish(fig: Figure, path) -> Figure:
    if path is not None:
        save_figure(fig, path)
    return fig


def _col(joint_type: str, side: str) -> int:
    return JOINTS.index(f"{joint_type}_{side}")


def _time_marks(ax, phase_times, t_motion_end, label: bool = False) -> None:
    for i, tp in enumerate(phase_times or ()):
        ax.axvline(tp, color="0.5", ls=":", lw=1, label="phase boundary" if label and i == 0 else None)
    if t_motion_end is not None:
        ax.axvline(t_motion_end, color="0.3", ls="-.", lw=1,
                   label="end of motion (hold after)" if label else None)
        ax.axvspan(t_motion_end, ax.get_xlim()[1], color="0.93", zorder=0)


def _phase_labels(ax, phase_times, t_motion_end, t0: float) -> None:
    if not phase_times or t_motion_end is None:
        return
    edges = [t0, *phase_times, t_motion_end]
    for k in range(len(edges) - 1):
        ax.text((edges[k] + edges[k + 1]) / 2, 0.98, f"P{k + 1}", transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize=8, color="0.35")


def plot_reference(ref: Reference, path: str | os.PathLike | None = None, ax: Axes | None = None) -> Figure:
    """The reference hip, knee and ankle angles over 0-100 % of the motion, with the phase boundaries.

    Like the paper's Fig. 3 (right). Only the motion is drawn (the final hold is not), right side (the
    shipped reference is symmetric; a user reference with different sides shows the right one).

    Args:
        ref: A ``sts_jax.reference.Reference``.
        path: If given, the figure is also written there (atomically; format from the suffix).
        ax: Draw into these axes instead of a new figure.

    Returns:
        The figure drawn into.
    """
    from sts_jax.reference import PHASE_FRACTIONS, PHASE_NAMES

    if ax is None:
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    motion = ref.motion
    pct = ref.percent[motion]
    for joint in ("hip", "knee", "ankle"):
        q_deg = np.degrees(ref.q[motion, ref.index(f"{joint}_r")])
        ax.plot(pct, q_deg, color=REFERENCE_COLORS[joint], lw=2.0, label=JOINT_TITLES[joint])
    edges = [0.0, *(100.0 * f for f in PHASE_FRACTIONS), 100.0]
    for x in edges[1:-1]:
        ax.axvline(x, color="0.4", ls="--", lw=1.0)
    for (lo, hi), label in zip(zip(edges[:-1], edges[1:]), PHASE_NAMES):
        ax.text(0.5 * (lo + hi), 1.01, label.capitalize(), transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=8.5)
    ax.set_xlim(0.0, 100.0)
    ax.set_xlabel("Sit-to-stand motion (%)")
    ax.set_ylabel("Joint angle (deg, flexion +)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", frameon=False, fontsize=9)
    return _finish(fig, path)


def plot_tracking(t, q_ref, q: Mapping[str, np.ndarray], phase_times=(0.99, 1.98), t_motion_end=3.0,
                  path=None, side: str = "r") -> Figure:
    """Tracking and error per joint type for every controller (paper's Figs 4-5).

    Top row: angle (deg) vs time (s), reference dashed black; bottom row: error ``q_ref - q`` (deg).

    Args:
        t: Time, (N,) s.
        q_ref: Reference angles, (N, 6) deg.
        q: ``{controller: (N, 6) deg}``.
        phase_times: Phase boundaries, s (dotted lines).
        t_motion_end: End of the motion, s (dash-dot line; the hold after it is shaded).
        path: Optional PNG path.
        side: ``"r"`` (default) or ``"l"``.
    """
    t, q_ref = np.asarray(t, float), np.asarray(q_ref, float)
    if q_ref.shape != (t.size, len(JOINTS)):
        raise ValueError(f"q_ref must have shape ({t.size}, {len(JOINTS)}), got {q_ref.shape}")
    fig = Figure(figsize=(13, 6.5), layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    for k, jt in enumerate(JOINT_TYPES):
        j = _col(jt, side)
        ax_q, ax_e = axes[0, k], axes[1, k]
        ax_q.plot(t, q_ref[:, j], "k--", lw=1.5, label="reference")
        for i, (name, qc) in enumerate(q.items()):
            qc = np.asarray(qc, float)
            if qc.shape != q_ref.shape:
                raise ValueError(f"q[{name!r}] has shape {qc.shape}, expected {q_ref.shape}")
            ax_q.plot(t, qc[:, j], color=_color(name, i), lw=1.2, label=name)
            ax_e.plot(t, q_ref[:, j] - qc[:, j], color=_color(name, i), lw=1.2, label=name)
        ax_e.axhline(0.0, color="k", lw=0.6)
        for ax in (ax_q, ax_e):
            ax.set_xlim(t[0], t[-1])
            _time_marks(ax, phase_times, t_motion_end, label=(ax is axes[1, 0]))
            ax.grid(alpha=0.3)
        _phase_labels(ax_q, phase_times, t_motion_end, t[0])
        ax_q.set_title(f"{JOINT_TITLES[jt]} ({side})")
        ax_e.set_xlabel("time (s)")
    axes[0, 0].set_ylabel("angle (deg)")
    axes[1, 0].set_ylabel("error q_ref - q (deg)")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[1, 0].legend(fontsize=7, loc="lower right")
    return _finish(fig, path)


def plot_metric_bars(controllers: Mapping[str, Mapping], metrics: Sequence[str], path=None,
                     ylabel: str | Sequence[str] | None = None, paper: bool = False,
                     side: str = "r") -> Figure:
    """Grouped bars (joint type x controller), one subplot per metric (paper's Figs 6-7).

    Args:
        controllers: ``{controller: summary}`` (see :mod:`sts_jax.report`).
        metrics: Per-joint metric keys, e.g. ``["rmse_deg", "mae_deg"]`` (Fig. 6) or
            ``["overshoot_pct", "rise_time_s", "settling_time_s"]`` (Fig. 7).
        path: Optional PNG path.
        ylabel: One label for all subplots, one per metric, or None for the metric's name with units.
        paper: Overlay the paper's values (where reported) as hollow black diamonds.
        side: ``"r"``, ``"l"`` or ``"mean"`` (of both sides).
    """
    metrics = list(metrics)
    labels = ([ylabel] * len(metrics) if isinstance(ylabel, str) else
              list(ylabel) if ylabel is not None else [METRIC_LABELS.get(m, m) for m in metrics])
    names = list(controllers)
    fig = Figure(figsize=(4.2 * len(metrics), 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    x = np.arange(len(JOINT_TYPES))
    width = 0.8 / max(len(names), 1)
    for ax, metric, label in zip(axes, metrics, labels):
        paper_drawn = False
        for i, name in enumerate(names):
            vals = np.array([joint_type_value(controllers[name], metric, jt, side) for jt in JOINT_TYPES])
            xs = x + (i - (len(names) - 1) / 2) * width
            bars = ax.bar(xs, np.nan_to_num(vals, nan=0.0), width, color=_color(name, i), label=name)
            ax.bar_label(bars, labels=["n/a" if np.isnan(v) else f"{v:.3g}" for v in vals], fontsize=7,
                         padding=1)
            ref = PAPER_RESULTS.get(metric, {}).get(name) if paper else None
            if ref:
                ax.plot(xs, [ref.get(jt, np.nan) for jt in JOINT_TYPES], "D", mfc="none", mec="k", ms=7,
                        label=None if paper_drawn else "paper")
                paper_drawn = True
        ax.set_xticks(x, [jt for jt in JOINT_TYPES])
        ax.set_ylabel(label)
        ax.set_title(METRIC_LABELS.get(metric, metric))
        ax.margins(y=0.15)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    return _finish(fig, path)


def plot_torques(t, tau: Mapping[str, np.ndarray], path=None, torque_limits=None, side: str = "r",
                 t_motion_end=None, phase_times=None) -> Figure:
    """Joint torque (N m) vs time (s) per joint type, one line per controller.

    Args:
        t: Time, (N,) s.
        tau: ``{controller: (N, 6) N m}``.
        path: Optional PNG path.
        torque_limits: Optional limits drawn as red dashed +-lines: a mapping joint type -> N m, a sequence
            of 3 (hip, knee, ankle) or of 6 (:data:`JOINTS` order).
        side: ``"r"`` or ``"l"``.
        t_motion_end, phase_times: Optional time marks, s.
    """
    t = np.asarray(t, float)
    limits = None
    if torque_limits is not None:
        if isinstance(torque_limits, Mapping):
            limits = [float(torque_limits[jt]) for jt in JOINT_TYPES]
        else:
            lim = np.asarray(torque_limits, float).ravel()
            limits = list(lim[[_col(jt, side) for jt in JOINT_TYPES]] if lim.size == len(JOINTS) else lim[:3])
    fig = Figure(figsize=(13, 3.6), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True)
    for k, (ax, jt) in enumerate(zip(axes, JOINT_TYPES)):
        for i, (name, tc) in enumerate(tau.items()):
            ax.plot(t, np.asarray(tc, float)[:, _col(jt, side)], color=_color(name, i), lw=1.2, label=name)
        if limits is not None:
            for sgn in (1, -1):
                ax.axhline(sgn * limits[k], color="r", ls="--", lw=1,
                           label="torque limit" if sgn > 0 else None)
        ax.set_xlim(t[0], t[-1])
        _time_marks(ax, phase_times, t_motion_end)
        ax.set_title(f"{JOINT_TITLES[jt]} torque ({side})")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("torque (N m)")
    axes[0].legend(fontsize=8)
    return _finish(fig, path)


# --------------------------------------------------------------------------------------------- posture
def _qpos_indices(joints_qpos_index) -> list[int]:
    if isinstance(joints_qpos_index, Mapping):
        return [int(v) for v in joints_qpos_index.values()]
    return [int(v) for v in np.asarray(joints_qpos_index).ravel()]


def _body_id(m, name: str):
    try:
        return m.body(name).id
    except KeyError:
        return None


def posture_points(mj_model, joints_qpos_index, q_frames, side: str = "r", trunk_body: str | None = None,
                   trunk_length: float = 0.55, head_length: float = 0.75, toe=(0.21, 0.0, -0.08),
                   heel=(-0.05, 0.0, -0.08)) -> list[dict[str, np.ndarray]]:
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


def plot_posture_sequence(mj_model, joints_qpos_index, q_frames, labels: Sequence[str] | None = None,
                          path=None, side: str = "r", spacing: float | None = None, **points_kw) -> Figure:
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
            ax.add_patch(Rectangle((seat[0] - seat[2] + off[0], seat[1] - seat[3]), 2 * seat[2], 2 * seat[3],
                                   color="tab:brown", alpha=0.25, lw=0))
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
    return _finish(fig, path)


def render_posture_sequence(mj_model, joints_qpos_index, q_frames, labels: Sequence[str] | None = None,
                            path=None, width: int = 320, height: int = 480) -> Figure | None:
    """Posture sequence rendered by MuJoCo (side view), or None on any failure (e.g. no GL backend).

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
        labels = list(labels) if labels is not None else [str(i) for i in range(len(images))]
        fig = Figure(figsize=(2.2 * len(images), 3.8), layout="constrained")
        for ax, img, label in zip(np.atleast_1d(fig.subplots(1, len(images))), images, labels):
            ax.imshow(img)
            ax.set_axis_off()
            ax.set_title(label)
        return _finish(fig, path)
    except Exception:
        return None


# --------------------------------------------------------------------------------------------- tuning
def _gd_path(p, alphas, J):
    if isinstance(p, (tuple, list)) and len(p) == 2 and np.ndim(p[0]) == 1:
        return np.asarray(p[0], float), np.asarray(p[1], float)
    a = np.asarray(p, float).ravel()
    return a, np.interp(a, alphas, J)


def plot_cost_curve(alphas, J, alpha_grid_opt: float, gd_paths=(), path=None,
                    paper_alpha: float = PAPER_ALPHA,
                    ylabel: str = r"$J_c = w_1\,\mathrm{RMSE_{total}} + w_2 \int \|\tau\|^2 dt$") -> Figure:
    """Composite index J_c(alpha) with the grid optimum and gradient-descent paths.

    Args:
        alphas: Grid of blend weights, (G,) (0 = PID, 1 = LQR).
        J: J_c on the grid, (G,).
        alpha_grid_opt: The grid's argmin alpha (star).
        gd_paths: Gradient-descent runs, each an array of alpha per iteration (J then read off the curve)
            or an ``(alpha_path, J_path)`` pair; drawn from a hollow start marker to a filled marker on
            the lowest-J iterate (the run's answer).
        path: Optional PNG path.
        paper_alpha: The paper's alpha (vertical dotted line).
        ylabel: Y axis label.
    """
    alphas, J = np.asarray(alphas, float), np.asarray(J, float)
    order = np.argsort(alphas)
    alphas, J = alphas[order], J[order]
    fig = Figure(figsize=(7, 4.2), layout="constrained")
    ax = fig.subplots()
    ax.plot(alphas, J, "k-", lw=1.5, label=r"$J_c(\alpha)$ (grid)")
    ax.plot([alpha_grid_opt], [np.interp(alpha_grid_opt, alphas, J)], "*", color="gold", mec="k", ms=16,
            zorder=5, label=rf"grid optimum $\alpha$ = {alpha_grid_opt:.3f}")
    for i, p in enumerate(gd_paths):
        a, j = _gd_path(p, alphas, J)
        c = f"C{i % 10}"
        ax.plot(a, j, ".-", color=c, lw=0.8, ms=4, alpha=0.7)
        ax.plot(a[:1], j[:1], "o", mfc="none", mec=c, ms=8)
        b = int(np.argmin(j))  # a run's answer is its lowest-J iterate (sts_jax.tuning.GDPath.best_alpha)
        ax.plot(a[b:b + 1], j[b:b + 1], "o", color=c, mec="k", ms=8, zorder=6,
                label=rf"GD from $\alpha_0$ = {a[0]:.2f} $\to$ {a[b]:.3f}")
    ax.axvline(paper_alpha, color="0.3", ls=":", lw=1.5, label=rf"paper $\alpha$ = {paper_alpha:g}")
    ax.set_xlim(min(0.0, alphas[0]), max(1.0, alphas[-1]))
    ax.set_xlabel(r"blend weight $\alpha$ (0 = PID, 1 = LQR)")
    ax.set_ylabel(ylabel)
    ax.set_title(r"Composite index vs $\alpha$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(fig, path)


def plot_alpha_vs_weight_ratio(ratios, alpha_star, path=None, paper_alpha: float = PAPER_ALPHA,
                               calibrated_ratio: float | None = None,
                               xlabel: str = r"weight ratio $w_2/w_1$") -> Figure:
    """Optimal blend alpha* as a function of the weight ratio w2/w1 (log x axis).

    Args:
        ratios: w2/w1 values, (R,), > 0 (units of w2/w1: those of RMSE / effort, state them in ``xlabel``).
        alpha_star: argmin alpha of J_c at each ratio, (R,).
        path: Optional PNG path.
        paper_alpha: Horizontal dotted line.
        calibrated_ratio: Optional ratio chosen so alpha* = paper_alpha (vertical dashed line).
        xlabel: X axis label.
    """
    ratios, alpha_star = np.asarray(ratios, float), np.asarray(alpha_star, float)
    if np.any(ratios <= 0):
        raise ValueError("weight ratios must be > 0 for a log axis")
    order = np.argsort(ratios)
    fig = Figure(figsize=(6.5, 4), layout="constrained")
    ax = fig.subplots()
    ax.semilogx(ratios[order], alpha_star[order], "o-", color="tab:green", ms=4, label=r"$\alpha^*$")
    ax.axhline(paper_alpha, color="0.3", ls=":", lw=1.5, label=rf"paper $\alpha$ = {paper_alpha:g}")
    if calibrated_ratio is not None:
        ax.axvline(calibrated_ratio, color="tab:purple", ls="--", lw=1,
                   label=rf"calibrated $w_2/w_1$ = {calibrated_ratio:.3g}")
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"optimal blend weight $\alpha^*$")
    ax.set_title(r"$\alpha^*$ vs weight ratio")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _finish(fig, path)
