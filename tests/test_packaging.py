"""A real non-editable install finds its shipped configs, models and reference without the checkout."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_non_editable_install_runs_outside_the_checkout(tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    code = (
        "import sts_jax, pathlib\n"
        "from sts_jax import config, job, reference\n"
        "from sts_jax.plant import model\n"
        f"assert pathlib.Path(sts_jax.__file__).is_relative_to(pathlib.Path(r'{target}')), sts_jax.__file__\n"
        "names = sorted(p.name for p in job.config_dir().glob('*.toml'))\n"
        "assert names == ['cmaes.toml', 'contact_design.toml', 'contact_robust.toml', 'full_gain.toml', 'paper.toml', "
        "'paper_contact.toml', "
        "'paper_exo.toml', "
        "'phase_alpha.toml', 'realism.toml', 'retuned.toml', 'robust.toml', 'tvlqr.toml', 'wearer_effort.toml'], "
        "names\n"
        "assert config.load(job.config_dir() / 'paper.toml').scenario.name == 'paper'\n"
        "assert model.mjcf_path('human_exo').is_file() and reference.load().q.shape == (4000, 6)\n"
        "assert model.mjcf_path('human_exo_contact').is_file()\n"
        "print('ok')\n"
    )
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
    help_ = subprocess.run(
        [sys.executable, "-m", "sts_jax.tune", "--help"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert help_.returncode == 0 and "--config" in help_.stdout
