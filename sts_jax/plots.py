"""Figures (SPEC §8). Object-oriented Matplotlib only (``matplotlib.figure.Figure``): no pyplot, no global
backend state, safe in headless jobs and tests.

Angles are shown in degrees, flexion / dorsiflexion positive (the paper's convention); time as % of the
reference motion.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .reference import Reference

JOINT_COLOURS = {"hip": "tab:blue", "knee": "tab:orange", "ankle": "tab:green"}
JOINT_LABELS = {"hip": "Hip flexion", "knee": "Knee flexion", "ankle": "Ankle dorsiflexion"}


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> None:
    """Save ``fig`` atomically: write a temporary file in the target directory, then ``os.replace``.

    The format follows ``path``'s suffix (PNG by default).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix.lstrip(".") or "png"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format=fmt, dpi=dpi)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
    from .reference import PHASE_FRACTIONS, PHASE_NAMES

    if ax is None:
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    motion = ref.motion
    pct = ref.percent[motion]
    for joint in ("hip", "knee", "ankle"):
        q_deg = np.degrees(ref.q[motion, ref.index(f"{joint}_r")])
        ax.plot(pct, q_deg, color=JOINT_COLOURS[joint], lw=2.0, label=JOINT_LABELS[joint])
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
    if path is not None:
        save_figure(fig, path)
    return fig
