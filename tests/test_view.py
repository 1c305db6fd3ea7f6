"""`python -m sts_jax.view`: reading rollout tables back, its arguments, its headless path and the replay loop."""

import json

import numpy as np
import pytest

from sts_jax import reference, view
from sts_jax.conventions import JOINTS
from sts_jax.plant import model
from sts_jax.report import replay, video


@pytest.fixture(scope="module")
def motion():
    """The first 1.5 s of the shipped reference at 100 Hz: (t s, q rad (N, 6))."""
    ref = reference.load()
    return np.asarray(ref.t)[:1500:10], np.asarray(ref.q)[:1500:10]


def _write_csv(path, t, q, names, scale=1.0, comment=None, extra=None):
    cols = ["time_s", *names, *(extra or {})]
    data = [t, *(q[:, i] * scale for i in range(q.shape[1])), *(extra or {}).values()]
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ([f"# {comment}"] if comment else []) + [",".join(cols)]
    lines += [",".join(f"{x:.12g}" for x in row) for row in np.column_stack(data)]
    path.write_text("\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------------------------------ the reader
def test_reads_radians_degrees_and_the_reference(tmp_path, motion):
    t, q = motion
    rad = _write_csv(tmp_path / "a.csv", t, q, [f"q_{j}" for j in JOINTS])
    clip, ref = replay.read_rollout(rad, "PID")
    assert clip.name == "PID" and ref is None
    np.testing.assert_allclose(clip.q, q, rtol=1e-11)
    names = [f"q_{j}_deg" for j in JOINTS] + [f"q_ref_{j}_deg" for j in JOINTS]
    deg = _write_csv(tmp_path / "b.csv", t, np.hstack([q + 0.1, q]), names, scale=180 / np.pi)
    clip, ref = replay.read_rollout(deg)
    np.testing.assert_allclose(clip.q, q + 0.1, rtol=1e-10)
    np.testing.assert_allclose(ref.q, q, rtol=1e-10)
    # no unit in the names: a comment decides, else the magnitude (sit-to-stand starts ~90 deg flexed)
    bare = [f"{j}" for j in JOINTS]
    commented = _write_csv(tmp_path / "c.csv", t, q, bare, scale=180 / np.pi, comment="units: time s; angles deg")
    np.testing.assert_allclose(replay.read_rollout(commented)[0].q, q, rtol=1e-10)
    guessed = _write_csv(tmp_path / "d.csv", t, q, bare, scale=180 / np.pi)
    np.testing.assert_allclose(replay.read_rollout(guessed)[0].q, q, rtol=1e-10)


def test_reads_sto_one_sided_tables_and_skips_other_columns(tmp_path, motion):
    t, q = motion
    cols = ["time"] + [f"/jointset/{j}/{j.replace('_', '_flexion_')}/value" for j in JOINTS]
    cols += ["/jointset/hip_r/hip_flexion_r/speed"]
    rows = np.column_stack([t, np.rad2deg(q), np.zeros_like(t)])
    body = "\n".join("\t".join(f"{x:.12g}" for x in r) for r in rows)
    sto = tmp_path / "Hybrid.sto"
    sto.write_text("rollout\ninDegrees=yes\nendheader\n" + "\t".join(cols) + "\n" + body + "\n")
    clip, _ = replay.read_rollout(sto)
    assert clip.name == "Hybrid"
    np.testing.assert_allclose(clip.q, q, rtol=1e-10)
    # columns without a side serve both sides (a symmetric table); a side missing from a sided table is an error
    sym = _write_csv(
        tmp_path / "sym.csv", t, q[:, :3], ["hip_rad", "knee_rad", "ankle_rad"], extra={"tau_hip_r": 0 * t}
    )
    np.testing.assert_allclose(replay.read_rollout(sym)[0].q, np.tile(q[:, :3], 2), rtol=1e-11)


@pytest.mark.parametrize(
    "text, message",
    [
        ("a,b\n1,2\n3,4\n5,6\n", "no time column"),
        ("time,hip_r\n0,1\n", "at least two rows"),
        ("time,q_hip_r\n0,1\n0,1\n1,2\n", "must increase"),
        ("time,q_hip_r,q_knee_r\n0,1,1\n1,2,2\n2,3,3\n", "no angle column for ankle_r"),
        ("time,qd_hip_r\n0,1\n1,2\n2,3\n", "no joint-angle columns"),
        ("time,q_hip_r,hip_r_deg\n0,1,1\n1,2,2\n2,3,3\n", "all look like the hip_r angle"),
        ("time,q_hip_r\n0,1\n1,x\n2,3\n", "not a number"),
    ],
)
def test_unreadable_tables_name_the_problem(tmp_path, text, message):
    p = tmp_path / "PID.csv"
    p.write_text(text)
    with pytest.raises(replay.RolloutFileError, match=message):
        replay.read_rollout(p)


# ------------------------------------------------------------------------------------------ the CLI
@pytest.fixture
def study(tmp_path, motion):
    """A study's results folder with two rollout tables and its summary."""
    t, q = motion
    root = tmp_path / "results" / "paper"
    names = [f"q_{j}_rad" for j in JOINTS]
    _write_csv(root / "rollouts" / "PID.csv", t, np.repeat(q[:1], len(t), axis=0), names)
    _write_csv(root / "rollouts" / "Hybrid.csv", t, q, names)
    scenario = {"model": "human_exo", "reference": "default", "t_motion_end_s": 3.0}
    (root / "summary.json").write_text(json.dumps({"scenario": scenario}))
    return root


@pytest.fixture
def headless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert not video.has_display() or not __import__("sys").platform.startswith("linux")


def test_headless_writes_a_gif_instead_of_opening_the_viewer(study, headless, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = view.main([str(study), "--controller", "hybrid"])
    out, err = capsys.readouterr()
    reason = video.unavailable()
    if reason is not None:  # no offscreen rendering here either: one line, exit 1
        assert code == 1 and err.count("\n") == 1 and "no display" in err and reason in err
        pytest.skip(reason)
    assert code == 0 and out.startswith("no display: not opening the viewer; wrote paper_Hybrid.gif")
    assert (tmp_path / "paper_Hybrid.gif").read_bytes()[:6] == b"GIF89a"
    gif = tmp_path / "both.gif"
    assert view.main([str(study), "--gif", str(gif)]) == 0  # every controller side by side
    from PIL import Image

    with Image.open(gif) as im:
        assert im.size == (2 * video.TILE_WIDTH, video.TILE_HEIGHT) and im.n_frames > 10


def test_bad_arguments_are_one_line_and_exit_2(study, headless, tmp_path, capsys):
    assert view.main([str(study), "--controller", "MPC"]) == 2
    err = capsys.readouterr().err
    assert "no such rollout" in err and "Hybrid, PID" in err and err.count("\n") == 1
    assert view.main([str(study.parent), "--controller", "PID"]) == 2  # results/, not a study folder
    assert f"choose a study folder: {study}" in capsys.readouterr().err
    assert view.main([str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert view.main([str(study), "--speed", "0"]) == 2
    (study / "rollouts" / "PID.csv").write_text("time,q_hip_r\n0,1\n1,2\n2,3\n")
    assert view.main([str(study), "--controller", "PID"]) == 2
    assert "no angle column" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        view.main([])


def test_without_rollout_tables_it_points_at_the_studys_gif(tmp_path, headless, capsys):
    old = tmp_path / "old"
    old.mkdir()
    assert view.main([str(old)]) == 2
    assert "regenerate them with `python -m sts_jax.tune`" in capsys.readouterr().err
    (old / "rollouts.gif").write_bytes(b"GIF89a")
    assert view.main([str(old)]) == 0
    assert f"this study's video is {old / 'rollouts.gif'}" in capsys.readouterr().out


def test_with_a_display_it_replays_in_the_passive_viewer(study, motion, monkeypatch):
    calls = {}
    monkeypatch.setattr(video, "has_display", lambda: True)
    monkeypatch.setattr(replay, "replay", lambda m, j, clip, ref, speed, loop: calls.update(clip=clip, ref=ref))
    assert view.main([str(study), "--once"]) == 0
    assert calls["clip"].name == "Hybrid"  # the default controller
    assert calls["ref"] is not None and calls["ref"].name == "reference"  # the shipped reference as the ghost
    assert calls["ref"].t[-1] == pytest.approx(3.999)
    t, q = motion
    _write_csv(study / "rollouts" / "reference.csv", t, q + 0.2, [f"q_{j}" for j in JOINTS])
    assert view.main([str(study), "--controller", "PID"]) == 0
    assert calls["clip"].name == "PID"  # reference.csv is the ghost, not a controller
    np.testing.assert_allclose(calls["ref"].q, q + 0.2, rtol=1e-11)


class _FakeViewer:
    """Stands in for mujoco.viewer's Handle: runs for ``frames`` syncs, records the user scene's ghost."""

    def __init__(self, m, d, frames):
        import contextlib

        import mujoco

        self.m, self.d, self.left = m, d, frames
        self.cam, self.opt = mujoco.MjvCamera(), mujoco.MjvOption()
        self.user_scn = mujoco.MjvScene(m, 200)
        self.lock = contextlib.nullcontext
        self.qpos, self.ghost_geoms = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def is_running(self):
        return self.left > 0

    def sync(self):
        self.left -= 1
        self.qpos.append(self.d.qpos.copy())
        self.ghost_geoms.append(self.user_scn.ngeom)


def test_the_replay_loop_opens_at_the_keyframe_and_plays_the_clip(motion):
    import mujoco

    t, q = motion
    plant = model.load("human_exo")
    now = [0.0]
    fake = {}

    def launch(m, d, **kw):
        fake["v"] = _FakeViewer(m, d, frames=40)
        return fake["v"]

    def sleep(s):
        now[0] += 0.05  # every wait moves the clock 50 ms

    shown = replay.replay(
        plant.mj_model,
        plant.joints,
        video.Clip("Hybrid", t, q),
        video.Clip("reference", t, q),
        speed=2.0,
        loop=False,
        launch=launch,
        clock=lambda: now[0],
        sleep=sleep,
    )
    v = fake["v"]
    key = plant.mj_model.key("seated")
    np.testing.assert_allclose(v.qpos[0], plant.mj_model.key_qpos[key.id])  # first shown: the keyframe
    assert v.cam.type == mujoco.mjtCamera.mjCAMERA_FREE and v.cam.azimuth == 90.0
    assert shown == len(v.qpos) - 1 > 5
    played = np.array(v.qpos[1:])[:, plant.joints.qpos] * plant.joints.sign
    assert np.abs(np.diff(played[:, 1])).max() > 0  # the knee moves
    assert min(v.ghost_geoms[1:]) > 10  # the ghost's moving geoms are in the user scene
    with pytest.raises(ValueError, match="speed"):
        replay.replay(plant.mj_model, plant.joints, video.Clip("x", t, q), speed=0.0, launch=launch)


def test_a_folder_without_rollouts_says_why(tmp_path, headless, capsys):
    """A realism study writes no rollouts, a benchmark folder holds none: neither is told to regenerate them."""
    realism, bench = tmp_path / "realism", tmp_path / "bench"
    realism.mkdir()
    bench.mkdir()
    (realism / "summary.json").write_text('{"study": "realism"}')
    (bench / "cpu_2core_float64.json").write_text("{}")
    assert view.main([str(realism)]) == 2
    err = capsys.readouterr().err
    assert "its study, realism, writes tables and figures, not rollouts" in err and "regenerate" not in err
    assert view.main([str(bench)]) == 2
    assert "these are benchmark results, not rollouts" in capsys.readouterr().err
