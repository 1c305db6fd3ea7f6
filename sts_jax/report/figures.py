"""Figures analogous to the paper's Figs 3-7 and the tuning plots.

Matplotlib object-oriented API only (no pyplot state, safe in threads and headless jobs). Every function
returns the :class:`~matplotlib.figure.Figure` and, when ``path`` is given, also writes it as PNG
atomically (see :func:`sts_jax.report.tables.write_bytes`). Units at this edge: degrees, seconds, N m; joint
angles flexion/dorsiflexion positive. Arrays of joints are in :data:`sts_jax.conventions.JOINTS` order.
The model's posture (stick figure and MuJoCo rendering) is drawn by :mod:`sts_jax.report.posture`.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from sts_jax.conventions import JOINT_TYPES, JOINTS, PHASE_FRACTIONS, PHASE_NAMES, joint_index
from sts_jax.paper import PAPER_ALPHA
from sts_jax.report.tables import METRIC_LABELS, PAPER_RESULTS, joint_type_value, write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from sts_jax.reference import Reference

DPI = 120
CONTROLLER_COLORS = {"PID": "tab:red", "LQR": "tab:blue", "Hybrid": "tab:green"}
"""Colours of the paper's three laws, keyed by their registry names
(:data:`sts_jax.controllers.registry.CONTROLLER_NAMES`)."""
OTHER_CONTROLLER_COLORS = {
    "TVLQR": "tab:purple",
    "TVLQR-Hybrid": "tab:orange",
    "LQI": "tab:pink",
    "Phase-Hybrid": "tab:brown",
    "Contact-LQG": "tab:olive",
}
"""Colours of the registry's other laws (:func:`sts_jax.controllers.registry.names`)."""
LAW_COLORS = {**CONTROLLER_COLORS, **OTHER_CONTROLLER_COLORS}
"""A colour for every registered law; a name the registry does not know gets C3, C4, ... by position."""
REFERENCE_COLORS = {"hip": "tab:blue", "knee": "tab:orange", "ankle": "tab:green"}
JOINT_TITLES = {"hip": "Hip flexion", "knee": "Knee flexion", "ankle": "Ankle dorsiflexion"}


FigurePath = str | os.PathLike | None
"""Where a plotting function writes its PNG (``None``: nowhere; the figure is returned either way)."""


