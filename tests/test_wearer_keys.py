"""The wearer's per-segment factors as ``[wearer]`` keys and from an anthropometrics CSV.

At their defaults the keys give today's plant parameters bit for bit; a changed factor changes the model as its
closed form says (checked by native MuJoCo forward kinematics of the model with the parameters written in); bad
keys and bad files stop with one line naming the key, or the file, line and column.
"""

import copy
import re
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.plant import anthropometry as anth
from sts_jax.plant import model
from sts_jax.plant.mjx import apply_params

ROOT = Path(__file__).resolve().parent.parent
CSV = ROOT / "tests" / "data" / "wearer_anthropometrics.csv"
SEG = {s: i for i, s in enumerate(model.SEGMENTS)}


def _before_the_keys(plant, wearer):
    """``scenario.wearer_params`` as it was before the per-segment keys: mass, stature and damping only."""
    p = model.default_params(plant)
    return model.check_params(
        p._replace(
            body_mass=jnp.asarray(wearer.body_mass_kg),
            height_scale=jnp.asarray(wearer.height_m / plant.nominal_height),
            joint_damping=jnp.full(plant.joints.n, wearer.joint_damping_Nms_per_rad),
        )
    )


def _wearer(**keys):
    return config.from_dict({"wearer": keys}).wearer


@pytest.mark.parametrize("plant_name", ["human_exo", "exo"])
def test_defaults_give_todays_plant_params_bit_for_bit(plant_name):
    plant = model.load(plant_name)
    for path in [None, *sorted((ROOT / "tuning").glob("*.toml"))]:
        wearer = config.Config().wearer if path is None else config.load(path).wearer
        new, old = scenario.wearer_params(plant, wearer), _before_the_keys(plant, wearer)
        for field in model.PlantParams._fields:
            a, b = np.asarray(getattr(new, field)), np.asarray(getattr(old, field))
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), (path, field)


def _native(plant, params):
    """The plant's fused native model with ``params`` written in (as the MJX backend writes them)."""
    mx = apply_params(plant, params)
    m = copy.copy(plant.sim_model)  # a copy to write into
    for name in ("body_pos", "body_mass", "body_ipos", "body_iquat", "body_inertia"):
        getattr(m, name)[:] = np.asarray(getattr(mx, name))
    return m


def _anchors(m):
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # qpos = 0: standing
    return {j: d.xanchor[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)].copy() for j in model.JOINTS}


def test_a_longer_shank_moves_the_knee_and_only_the_knee_up():
    plant = model.load("human_exo")
    factors = [1.0] * 8
    factors[SEG["shank"]] = 1.1
    params = scenario.wearer_params(plant, _wearer(segment_length_scale=factors))
    assert float(params.segment_length_scale[SEG["shank"]]) == 1.1
    nominal, longer = _anchors(_native(plant, model.default_params(plant))), _anchors(_native(plant, params))
    for side in ("r", "l"):
        ankle, knee, hip = (longer[f"{j}_{side}"] for j in ("ankle", "knee", "hip"))
        np.testing.assert_allclose(ankle, nominal[f"ankle_{side}"], rtol=0, atol=1e-12)  # welded foot: unchanged
        shank = 1.1 * anth.segment_length("shank", anth.SUBJECT_HEIGHT)  # closed form: 1.1 x de Leva's length
        np.testing.assert_allclose(np.linalg.norm(knee - ankle), shank, rtol=1e-9)
        thigh = np.linalg.norm(nominal[f"hip_{side}"] - nominal[f"knee_{side}"])
        np.testing.assert_allclose(np.linalg.norm(hip - knee), thigh, rtol=1e-9)  # the thigh keeps its length


def test_segment_mass_factors_keep_the_body_mass_and_move_mass_between_segments():
    plant = model.load("human_exo")
    factors = [1.0] * 8
    factors[SEG["thigh"]] = 1.2
    params = scenario.wearer_params(plant, _wearer(segment_mass_scale=factors, body_mass_kg=80.0))
    s = np.asarray(params.segment_mass_scale)
    np.testing.assert_allclose(s[SEG["thigh"]] / s[SEG["shank"]], 1.2, rtol=1e-12)
    exo_and_80kg = float(model.plant_mass(plant, _before_the_keys(plant, _wearer(body_mass_kg=80.0))))
    np.testing.assert_allclose(float(model.plant_mass(plant, params)), exo_and_80kg, rtol=1e-12)


