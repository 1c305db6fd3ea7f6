"""Rollout videos (sts_jax.report.video), their place in the alpha study, and the MJCF's visual-only parts:
the side camera and seated keyframe exist, and nothing visual changes a simulated number."""

import io
import os
import types

import mujoco
import numpy as np
import pytest

from sts_jax import reference
from sts_jax.conventions import JOINTS
from sts_jax.plant import anthropometry as anth
from sts_jax.plant import model
from sts_jax.report import video
from sts_jax.studies import alpha_report


@pytest.fixture(scope="module")
def plant():
    return model.load("human_exo")


@pytest.fixture(scope="module")
def ref():
    return reference.load()


def _needs_gl() -> None:
    reason = video.unavailable()
    if reason is not None:
        pytest.skip(reason)


# --------------------------------------------------------------------------------------------- the MJCF
@pytest.mark.parametrize("name", ["human_exo", "exo"])
def test_models_have_the_side_camera_and_the_seated_keyframe(name, ref):
    p = model.load(name)
    m = p.mj_model
    cam = m.camera("side")
    assert m.cam_mode[cam.id] == mujoco.mjtCamLight.mjCAMLIGHT_FIXED and m.cam_bodyid[cam.id] == 0
    # it looks along +y (from the wearer's right), anterior (+x) to the image's right
    R = m.cam_mat0[cam.id].reshape(3, 3)  # columns: the camera's x, y, z axes in the world
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-9)
    assert -R[1, 2] > 0.95
    key = m.key("seated")
    q_key = m.key_qpos[key.id][p.joints.qpos] * p.joints.sign
    # the keyframe is the reference's first posture: same order, same (flexion-positive) sign
    np.testing.assert_allclose(np.rad2deg(q_key), np.rad2deg(np.asarray(ref.q[0])), atol=0.02)
    assert np.rad2deg(q_key[:3]).tolist() == pytest.approx([anth.SEATED_POSE_DEG[j] for j in ("hip", "knee", "ankle")])


def _strip_visuals(path) -> mujoco.MjModel:
    """The model compiled without what is only for the eye: camera, keyframe, textures, materials, colours."""
    spec = mujoco.MjSpec.from_file(str(path))
    for cam in list(spec.cameras):
        spec.delete(cam)
    for key in list(spec.keys):
        spec.delete(key)
    for g in spec.geoms:
        g.material = ""
        g.rgba = [0.5, 0.5, 0.5, 1.0]
    for mat in list(spec.materials):
        spec.delete(mat)
    for tex in list(spec.textures):
        spec.delete(tex)
    return spec.compile()


def _native_rollout(m: mujoco.MjModel, steps: int = 300) -> np.ndarray:
    d = mujoco.MjData(m)
    j = model.joint_map(m)
    d.qpos[j.qpos] = np.deg2rad([88.0, 98.0, 15.0, 88.0, 98.0, 15.0])
    out = []
    for k in range(steps):
        d.ctrl[j.actuator] = 20.0 * np.sin(0.01 * k + np.arange(6))
        mujoco.mj_step(m, d)
        out.append(np.concatenate([d.qpos, d.qvel]))
    return np.array(out)


# The models before the camera, keyframe, colours, sky and floor texture were added (commit 7227d4e): total
# mass (kg), the sum of every body's principal inertia (kg m^2), and the joint angles (rad, canonical order)
# after _native_rollout.
BEFORE = {
    "human_exo": {
        "mass": 78.58200000000001,
        "inertia_sum": 4.07371723422342,
        "q_end": [
            3.2581606697060317,
            2.8781788107333166,
            -0.5865243484691057,
            2.2692716667049986,
            2.4696170545181677,
            0.04949551398322245,
        ],
    },
    "exo": {
        "mass": 3.582,
        "inertia_sum": 0.04705797538142,
        "q_end": [
            7.172186145456934,
            20.627578318522104,
            33.72093553114056,
            -7.912090143471604,
            -8.118463403211752,
            -39.84243449352668,
        ],
    },
}


