"""Rollout videos rendered by MuJoCo itself: controllers side by side, the reference as a translucent ghost.

:func:`render_frames` poses the model (``mjcf/human_exo.xml``'s ``side`` camera, or a free camera on a model
without one) at each controller's joint angles, frame by frame, and renders one tile per controller into one
offscreen framebuffer with ``mujoco.mjr_render``; the reference is drawn in every tile as a second copy of
the wearer posed at q_ref (its moving geoms added to the same scene by ``mujoco.mjv_addGeoms`` and
recoloured translucent, :func:`add_ghost`); each tile is labelled by ``mujoco.mjr_overlay`` (controller, t,
and where the rollout fell). :func:`encode_gif` writes the frames as a GIF with Pillow; :func:`write_video`
writes a GIF or, with the optional ``video`` extra (imageio + imageio-ffmpeg), an MP4.

Offscreen rendering needs a GL backend chosen before ``mujoco`` is first imported: ``MUJOCO_GL=egl`` (or
``osmesa``) on a headless machine (``python -m sts_jax.tune`` sets it when libEGL is found), or a display
for GLFW. :func:`unavailable` says, in one line, why rendering cannot work here (or None when it can);
callers then skip the video and say so. ``STS_JAX_VIDEO=0`` switches videos off (:func:`switched_off`).

Cost: MuJoCo's own renderer on a CPU (Mesa llvmpipe) spends ~15-30 ms per tile whatever its size, so the
defaults are small: 240 x 320 px tiles at 15 frames per second, the trajectory sampled at the frame times
(zero-order hold: a fallen rollout stays frozen where it fell), multisampling off (set on a copy of the
model; the caller's model is not touched).

Units: time in s, joint angles in rad in the package's canonical order (flexion/dorsiflexion positive);
the joint map (:class:`~sts_jax.plant.model.JointMap`) places them in ``qpos``.
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from sts_jax.fileio import write_bytes

if TYPE_CHECKING:
    import mujoco

    from sts_jax.plant.model import JointMap

CAMERA = "side"
"""The named camera of the shipped models (fixed, sagittal, from the wearer's right)."""
FPS = 15.0
"""Default frame rate, frames per second."""
TILE_WIDTH, TILE_HEIGHT = 240, 320
"""Default tile size, px (portrait: a standing wearer is taller than wide)."""
GHOST_RGBA = (0.1, 0.8, 0.3, 0.3)
"""Colour and opacity of the reference ghost."""
ENV_SWITCH = "STS_JAX_VIDEO"
"""Environment variable: ``0`` (or ``false``, ``off``, ``no``) switches the studies' videos off."""


class Clip(NamedTuple):
    """One time series of postures to show.

    Attributes:
        name: Label of its tile (a controller's name).
        t: Time stamps, s, (N,), increasing.
        q: Joint angles, rad, (N, 6) canonical order, flexion/dorsiflexion positive.
        note: Extra label (e.g. ``"fell at 0.84 s"``), "" for none.
        base: On a model with a floating base (the contact plant), its ``qpos`` values (base x, z in m,
            pitch in rad, in the model's own coordinates), (N, 3); None: the base stays at ``qpos0``.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    note: str = ""
    base: np.ndarray | None = None


class Video(NamedTuple):
    """A rendered video, or why there is none.

    Attributes:
        data: The encoded file (GIF bytes), None when skipped.
        skipped: One line saying why there is no video, None when there is one.
        frames: Number of frames.
        fps: Frames per second.
        tiles: The tiles' names, left to right.
        render_s: Wall time of rendering and encoding, s.
    """

    data: bytes | None
    skipped: str | None
    frames: int = 0
    fps: float = FPS
    tiles: tuple[str, ...] = ()
    render_s: float = 0.0


def switched_off() -> bool:
    """Whether ``STS_JAX_VIDEO`` switches videos off (``0``, ``false``, ``off``, ``no``; any case)."""
    return os.environ.get(ENV_SWITCH, "").strip().lower() in ("0", "false", "off", "no")


def has_display() -> bool:
    """Whether a window can be opened: a display on Linux (``DISPLAY`` or ``WAYLAND_DISPLAY``), else assumed."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def unavailable() -> str | None:
    """None where MuJoCo can render offscreen here, else one line saying why not.

    MuJoCo picks its GL backend when first imported (``MUJOCO_GL``): EGL and OSMesa render headless; GLFW
    needs a display, and without one it aborts the whole process, so it is refused up front.
    """
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    if "mujoco" not in sys.modules and not wanted and sys.platform.startswith("linux") and not has_display():
        return "no OpenGL backend: no display and MUJOCO_GL unset (set MUJOCO_GL=egl or osmesa)"
    import mujoco

    backend = getattr(mujoco.GLContext, "__module__", "").rsplit(".", 1)[-1]
    if backend in ("egl", "osmesa", "cgl"):
        return None
    if backend == "glfw" and has_display():
        return None
    if wanted in ("egl", "osmesa"):
        return f"no OpenGL backend: MUJOCO_GL={wanted} was set after mujoco was imported (MuJoCo uses {backend or '?'})"
    return f"no OpenGL backend: MuJoCo uses {backend or '?'} and there is no display (set MUJOCO_GL=egl or osmesa)"


def gif_fps(fps: float) -> float:
    """The frame rate nearest ``fps`` that a GIF plays exactly (its frame delays are whole 1/100 s): 100 / n."""
    return 100.0 / max(1, round(100.0 / fps))


def frame_times(t_end: float, fps: float = FPS, t0: float = 0.0) -> np.ndarray:
    """Frame time stamps from ``t0`` to ``t_end`` inclusive at ``fps``, s."""
    n = int(np.floor((t_end - t0) * fps + 1e-9)) + 1
    return t0 + np.arange(n) / fps


def at_times(t: np.ndarray, q: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``q`` at ``times``: the last sample at or before each time (zero-order hold), (F, 6)."""
    idx = np.searchsorted(np.asarray(t), np.asarray(times) + 1e-9, side="right") - 1
    return np.asarray(q)[np.clip(idx, 0, len(t) - 1)]


def fell_at(t: np.ndarray, q: np.ndarray) -> float | None:
    """When a rollout froze (a diverged rollout's state is frozen from the step it fell on), s, or None if
    it moved to its last sample."""
    moved = np.flatnonzero(np.any(np.diff(np.asarray(q), axis=0) != 0, axis=1))
    last = int(moved[-1]) + 1 if moved.size else 0
    return None if last >= len(t) - 1 else float(np.asarray(t)[last])


def _render_model(mj_model: mujoco.MjModel, width: int, height: int) -> mujoco.MjModel:
    """A copy of the model whose offscreen buffer holds ``width`` x ``height`` px, without multisampling
    (llvmpipe resolves 4x samples ten times slower than it renders) and with coarser capsules."""
    m = mj_model.__copy__()
    m.vis.global_.offwidth = max(int(width), int(m.vis.global_.offwidth))
    m.vis.global_.offheight = max(int(height), int(m.vis.global_.offheight))
    m.vis.quality.offsamples = 0
    m.vis.quality.numslices = min(int(m.vis.quality.numslices), 16)
    m.vis.quality.numstacks = min(int(m.vis.quality.numstacks), 8)
    return m


def camera(mj_model: mujoco.MjModel, name: str = CAMERA) -> mujoco.MjvCamera:
    """The model's named fixed camera, or (a model without it) a free camera placed like it."""
    import mujoco

    cam = mujoco.MjvCamera()
    cid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if cid >= 0:
        cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cid
    else:
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = (-0.08, 0.0, 0.86), 2.6, 90.0, -8.0
    return cam


def add_ghost(
    mj_model: mujoco.MjModel,
    data: mujoco.MjData,
    scene: mujoco.MjvScene,
    option: mujoco.MjvOption | None = None,
    rgba: Sequence[float] = GHOST_RGBA,
) -> int:
    """Add the moving geoms of ``data``'s posture to ``scene``, recoloured ``rgba`` (a translucent ghost).

    ``data`` must have its kinematics computed (``mj_kinematics``). Static geoms (floor, seat, the welded
    feet) are not added again. Returns the number of geoms added (fewer if the scene is full).
    """
    import mujoco

    n0 = scene.ngeom
    mujoco.mjv_addGeoms(
        mj_model, data, option or mujoco.MjvOption(), mujoco.MjvPerturb(), mujoco.mjtCatBit.mjCAT_DYNAMIC, scene
    )
    for i in range(n0, scene.ngeom):
        scene.geoms[i].rgba[:] = rgba
    return scene.ngeom - n0


class TileRenderer:
    """Renders a row of tiles of one model into one offscreen framebuffer (one GL context for all frames).

    Use as a context manager, or call :meth:`close`. Raises on a machine without a GL backend (check
    :func:`unavailable` first: GLFW without a display aborts the process).

    Args:
        mj_model: The model (not modified: a copy is rendered).
        joints: Where the canonical joints live in ``qpos`` (``qpos`` indices and ``sign``).
        tiles: Number of tiles side by side.
        width: Tile width, px.
        height: Tile height, px.
        camera_name: The model's camera (:func:`camera`).
        base_qpos: ``qpos`` indices of a floating base (x, z, pitch) that clips may pose, None for none.
    """

    def __init__(
        self,
        mj_model: mujoco.MjModel,
        joints: JointMap,
        tiles: int,
        width: int = TILE_WIDTH,
        height: int = TILE_HEIGHT,
        camera_name: str = CAMERA,
        base_qpos: np.ndarray | None = None,
    ) -> None:
        import mujoco

        self._base_qpos = base_qpos
        self.width, self.height, self.tiles = int(width), int(height), int(tiles)
        self._joints = joints
        self.model = _render_model(mj_model, self.width * self.tiles, self.height)
        self._gl = mujoco.GLContext(self.width * self.tiles, self.height)
        self._gl.make_current()
        try:
            self._con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        except BaseException:
            self._gl.free()
            raise
        self._scene = mujoco.MjvScene(self.model, maxgeom=2 * self.model.ngeom + 16)
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._camera = camera(self.model, camera_name)
        self._data = mujoco.MjData(self.model)
        self._ghost = mujoco.MjData(self.model)
        self._rgb = np.zeros((self.height, self.width * self.tiles, 3), np.uint8)
        flags = mujoco.mjtRndFlag
        self._off = (flags.mjRND_SHADOW, flags.mjRND_REFLECTION, flags.mjRND_HAZE)

    def _pose(self, data: mujoco.MjData, q: np.ndarray, base: np.ndarray | None = None) -> None:
        import mujoco

        data.qpos[:] = self.model.qpos0
        data.qpos[self._joints.qpos] = np.asarray(q, float) * self._joints.sign
        if base is not None:
            if self._base_qpos is None:
                raise ValueError("a clip poses a floating base, but the renderer was given no base_qpos")
            data.qpos[self._base_qpos] = base
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)

    def render(
        self,
        qs: Sequence[np.ndarray],
        ghost: np.ndarray | None = None,
        labels: Sequence[tuple[str, str]] = (),
        bases: Sequence[np.ndarray | None] = (),
    ) -> np.ndarray:
        """One frame: tile ``i`` posed at ``qs[i]`` (rad, canonical order) and its floating base at ``bases[i]``
        (where given), the ghost at ``ghost`` in every tile, ``labels[i]`` = (top-left, bottom-left) text of
        tile ``i``. Returns RGB ``(height, tiles x width, 3)``."""
        import mujoco

        if len(qs) != self.tiles:
            raise ValueError(f"{len(qs)} postures for {self.tiles} tiles")
        self._gl.make_current()
        if ghost is not None:
            self._pose(self._ghost, ghost)
        for i, q in enumerate(qs):
            self._pose(self._data, q, bases[i] if i < len(bases) else None)
            mujoco.mjv_updateScene(
                self.model,
                self._data,
                self._option,
                self._perturb,
                self._camera,
                mujoco.mjtCatBit.mjCAT_ALL,
                self._scene,
            )
            if ghost is not None:
                add_ghost(self.model, self._ghost, self._scene, self._option)
            for f in self._off:
                self._scene.flags[f] = 0
            viewport = mujoco.MjrRect(i * self.width, 0, self.width, self.height)
            mujoco.mjr_render(viewport, self._scene, self._con)
            if i < len(labels):
                top, bottom = labels[i]
                font = mujoco.mjtFont.mjFONT_NORMAL
                mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_TOPLEFT, viewport, top, "", self._con)
                if bottom:
                    mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, viewport, bottom, "", self._con)
        full = mujoco.MjrRect(0, 0, self.width * self.tiles, self.height)
        mujoco.mjr_readPixels(self._rgb, None, full, self._con)
        return np.flipud(self._rgb).copy()

    def close(self) -> None:
        """Free the GL resources (idempotent)."""
        con, gl = getattr(self, "_con", None), getattr(self, "_gl", None)
        if gl is not None:
            gl.make_current()
            if con is not None:
                con.free()
            gl.free()
        self._con = self._gl = None

    def __enter__(self) -> TileRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _labels(clip: Clip, t: float) -> tuple[str, str]:
    return (clip.name, f"t = {t:.2f} s" + (f"  {clip.note}" if clip.note else ""))


