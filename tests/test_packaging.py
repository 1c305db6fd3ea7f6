"""A real non-editable install finds its shipped configs, models and reference without the checkout; the wheel
ships them and py.typed; ``python -m sts_jax`` dispatches to the command lines."""

import functools
import subprocess
import sys
import zipfile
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


def test_the_wheel_ships_configs_models_reference_data_and_py_typed(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (wheel,) = tmp_path.glob("sts_jax-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {
        "sts_jax/py.typed",
        "sts_jax/__main__.py",
        *(f"sts_jax/configs/{p.name}" for p in (ROOT / "tuning").glob("*.toml")),
        *(f"sts_jax/mjcf/{p.name}" for p in (ROOT / "mjcf").glob("*.xml")),
        *(f"sts_jax/reference/data/{p.name}" for p in (ROOT / "sts_jax/reference/data").iterdir() if p.is_file()),
    }
    assert len(shipped) > 20 and shipped <= names, sorted(shipped - names)
    (entry_points,) = (n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "sts-jax = sts_jax.__main__:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_python_m_sts_jax_lists_its_subcommands_and_refuses_an_unknown_one():
    run = functools.partial(subprocess.run, cwd=ROOT, capture_output=True, text=True, timeout=120)
    help_ = run([sys.executable, "-m", "sts_jax", "--help"])
    assert help_.returncode == 0, help_.stderr
    listed = [line.split()[0] for line in help_.stdout.splitlines() if line.startswith("  ")]
    assert {"tune", "view", "bench", "mjcf-build", "reference-generate"} <= set(listed), help_.stdout
    unknown = run([sys.executable, "-m", "sts_jax", "tunee"])
    assert unknown.returncode == 2 and len(unknown.stderr.strip().splitlines()) == 1, unknown.stderr
    assert "tunee" in unknown.stderr and "tune" in unknown.stderr
    forwarded = run([sys.executable, "-m", "sts_jax", "tune", "--help"])
    assert forwarded.returncode == 0 and "--config" in forwarded.stdout, forwarded.stderr