def test_com_and_side_factors_reach_the_plant_params():
    plant = model.load("human_exo")
    com = [1.0] * 8
    com[SEG["trunk"]] = 1.05
    params = scenario.wearer_params(plant, _wearer(segment_com_scale=com, side_mass_scale=[1.05, 0.95]))
    assert np.asarray(params.segment_com_scale).tolist() == com
    assert np.asarray(params.side_mass_scale).tolist() == [1.05, 0.95]
    # The pelvis body's CoM (trunk, head and arms on it) rises: the trunk's CoM moved 5 % further from the hip.
    pelvis = mujoco.mj_name2id(plant.sim_model, mujoco.mjtObj.mjOBJ_BODY, "pelvis_r")
    before = model.body_properties(plant, model.default_params(plant)).com[pelvis]
    after = model.body_properties(plant, params).com[pelvis]
    assert float(after[2]) > float(before[2])


def test_the_anthropometrics_csv_gives_the_same_params_as_the_keys(tmp_path):
    cfg_file = tmp_path / "mine.toml"
    cfg_file.write_text(f'[wearer]\nanthropometrics = "{CSV.relative_to(ROOT)}"\n')
    with pytest.raises(anth.AnthropometricsError, match="not found"):  # relative to the config's folder
        scenario.wearer_factors(config.load(cfg_file).wearer)
    (tmp_path / "tests" / "data").mkdir(parents=True)
    (tmp_path / "tests" / "data" / CSV.name).write_text(CSV.read_text())
    wearer = config.load(cfg_file).wearer
    assert Path(wearer.anthropometrics).is_absolute()
    mass, length, com = ([1.0] * 8 for _ in range(3))
    mass[SEG["thigh"]], length[SEG["shank"]], com[SEG["shank"]], com[SEG["trunk"]] = 1.10, 1.08, 0.98, 1.03
    assert scenario.wearer_factors(wearer) == anth.SegmentFactors(tuple(mass), tuple(length), tuple(com))
    plant = model.load("human_exo")
    by_keys = _wearer(segment_mass_scale=mass, segment_length_scale=length, segment_com_scale=com)
    a, b = scenario.wearer_params(plant, wearer), scenario.wearer_params(plant, by_keys)
    for field in model.PlantParams._fields:
        assert np.array_equal(np.asarray(getattr(a, field)), np.asarray(getattr(b, field))), field


def test_a_csv_may_leave_columns_and_segments_out(tmp_path):
    path = tmp_path / "w.csv"
    path.write_text(
        "\ufeff\n# only the shank (a spreadsheet's byte-order mark first)\nlength_scale,segment\n1.02,shank\n"
    )
    f = anth.read_anthropometrics(path)
    assert f.mass == f.com == (1.0,) * 8 and f.length[SEG["shank"]] == 1.02 and sum(f.length) == 7 + 1.02


@pytest.mark.parametrize(
    "keys, message",
    [
        ({"segment_length_scale": [1.0, 1.1]}, r"^wearer\.segment_length_scale must list 8 factors, one per de Leva"),
        ({"segment_mass_scale": [1.0] * 7 + [0.0]}, r"^wearer\.segment_mass_scale must be > 0, got 0\.0$"),
        ({"segment_com_scale": [1.0] * 7 + [-1.0]}, r"^wearer\.segment_com_scale must be > 0"),
        ({"side_mass_scale": [1.0]}, r"^wearer\.side_mass_scale must list 2 factors, right then left"),
        ({"segment_length_scale": 1.1}, r"^wearer\.segment_length_scale must be a non-empty list of numbers"),
        ({"segment_com_scale": [1.0] * 7 + [float("nan")]}, r"^wearer\.segment_com_scale\[7\] must be a finite"),
        ({"anthropometrics": "wearer.txt"}, r"^wearer\.anthropometrics must name a \.csv file"),
        (
            {"anthropometrics": "w.csv", "segment_length_scale": [1.1] * 8},
            r"^wearer\.anthropometrics and wearer\.segment_length_scale both give segment factors",
        ),
        ({"segment_shank_scale": 1.0}, r"^unknown key wearer\.segment_shank_scale"),
    ],
)
def test_bad_keys_give_one_line_naming_the_key(keys, message):
    with pytest.raises(config.ConfigError, match=message) as e:
        config.from_dict({"wearer": keys})
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    "text, message",
    [
        ("segment,length_scale\nshank,1.1\ncalf,1.0\n", r"line 3, column 'segment': unknown segment 'calf'"),
        ("segment,length_scale\nshank,abc\n", r"line 2, column 'length_scale': 'abc' is not a number"),
        ("segment,mass_scale\n# c\nthigh,-1\n", r"line 3, column 'mass_scale': must be a finite factor > 0, got -1"),
        ("segment,com_scale\nthigh,nan\n", r"line 2, column 'com_scale': must be a finite factor > 0, got nan"),
        ("segment,length_scale\nshank,\n", r"line 2, column 'length_scale': '' is not a number"),
        ("segment,length_scale,width\nshank,1,2\n", r"line 1, column 'width': unknown column; columns are segment"),
        ("segment,length_scale\nshank,1.1\nshank,1.2\n", r"line 3, column 'segment': segment 'shank' listed twice"),
        ("segment,length_scale\nshank,1.1,2\n", r"line 2: 3 fields, the header has 2"),
        ("length_scale,mass_scale\n1,1\n", r"line 1: the header needs column 'segment'"),
        ("# nothing\n\n", r"no header line"),
    ],
)
def test_a_bad_csv_gives_one_line_naming_the_file_line_and_column(tmp_path, text, message):
    path = tmp_path / "wearer.csv"
    path.write_text(text)
    with pytest.raises(anth.AnthropometricsError, match=message) as e:
        anth.read_anthropometrics(path)
    assert str(e.value).startswith(f"{path}: ") and "\n" not in str(e.value)