def render_frames(
    mj_model: mujoco.MjModel,
    joints: JointMap,
    clips: Sequence[Clip],
    reference: Clip | None = None,
    fps: float = FPS,
    width: int = TILE_WIDTH,
    height: int = TILE_HEIGHT,
    camera_name: str = CAMERA,
    base_qpos: np.ndarray | None = None,
) -> np.ndarray:
    """Frames of the clips side by side (one tile each, left to right), the reference ghost in every tile.

    The frames run from the earliest to the latest time stamp of the clips at ``fps``, each clip sampled at the
    frame times (zero-order hold). Raises where MuJoCo cannot render (see :func:`unavailable`).

    Returns:
        RGB frames ``(F, height, len(clips) x width, 3)``, uint8.
    """
    if not clips:
        raise ValueError("no clip to render")
    t0 = min(float(np.asarray(c.t)[0]) for c in clips)
    t1 = max(float(np.asarray(c.t)[-1]) for c in clips)
    times = frame_times(t1, fps, t0)
    qs = [at_times(c.t, c.q, times) for c in clips]
    bases = [None if c.base is None else at_times(c.t, c.base, times) for c in clips]
    ghost = None if reference is None else at_times(reference.t, reference.q, times)
    frames = np.empty((len(times), height, width * len(clips), 3), np.uint8)
    with TileRenderer(mj_model, joints, len(clips), width, height, camera_name, base_qpos) as r:
        for k, t in enumerate(times):
            labels = [_labels(c, t) for c in clips]
            frames[k] = r.render(
                [q[k] for q in qs],
                None if ghost is None else ghost[k],
                labels,
                [None if b is None else b[k] for b in bases],
            )
    return frames