@pytest.mark.parametrize("name", ["human_exo", "exo"])
def test_the_visual_parts_change_no_simulated_number(name):
    p = model.load(name)
    plain = _strip_visuals(model.mjcf_path(name))
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "dof_damping"):
        np.testing.assert_array_equal(getattr(p.mj_model, field), getattr(plain, field), err_msg=field)
    states = _native_rollout(p.mj_model)
    np.testing.assert_array_equal(states, _native_rollout(plain))
    before = BEFORE[name]
    assert p.mj_model.body_mass.sum() == before["mass"] and p.mj_model.body_inertia.sum() == before["inertia_sum"]
    np.testing.assert_allclose(states[-1][p.joints.qpos], before["q_end"], rtol=1e-9)


# --------------------------------------------------------------------------------------------- rendering
def test_frame_times_sampling_and_fall_time():
    np.testing.assert_allclose(video.frame_times(1.0, 4.0), [0.0, 0.25, 0.5, 0.75, 1.0])
    t = np.arange(5) * 0.1
    q = np.repeat(np.arange(5.0)[:, None], 6, axis=1)
    np.testing.assert_array_equal(video.at_times(t, q, np.array([0.0, 0.15, 0.4, 9.0]))[:, 0], [0, 1, 4, 4])
    assert video.fell_at(t, q) is None
    q[3:] = q[2]
    assert video.fell_at(t, q) == pytest.approx(0.2)
    assert video.gif_fps(15.0) == pytest.approx(100 / 7) and video.gif_fps(20.0) == 20.0


def _clips(ref, t_end: float = 2.0):
    t, q = np.asarray(ref.t), np.asarray(ref.q)
    keep = t <= t_end
    tracking = video.Clip("tracks", t[keep], q[keep])
    seated = video.Clip("stays seated", t[keep], np.repeat(q[:1], keep.sum(), axis=0), "fell at 0.00 s")
    return [tracking, seated], video.Clip("reference", t[keep], q[keep])