def test_a_bad_csv_stops_the_scenario_before_any_work(tmp_path, monkeypatch):
    path = tmp_path / "wearer.csv"
    path.write_text("segment,length_scale\nshank,0\n")
    cfg = config.from_dict({"wearer": {"anthropometrics": str(path)}})

    def no_plant(*args, **kwargs):
        raise AssertionError("the plant was loaded before the anthropometrics file was checked")

    monkeypatch.setattr(model, "load", no_plant)
    with pytest.raises(anth.AnthropometricsError, match=r"line 2, column 'length_scale'"):
        scenario.build(cfg)


def test_mjcf_build_writes_the_wearer_that_the_keys_give(tmp_path):
    """``mjcf_build`` with a wearer's mass, stature, CSV and side factors writes a human_exo whose simulated bodies
    are those of the shipped model with the same wearer as ``[wearer]`` keys (native MuJoCo reads both)."""
    from sts_jax.plant import mjcf_build

    out = tmp_path / "mine"
    argv = ["--out", str(out), "--body-mass-kg", "82", "--height-m", "1.81", "--anthropometrics", str(CSV)]
    mjcf_build.main([*argv, "--side-mass-scale", "1.05", "0.95"])
    assert sorted(p.name for p in out.iterdir()) == ["exo.xml", "human_exo.xml"]  # the contact plant: mass, stature
    assert (out / "exo.xml").read_text() == mjcf_build.exo_xml()
    built = model.load(str(out / "human_exo.xml"))
    assert built.nominal_mass == pytest.approx(82.0, rel=1e-8)  # 9 significant digits per body
    shipped = model.load("human_exo")
    keys = _wearer(body_mass_kg=82.0, height_m=1.81, anthropometrics=str(CSV), side_mass_scale=[1.05, 0.95])
    a = _native(shipped, scenario.wearer_params(shipped, keys))
    b = _native(built, model.default_params(built))
    for body in ("shank_r", "thigh_r", "pelvis_r", "shank_l", "thigh_l", "pelvis_l"):
        i, k = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body) for m in (a, b))
        for field in ("body_pos", "body_mass", "body_ipos", "body_inertia"):
            np.testing.assert_allclose(getattr(b, field)[k], getattr(a, field)[i], rtol=1e-7, atol=1e-9, err_msg=body)
    for joint, anchor in _anchors(a).items():
        np.testing.assert_allclose(_anchors(b)[joint], anchor, rtol=0, atol=1e-8, err_msg=joint)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--height-m", "1.8"], "a wearer of your own needs --out"),
        (["--out", "x", "--segment-com-scale", "1", "1"], r"wearer\.segment_com_scale must list 8 factors"),
        (["--out", "x", "--segment-length-scale", *["1.1"] * 8, "--models", "human_exo_contact"], "contact"),
    ],
)
def test_mjcf_build_refuses_a_bad_wearer_in_one_line(argv, message, capsys):
    from sts_jax.plant import mjcf_build

    with pytest.raises(SystemExit):
        mjcf_build.main(argv)
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("python -m sts_jax.plant.mjcf_build: error: ") and re.search(message, err)


def test_the_run_refuses_a_bad_anthropometrics_file_before_any_work(tmp_path):
    """The CLI's preflight names the config and the key of a CSV that cannot be read (one line, no traceback)."""
    from sts_jax import job
    from sts_jax.config import loader

    (tmp_path / "bad.csv").write_text("segment,mass_scale\nthigh,abc\n")
    (tmp_path / "bad.toml").write_text('[wearer]\nanthropometrics = "bad.csv"\n')
    cfg = loader.load(tmp_path / "bad.toml")
    with pytest.raises(job.InputError, match=r"bad\.toml: wearer\.anthropometrics: .*line 2, column 'mass_scale'"):
        job.preflight(cfg, tmp_path / "bad.toml", tmp_path / "out")


def test_the_config_lists_de_levas_segments_in_their_order():
    from sts_jax import conventions
    from sts_jax.plant.anthropometry import DE_LEVA_MALE

    assert tuple(DE_LEVA_MALE) == conventions.SEGMENTS