def quantize(frames: np.ndarray, colors: int = 63) -> tuple[np.ndarray, np.ndarray]:
    """One palette of ``colors`` for all frames (median cut of the first, middle and last) and each frame's
    palette indices (no dithering, so a pixel that does not change keeps its index).

    Returns:
        ``(indices (F, H, W) uint8, palette (colors, 3) uint8)``.
    """
    from PIL import Image

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) == 0:
        raise ValueError(f"frames must be (F, H, W, 3) RGB with F >= 1, got shape {frames.shape}")
    sample = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]], axis=0)
    pal = Image.fromarray(sample).quantize(colors=colors, method=Image.Quantize.MEDIANCUT)
    idx = np.stack([np.asarray(Image.fromarray(f).quantize(palette=pal, dither=Image.Dither.NONE)) for f in frames])
    palette = np.asarray((pal.getpalette() or [])[: 3 * colors], np.uint8).reshape(-1, 3)
    return idx.astype(np.uint8), palette


def encode_gif(frames: np.ndarray, fps: float = FPS, colors: int = 63) -> bytes:
    """The frames as a looping GIF (Pillow) with one palette (:func:`quantize`).

    Each frame after the first stores only the pixels that changed: the others get a transparent index and
    the previous frame stays (disposal 1), which halves the file (the seat, the floor and most of the sky do
    not move). GIF stores frame delays in 1/100 s: it plays at :func:`gif_fps` (``fps`` 15 plays at 14.3).
    """
    from PIL import Image

    idx, palette = quantize(frames, colors)
    clear = len(palette)  # the transparent index, one past the palette's colours
    flat = palette.ravel().tolist() + [255, 0, 255]
    images = []
    for k, a in enumerate(idx):
        b = a.copy()
        if k:
            b[a == idx[k - 1]] = clear
        im = Image.frombytes("P", (b.shape[1], b.shape[0]), b.tobytes())
        im.putpalette(flat)
        images.append(im)
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=round(1000 / gif_fps(fps)),
        loop=0,
        transparency=clear,
        disposal=1,
        optimize=False,
    )
    return buf.getvalue()


