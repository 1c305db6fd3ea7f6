"""Environment variables this machine cannot honour: one line naming the variable, exit status 2, before any work."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sts_jax import environment

ROOT = Path(__file__).resolve().parents[1]


def test_mujoco_gl_values_are_checked_as_mujoco_checks_them():
    environment.check_mujoco_gl({})
    for ok in ("egl", "OSMesa", "glfw", "disable", ""):
        environment.check_mujoco_gl({"MUJOCO_GL": ok})
    with pytest.raises(environment.EnvironmentFault, match=r"^MUJOCO_GL='vulkan' is not a value MuJoCo knows"):
        environment.check_mujoco_gl({"MUJOCO_GL": "vulkan"})
    assert "cgl" in environment.mujoco_gl_values("Darwin") and "egl" not in environment.mujoco_gl_values("Darwin")


@pytest.mark.parametrize(
    ("variable", "value", "argv", "message"),
    [
        ("MUJOCO_GL", "vulkan", ["sts_jax.tune", "--quick", "--no-video", "--out", "OUT"], "MUJOCO_GL='vulkan'"),
        ("MUJOCO_GL", "vulkan", ["sts_jax.view", "results/paper", "--gif", "OUT/x.gif"], "MUJOCO_GL='vulkan'"),
        ("JAX_PLATFORMS", "cuda", ["sts_jax.tune", "--quick", "--no-video", "--out", "OUT"], "JAX_PLATFORMS='cuda'"),
    ],
)
def test_cli_refuses_an_environment_it_cannot_honour_in_one_line(variable, value, argv, message, tmp_path):
    if variable == "JAX_PLATFORMS":
        pytest.importorskip("jax")
        import jax

        if any(d.platform != "cpu" for d in jax.devices()):  # a machine with a GPU honours it
            pytest.skip("this machine has an accelerator")
    env = {**os.environ, variable: value}
    out = tmp_path / "out"
    args = [a.replace("OUT", str(out)) for a in argv]
    res = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert res.returncode == 2, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["sts_jax.view", "results/paper", "--gif", "OUT/x.avi"],
            "--gif OUT/x.avi: a video is written as .gif or .mp4",
        ),
        (
            ["sts_jax.view", "results/paper", "--gif", "FILE/x.gif"],
            "--gif FILE/x.gif: its folder FILE: exists and is not",
        ),
        (["sts_jax.bench", "--tiny", "--out", "FILE/b.json"], "--out FILE/b.json: its folder FILE: exists and is not"),
    ],
)
def test_cli_refuses_an_output_it_cannot_write_before_any_work(argv, message, tmp_path):
    """A video of an unknown format, or an output under a file: one line, exit 2, nothing written."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    subs = {"OUT": str(tmp_path / "out"), "FILE": str(blocker)}
    args = [a.replace("OUT", subs["OUT"]).replace("FILE", subs["FILE"]) for a in argv]
    res = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 2, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    want = message.replace("OUT", subs["OUT"]).replace("FILE", subs["FILE"])
    assert len(lines) == 1 and lines[0] == f"error: {lines[0][7:]}" and want in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