def test_frames_differ_over_time_between_controllers_and_with_the_ghost(plant, ref):
    _needs_gl()
    clips, ghost = _clips(ref)
    w, h = 96, 128
    frames = video.render_frames(plant.mj_model, plant.joints, clips, ghost, fps=1.0, width=w, height=h)
    assert frames.shape == (3, h, 2 * w, 3) and frames.dtype == np.uint8
    tracks, seated = frames[..., :w, :], frames[..., w:, :]
    body = slice(h // 5, h - h // 5)  # leave out the labels (the time changes in every frame)

    def diff(a, b):
        return np.abs(a[body].astype(int) - b[body].astype(int)).mean()

    assert diff(tracks[0], tracks[-1]) > 1.0  # it stood up
    assert diff(seated[0], seated[-1]) > 0.5  # the ghost stood up beside the frozen wearer
    assert diff(tracks[-1], seated[-1]) > 1.0  # two controllers, two postures
    no_ghost = video.render_frames(plant.mj_model, plant.joints, clips[1:], None, fps=1.0, width=w, height=h)
    assert diff(no_ghost[0], no_ghost[-1]) == 0.0  # frozen and no ghost: nothing moves
    assert diff(no_ghost[-1], seated[-1]) > 0.5  # the ghost is drawn


def test_gif_is_exact_to_its_palette_and_loops(plant, ref):
    from PIL import Image

    rng = np.random.default_rng(0)
    frames = np.repeat(rng.integers(0, 255, (1, 24, 32, 3), dtype=np.uint8), 4, axis=0)
    frames[1:, 5:9, 5:9] = 0  # a change after the first frame
    frames[3, 0, 0] = 255
    data = video.encode_gif(frames, fps=10.0, colors=31)
    idx, palette = video.quantize(frames, colors=31)
    im = Image.open(io.BytesIO(data))
    assert im.n_frames == 4 and im.info["loop"] == 0 and im.info["duration"] == 100
    for k in range(4):
        im.seek(k)
        np.testing.assert_array_equal(np.asarray(im.convert("RGB")), palette[idx[k]])
    with pytest.raises(ValueError, match="RGB"):
        video.encode_gif(frames[..., 0])
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        video.write_video("x.avi", frames)


# --------------------------------------------------------------------------------------------- in the study
def _fake_study(plant, ref, diverged: bool = True):
    t, q = np.asarray(ref.t)[:1500:10], np.asarray(ref.q)[:1500:10]
    frozen = q.copy()
    frozen[60:] = frozen[59]

    def rollout(qq, div):
        return types.SimpleNamespace(t=t, q=qq, q_ref=q, diverged=np.asarray(div))

    rollouts = {"PID": rollout(frozen, diverged), "LQR": rollout(q + 0.05, False), "Hybrid": rollout(q, False)}
    return types.SimpleNamespace(rollouts=rollouts, scenario=types.SimpleNamespace(plant=plant))


def test_the_study_video_uses_its_own_rollouts(plant, ref):
    res = _fake_study(plant, ref)
    clips, ghost = alpha_report.rollout_clips(res)
    assert [c.name for c in clips] == ["PID", "LQR", "Hybrid"] and ghost.name == "reference"
    assert clips[0].note == f"fell at {float(res.rollouts['PID'].t[59]):.2f} s" and clips[1].note == ""
    _needs_gl()
    v = alpha_report.rollout_video(res)
    assert v.skipped is None and v.data[:6] == b"GIF89a" and v.tiles == ("PID", "LQR", "Hybrid")
    s = alpha_report.video_summary(v)
    assert s["file"] == "rollouts.gif" and s["frames"] == v.frames > 10 and s["bytes"] == len(v.data)


def test_the_study_records_why_a_video_was_skipped(plant, ref, monkeypatch):
    res = _fake_study(plant, ref)
    monkeypatch.setenv("STS_JAX_VIDEO", "0")
    v = alpha_report.rollout_video(res)
    assert v.data is None and v.skipped == "switched off (STS_JAX_VIDEO=0)"
    monkeypatch.delenv("STS_JAX_VIDEO")
    monkeypatch.setattr(video, "unavailable", lambda: "no OpenGL backend: test")
    s = alpha_report.video_summary(alpha_report.rollout_video(res))
    assert s["file"] is None and s["skipped"] == "no OpenGL backend: test" and s["frames"] == 0
    monkeypatch.setattr(video, "unavailable", lambda: None)

    def broken(*a, **k):
        raise RuntimeError("Cannot initialize a EGL device display\nsecond line")

    monkeypatch.setattr(video, "render_frames", broken)
    v = alpha_report.rollout_video(res)
    assert v.skipped == "rendering failed: RuntimeError: Cannot initialize a EGL device display second line"


def test_joint_order_of_the_clips_is_canonical(plant):
    assert plant.joints.names == JOINTS  # Clip.q columns are in this order; the joint map places them in qpos


def test_no_video_switches_the_videos_off_for_one_run_only(monkeypatch):
    from sts_jax import tune

    seen = []

    def run(args):
        seen.append(os.environ.get("STS_JAX_VIDEO"))
        return 0

    monkeypatch.setattr(tune, "_run", run)
    monkeypatch.delenv("STS_JAX_VIDEO", raising=False)
    assert tune.main(["--no-video"]) == 0 and tune.main([]) == 0
    assert seen == ["0", None] and "STS_JAX_VIDEO" not in os.environ
    monkeypatch.setenv("STS_JAX_VIDEO", "1")
    assert tune.main(["--no-video"]) == 0 and os.environ["STS_JAX_VIDEO"] == "1" and seen[-1] == "0"