def write_video(path: str | os.PathLike, frames: np.ndarray, fps: float = FPS) -> Path:
    """Write frames as ``.gif`` (Pillow) or ``.mp4`` (needs the ``video`` extra: imageio, imageio-ffmpeg)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        return write_bytes(path, encode_gif(frames, fps))
    if suffix != ".mp4":
        raise ValueError(f"{path}: a video is written as .gif or .mp4, not {path.suffix or 'no suffix'!r}")
    try:
        import imageio.v3 as iio
    except ImportError:
        raise RuntimeError(
            'MP4 needs the video extra: pip install -e ".[video]" (imageio, imageio-ffmpeg); GIF needs nothing'
        ) from None
    frames = np.asarray(frames)
    # H.264 with yuv420p wants even sizes: pad by one row / column where needed.
    h, w = frames.shape[1:3]
    frames = np.pad(frames, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    data = iio.imwrite("<bytes>", frames, extension=".mp4", fps=fps, codec="libx264", pixelformat="yuv420p")
    return write_bytes(path, data)


def rollout_video(
    mj_model: mujoco.MjModel,
    joints: JointMap,
    clips: Sequence[Clip],
    reference: Clip | None = None,
    fps: float = FPS,
    width: int = TILE_WIDTH,
    height: int = TILE_HEIGHT,
    base_qpos: np.ndarray | None = None,
) -> Video:
    """The clips as one GIF (:func:`render_frames` at :func:`gif_fps`, so it plays in real time;
    :func:`encode_gif`), or the reason there is none: switched
    off (``STS_JAX_VIDEO=0``), no GL backend (:func:`unavailable`), or the renderer's own error, in one line.
    Never raises for a missing backend: a study records the reason and goes on."""
    import time

    names = tuple(c.name for c in clips)
    if switched_off():
        return Video(None, f"switched off ({ENV_SWITCH}={os.environ.get(ENV_SWITCH)})", tiles=names)
    reason = unavailable()
    if reason is not None:
        return Video(None, reason, tiles=names)
    t0, rate = time.perf_counter(), gif_fps(fps)  # frames at the rate the GIF plays: real time
    try:
        frames = render_frames(mj_model, joints, clips, reference, rate, width, height, base_qpos=base_qpos)
        data = encode_gif(frames, rate)
    except Exception as e:  # a GL backend that loads but cannot make a context (no EGL device, ...)
        return Video(None, "rendering failed: " + " ".join(f"{type(e).__name__}: {e}".split()), tiles=names)
    return Video(data, None, len(frames), rate, names, round(time.perf_counter() - t0, 3))