def _color(name: str, i: int) -> str:
    return LAW_COLORS.get(name, f"C{(i + 3) % 10}")


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = DPI) -> None:
    """Render ``fig`` to PNG in memory and write it atomically to ``path``."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    write_bytes(path, buf.getvalue())


def finish_figure(fig: Figure, path: str | os.PathLike | None) -> Figure:
    """``fig``, written as PNG to ``path`` first (:func:`save_figure`) unless ``path`` is ``None``: the end of
    every plotting function here and in :mod:`sts_jax.report.posture`."""
    if path is not None:
        save_figure(fig, path)
    return fig


def _time_marks(ax, phase_times, t_motion_end, label: bool = False) -> None:
    for i, tp in enumerate(phase_times or ()):
        ax.axvline(tp, color="0.5", ls=":", lw=1, label="phase boundary" if label and i == 0 else None)
    if t_motion_end is not None:
        ax.axvline(t_motion_end, color="0.3", ls="-.", lw=1, label="end of motion (hold after)" if label else None)
        ax.axvspan(t_motion_end, ax.get_xlim()[1], color="0.93", zorder=0)


def _phase_labels(ax, phase_times, t_motion_end, t0: float) -> None:
    if not phase_times or t_motion_end is None:
        return
    edges = [t0, *phase_times, t_motion_end]
    for k in range(len(edges) - 1):
        ax.text(
            (edges[k] + edges[k + 1]) / 2,
            0.98,
            f"P{k + 1}",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=8,
            color="0.35",
        )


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
    if ax is None:
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.get_figure(root=True)  # type: ignore[assignment]
    motion = ref.motion
    pct = ref.percent[motion]
    for joint in JOINT_TYPES:
        q_deg = np.degrees(ref.q[motion, ref.index(f"{joint}_r")])
        ax.plot(pct, q_deg, color=REFERENCE_COLORS[joint], lw=2.0, label=JOINT_TITLES[joint])
    edges = [0.0, *(100.0 * f for f in PHASE_FRACTIONS), 100.0]
    for x in edges[1:-1]:
        ax.axvline(x, color="0.4", ls="--", lw=1.0)
    for (lo, hi), label in zip(zip(edges[:-1], edges[1:]), PHASE_NAMES):
        ax.text(
            0.5 * (lo + hi),
            1.01,
            label.capitalize(),
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=8.5,
        )
    ax.set_xlim(0.0, 100.0)
    ax.set_xlabel("Sit-to-stand motion (%)")
    ax.set_ylabel("Joint angle (deg, flexion +)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", frameon=False, fontsize=9)
    return finish_figure(fig, path)


def plot_tracking(
    t: ArrayLike,
    q_ref: ArrayLike,
    q: Mapping[str, np.ndarray],
    phase_times: Sequence[float] | None = (0.99, 1.98),
    t_motion_end: float | None = 3.0,
    path: FigurePath = None,
    side: str = "r",
) -> Figure:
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
    axes = fig.subplots(2, len(JOINT_TYPES), sharex=True)
    for k, jt in enumerate(JOINT_TYPES):
        j = joint_index(jt, side)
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
    return finish_figure(fig, path)


def plot_metric_bars(
    controllers: Mapping[str, Mapping],
    metrics: Sequence[str],
    path: FigurePath = None,
    ylabel: str | Sequence[str] | None = None,
    paper: bool = False,
    side: str = "r",
) -> Figure:
    """Grouped bars (joint type x controller), one subplot per metric (paper's Figs 6-7).

    Args:
        controllers: ``{controller: summary}`` (see :mod:`sts_jax.report.tables`).
        metrics: Per-joint metric keys, e.g. ``["rmse_deg", "mae_deg"]`` (Fig. 6) or
            ``["overshoot_pct", "rise_time_s", "settling_time_s"]`` (Fig. 7).
        path: Optional PNG path.
        ylabel: One label for all subplots, one per metric, or None for the metric's name with units.
        paper: Overlay the paper's values (where reported) as hollow black diamonds.
        side: ``"r"``, ``"l"`` or ``"mean"`` (of both sides).
    """
    metrics = list(metrics)
    labels = (
        [ylabel] * len(metrics)
        if isinstance(ylabel, str)
        else list(ylabel)
        if ylabel is not None
        else [METRIC_LABELS.get(m, m) for m in metrics]
    )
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
            ax.bar_label(bars, labels=["n/a" if np.isnan(v) else f"{v:.3g}" for v in vals], fontsize=7, padding=1)
            ref = PAPER_RESULTS.get(metric, {}).get(name) if paper else None
            if ref:
                ax.plot(
                    xs,
                    [ref.get(jt, np.nan) for jt in JOINT_TYPES],
                    "D",
                    mfc="none",
                    mec="k",
                    ms=7,
                    label=None if paper_drawn else "paper",
                )
                paper_drawn = True
        ax.set_xticks(x, [jt for jt in JOINT_TYPES])
        ax.set_ylabel(label)
        ax.set_title(METRIC_LABELS.get(metric, metric))
        ax.margins(y=0.15)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    return finish_figure(fig, path)


def plot_torques(
    t: ArrayLike,
    tau: Mapping[str, np.ndarray],
    path: FigurePath = None,
    torque_limits: Mapping[str, float] | ArrayLike | None = None,
    side: str = "r",
    t_motion_end: float | None = None,
    phase_times: Sequence[float] | None = None,
) -> Figure:
    """Joint torque (N m) vs time (s) per joint type, one line per controller.

    Args:
        t: Time, (N,) s.
        tau: ``{controller: (N, 6) N m}``.
        path: Optional PNG path.
        torque_limits: Optional limits drawn as red dashed +-lines: a mapping joint type -> N m, a sequence
            of 3 (hip, knee, ankle) or of 6 (:data:`JOINTS` order).
        side: ``"r"`` or ``"l"``.
        t_motion_end: Optional end of the motion, s (a dash-dot line).
        phase_times: Optional phase boundaries, s (dotted lines).
    """
    t = np.asarray(t, float)
    limits = None
    if torque_limits is not None:
        if isinstance(torque_limits, Mapping):
            limits = [float(torque_limits[jt]) for jt in JOINT_TYPES]
        else:
            lim = np.asarray(torque_limits, float).ravel()
            limits = list(
                lim[[joint_index(jt, side) for jt in JOINT_TYPES]]
                if lim.size == len(JOINTS)
                else lim[: len(JOINT_TYPES)]
            )
    fig = Figure(figsize=(13, 3.6), layout="constrained")
    axes = fig.subplots(1, len(JOINT_TYPES), sharex=True)
    for k, (ax, jt) in enumerate(zip(axes, JOINT_TYPES)):
        for i, (name, tc) in enumerate(tau.items()):
            ax.plot(t, np.asarray(tc, float)[:, joint_index(jt, side)], color=_color(name, i), lw=1.2, label=name)
        if limits is not None:
            for sgn in (1, -1):
                ax.axhline(sgn * limits[k], color="r", ls="--", lw=1, label="torque limit" if sgn > 0 else None)
        ax.set_xlim(t[0], t[-1])
        _time_marks(ax, phase_times, t_motion_end)
        ax.set_title(f"{JOINT_TITLES[jt]} torque ({side})")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("torque (N m)")
    axes[0].legend(fontsize=8)
    return finish_figure(fig, path)


# --------------------------------------------------------------------------------------------- tuning
def _gd_path(p, alphas, J):
    if isinstance(p, (tuple, list)) and len(p) == 2 and np.ndim(p[0]) == 1:
        return np.asarray(p[0], float), np.asarray(p[1], float)
    a = np.asarray(p, float).ravel()
    return a, np.interp(a, alphas, J)


def plot_cost_curve(
    alphas: ArrayLike,
    J: ArrayLike,
    alpha_grid_opt: float,
    gd_paths: Sequence[Any] = (),
    path: FigurePath = None,
    paper_alpha: float = PAPER_ALPHA,
    ylabel: str = r"$J_c = w_1\,\mathrm{RMSE_{total}} + w_2 \int \|\tau\|^2 dt$",
) -> Figure:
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
    ax.plot(
        [alpha_grid_opt],
        [np.interp(alpha_grid_opt, alphas, J)],
        "*",
        color="gold",
        mec="k",
        ms=16,
        zorder=5,
        label=rf"grid optimum $\alpha$ = {alpha_grid_opt:.3f}",
    )
    for i, p in enumerate(gd_paths):
        a, j = _gd_path(p, alphas, J)
        c = f"C{i % 10}"
        ax.plot(a, j, ".-", color=c, lw=0.8, ms=4, alpha=0.7)
        ax.plot(a[:1], j[:1], "o", mfc="none", mec=c, ms=8)
        b = int(np.argmin(j))  # a run's answer is its lowest-J iterate (sts_jax.tuning.descent.GDPath.best_alpha)
        ax.plot(
            a[b : b + 1],
            j[b : b + 1],
            "o",
            color=c,
            mec="k",
            ms=8,
            zorder=6,
            label=rf"GD from $\alpha_0$ = {a[0]:.2f} $\to$ {a[b]:.3f}",
        )
    ax.axvline(paper_alpha, color="0.3", ls=":", lw=1.5, label=rf"paper $\alpha$ = {paper_alpha:g}")
    ax.set_xlim(min(0.0, alphas[0]), max(1.0, alphas[-1]))
    ax.set_xlabel(r"blend weight $\alpha$ (0 = PID, 1 = LQR)")
    ax.set_ylabel(ylabel)
    ax.set_title(r"Composite index vs $\alpha$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish_figure(fig, path)


def plot_alpha_vs_weight_ratio(
    ratios: ArrayLike,
    alpha_star: ArrayLike,
    path: FigurePath = None,
    paper_alpha: float = PAPER_ALPHA,
    calibrated_ratio: float | None = None,
    xlabel: str = r"weight ratio $w_2/w_1$",
    band: tuple[float, float] | None = (0.60, 0.70),
    label: str = r"$\alpha^*$",
) -> Figure:
    """Optimal blend alpha* as a function of the weight ratio w2/w1 (log x axis).

    Args:
        ratios: w2/w1 values, (R,), > 0 (units of w2/w1: those of RMSE / effort, state them in ``xlabel``).
        alpha_star: argmin alpha of J_c at each ratio, (R,).
        path: Optional PNG path.
        paper_alpha: Horizontal dotted line.
        calibrated_ratio: Optional ratio chosen so alpha* = paper_alpha (vertical dashed line).
        xlabel: X axis label.
        band: alpha* band shaded around the paper's value (``None``: no band); ratios whose alpha* falls in
            it are marked.
        label: Legend label of the curve.
    """
    return plot_alpha_vs_weight_ratios({label: (ratios, alpha_star)}, path, paper_alpha, calibrated_ratio, xlabel, band)


def plot_alpha_vs_weight_ratios(
    curves: Mapping[str, tuple],
    path: FigurePath = None,
    paper_alpha: float = PAPER_ALPHA,
    calibrated_ratio: float | None = None,
    xlabel: str = r"weight ratio $w_2/w_1$ (rad per N$^2$ m$^2$ s)",
    band: tuple[float, float] | None = (0.60, 0.70),
) -> Figure:
    """alpha*(w2/w1) of one or more studies on one log axis: ``curves[name] = (ratios, alpha_star)``."""
    fig = Figure(figsize=(6.8, 4.2), layout="constrained")
    ax = fig.subplots()
    if band is not None:
        ax.axhspan(*band, color="tab:olive", alpha=0.15, lw=0, label=rf"$\alpha^*$ in {band[0]:.2f}-{band[1]:.2f}")
    for i, (name, (ratios, alpha_star)) in enumerate(curves.items()):
        ratios, alpha_star = np.asarray(ratios, float), np.asarray(alpha_star, float)
        if np.any(ratios <= 0):
            raise ValueError("weight ratios must be > 0 for a log axis")
        order = np.argsort(ratios)
        c = "tab:green" if len(curves) == 1 else f"C{i}"
        ax.semilogx(ratios[order], alpha_star[order], "o-", color=c, ms=4, label=name)
        if band is not None:
            inside = (alpha_star >= band[0]) & (alpha_star <= band[1])
            ax.semilogx(ratios[inside], alpha_star[inside], "o", color=c, mec="k", ms=7)
    ax.axhline(paper_alpha, color="0.3", ls=":", lw=1.5, label=rf"paper $\alpha$ = {paper_alpha:g}")
    if calibrated_ratio is not None:
        ax.axvline(
            calibrated_ratio, color="tab:purple", ls="--", lw=1, label=rf"calibrated $w_2/w_1$ = {calibrated_ratio:.3g}"
        )
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"optimal blend weight $\alpha^*$")
    ax.set_title(r"$\alpha^*$ vs weight ratio")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return finish_figure(fig, path)


def plot_cost_curves(curves: Mapping[str, tuple], path: FigurePath = None, paper_alpha: float = PAPER_ALPHA) -> Figure:
    """J(alpha) of several studies on one axis, each divided by its own minimum (their J scales differ):
    ``curves[name] = (alphas, J, alpha_grid_opt, alpha_gd_list)``."""
    fig = Figure(figsize=(7, 4.2), layout="constrained")
    ax = fig.subplots()
    for i, (name, (alphas, J, a_opt, a_gd)) in enumerate(curves.items()):
        alphas, J = np.asarray(alphas, float), np.asarray(J, float)
        finite = np.isfinite(J)
        jmin = np.min(J[finite]) if finite.any() else 1.0
        c = f"C{i}"
        ax.plot(
            alphas,
            J / jmin,
            "-",
            color=c,
            lw=1.5,
            label=rf"{name}: $\alpha^*$ grid {a_opt:.2f}, GD " + ", ".join(f"{a:.3f}" for a in a_gd),
        )
        ax.plot([a_opt], [np.interp(a_opt, alphas, J) / jmin], "*", color=c, mec="k", ms=15, zorder=5)
        for a in a_gd:
            ax.plot([a], [np.interp(a, alphas, J) / jmin], "o", color=c, mec="k", ms=6, zorder=6)
    ax.axvline(paper_alpha, color="0.3", ls=":", lw=1.5, label=rf"paper $\alpha$ = {paper_alpha:g}")
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel(r"blend weight $\alpha$ (0 = PID part alone, 1 = LQR)")
    ax.set_ylabel(r"$J(\alpha) / \min_\alpha J$")
    ax.set_title(r"Composite index vs $\alpha$ (star: grid optimum, dots: gradient descent)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish_figure(fig, path)


def plot_alpha_vs_level(
    curves: Mapping[str, tuple], xlabel: str, path: FigurePath = None, paper_alpha: float = PAPER_ALPHA, title: str = ""
) -> Figure:
    """alpha* against a swept level (noise, delay) for several studies: ``curves[name] = (levels, alpha_star)``."""
    fig = Figure(figsize=(6.5, 4), layout="constrained")
    ax = fig.subplots()
    for i, (name, (levels, a)) in enumerate(curves.items()):
        ax.plot(np.asarray(levels, float), np.asarray(a, float), "o-", color=f"C{i}", ms=5, label=name)
    ax.axhline(paper_alpha, color="0.3", ls=":", lw=1.5, label=rf"paper $\alpha$ = {paper_alpha:g}")
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"optimal blend weight $\alpha^*$")
    ax.set_title(title or r"$\alpha^*$ vs " + xlabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish_figure(fig, path)


def plot_com_paths(by_controller: Mapping[str, Mapping], path: FigurePath = None) -> Figure:
    """Centre-of-mass paths (forward x, up z; m) of each controller (:func:`sts_jax.loop.outcomes.outcomes`), the
    feet's extent (base of support) shaded on the floor line, and each path's seat-off point."""
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    heel: float | None = None
    toe: float | None = None
    for i, (name, o) in enumerate(by_controller.items()):
        xz = np.asarray(o["com_path_m"])
        ax.plot(xz[:, 0], xz[:, 1], color=_color(name, i), label=name)
        ax.plot(xz[0, 0], xz[0, 1], "o", color=_color(name, i), ms=4)
        heel, toe = o["base_of_support_m"]
    if heel is not None and toe is not None:
        ax.axvspan(heel, toe, color="0.85", zorder=0, label="feet (heel to toe)")
    ax.set_xlabel("CoM forward position x (m)")
    ax.set_ylabel("CoM height z (m)")
    ax.set_title("Centre-of-mass path (dot: seated start)")
    ax.legend(fontsize=8)
    return finish_figure(fig, path)


def plot_contact(
    series: Mapping[str, Mapping[str, Any]],
    outcomes: Mapping[str, Mapping[str, Any]],
    weight_N: float,
    path: FigurePath = None,
) -> Figure:
    """The contact plant's forces per controller over time: the seat's normal force and both feet's vertical
    ground reaction force, each over the body weight W, and the CoM's margin over the heel-toe support (cm,
    positive inside); seat-off (dashed) and a fall (cross) marked per controller.

    Args:
        series: Per controller ``{"t_s", "seat_N", "feet_N", "com_margin_m"}`` (:mod:`sts_jax.studies.alpha_contact`).
        outcomes: Per controller :func:`sts_jax.loop.contact_outcomes.summary` (``seat_off_s``, ``fall_s``).
        weight_N: W, N.
        path: Where to save it (None: not saved).
    """
    fig = Figure(figsize=(9.0, 7.2), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for i, (name, s) in enumerate(series.items()):
        c = _color(name, i)
        t = np.asarray(s["t_s"])
        o = outcomes[name]
        label = name + (" (falls)" if o.get("fell") else "")
        axes[0].plot(t, np.asarray(s["seat_N"]) / weight_N, color=c, label=label)
        axes[1].plot(t, np.asarray(s["feet_N"]) / weight_N, color=c)
        axes[2].plot(t, 100 * np.asarray(s["com_margin_m"]), color=c)
        for ax in axes:
            if np.isfinite(o.get("seat_off_s", np.nan)):
                ax.axvline(o["seat_off_s"], color=c, ls="--", lw=0.8)
        if np.isfinite(o.get("fall_s", np.nan)):
            k = int(np.argmin(np.abs(t - o["fall_s"])))
            axes[2].plot(t[k], 100 * np.asarray(s["com_margin_m"])[k], "x", color=c, ms=9, mew=2)
    axes[0].set_ylabel("seat force / W")
    axes[1].set_ylabel("feet vertical GRF / W")
    axes[2].set_ylabel("CoM margin over feet (cm)")
    axes[2].axhline(0.0, color="k", lw=0.8)
    axes[2].set_xlabel("time (s)")
    axes[0].set_title(f"Contact plant: seat and ground forces (W = {weight_N:.0f} N); dashed: seat-off, x: fall")
    axes[0].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    return finish_figure(fig, path)
