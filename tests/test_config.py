"""Tuning configuration: defaults, validation messages that name the key."""

import json
from pathlib import Path

import pytest

from sts_jax.config import loader as config
from sts_jax.report import tables as report

ROOT = Path(__file__).resolve().parent.parent


def _write(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_retuned_toml_equals_dataclass_defaults():
    assert config.load(ROOT / "tuning" / "retuned.toml") == config.Config()


def test_every_shipped_config_loads():
    for path in sorted((ROOT / "tuning").glob("*.toml")):
        cfg = config.load(path)
        assert cfg.scenario.name == path.stem or path.stem == "realism", path


@pytest.mark.parametrize(
    "text, message",
    [
        ("[weights]\nw3 = 1.0\n", r"unknown key weights\.w3"),
        ("[weight]\nw1_per_rad = 1.0\n", r"unknown section \[weight\]"),
        ("[alpha_grid]\nstep = 1.5\n", r"alpha_grid\.step must be in \(0, 1\]"),
        ("[alpha_grid]\nstep = -0.1\n", r"alpha_grid\.step"),
        ("[gradient]\nstarts = [0.5, 1.2]\n", r"gradient\.starts values must lie in \(0, 1\)"),
        ("[weights]\nw2_per_N2m2s = -1e-6\n", r"weights\.w2_per_N2m2s must be >= 0"),
        ('[weights]\nw1_per_rad = "one"\n', r"weights\.w1_per_rad must be a number"),
        ('[scenario]\noperating_point = "middle"\n', r"scenario\.operating_point = 'middle' is not one of"),
        ("[pid_tuning]\nkp_scale = []\n", r"pid_tuning\.kp_scale must be a non-empty list"),
        ("[wearer]\nbody_mass_kg = 0\n", r"wearer\.body_mass_kg must be > 0"),
        ("[weights\n", r"invalid TOML"),
    ],
)
def test_bad_configs_name_the_key(tmp_path, text, message):
    with pytest.raises(config.ConfigError, match=message):
        config.load(_write(tmp_path, text))


def test_partial_file_keeps_defaults_and_quick_overrides(tmp_path):
    cfg = config.load(_write(tmp_path, "[weights]\nw2_per_N2m2s = 2e-6\n"))
    assert cfg.weights.w2_per_N2m2s == 2e-6 and cfg.weights.w1_per_rad == 1.0
    assert cfg.alpha_grid.step == 0.01
    quick = config.load(_write(tmp_path, ""), quick=True)
    assert quick.alpha_grid.step == 0.1 and quick.gradient.steps < cfg.gradient.steps
    json.dumps(config.to_dict(cfg))  # serialisable into summary.json


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(config.ConfigError, match="config file not found"):
        config.load(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    "study",
    [
        "paper",
        "retuned",
        "full_gain",
        "cmaes",
        "robust",
        "tvlqr",
        "phase_alpha",
        "wearer_effort",
        "contact_design",
        "contact_robust",
    ],
)
def test_committed_results_were_made_with_the_shipped_configs(study):
    summary = json.loads((ROOT / "results" / study / "summary.json").read_text())
    shipped = report.to_jsonable(config.to_dict(config.load(ROOT / "tuning" / f"{study}.toml")))
    # The realistic-loop file is stored as an absolute path of the machine that ran it: compare its name.
    ran, ours = summary["config"]["experiment"], shipped["experiment"]
    assert Path(ran.pop("realistic_loop") or ".").name == Path(ours.pop("realistic_loop") or ".").name
    # scenario.contact came after these results; at its default (false: the welded plant) it runs the loop
    # they ran, bit for bit. Results written since carry it.
    if "contact" not in summary["config"]["scenario"] and shipped["scenario"].get("contact") is False:
        del shipped["scenario"]["contact"]
    # A section added after these results (e.g. [contact_design]) is left out of them; at its defaults it
    # changes nothing these studies run.
    defaults = report.to_jsonable(config.to_dict(config.Config()))
    for name in set(shipped) - set(summary["config"]):
        assert shipped.pop(name) == defaults[name], name
    # A [wearer] key added after these results (the per-segment factors, the anthropometrics file) is left out
    # of them; at its default (all 1, no file) the wearer's plant parameters are today's bit for bit.
    for key in set(shipped["wearer"]) - set(summary["config"]["wearer"]):
        assert shipped["wearer"].pop(key) == defaults["wearer"][key], f"wearer.{key}"
    assert summary["config"] == shipped  # as written: inf is null in strict JSON
    assert summary["config_file"] == f"tuning/{study}.toml" and summary["quick"] is False


@pytest.mark.parametrize(
    "text, key",
    [
        ("[alpha_grid]\nstep = 0\n", "alpha_grid.step"),
        ("[pid_tuning]\nkp_scale = []\n", "pid_tuning.kp_scale"),
        ("[gradient]\nsteps = 0\n", "gradient.steps"),
    ],
)
def test_quick_is_applied_after_the_users_values_are_validated(tmp_path, text, key):
    with pytest.raises(config.ConfigError, match=key.replace(".", r"\.")):
        config.load(_write(tmp_path, text), quick=True)


def test_quick_never_adds_a_search_to_a_fixed_protocol():
    paper = config.load(ROOT / "tuning" / "paper.toml", quick=True)
    assert paper.lqr.q_scale == (1.0,) and paper.lqr.rule == "paper" and not paper.pid_tuning.enabled
    assert paper.alpha_grid.step == 0.1


def test_set_overrides_parse_toml_values_and_keep_the_rest():
    paper = config.load(ROOT / "tuning" / "paper.toml")
    sets = [
        "alpha_grid.step=0.05",
        "gradient.starts=[0.3, 0.7]",
        "wearer.allow_implausible=true",
        "sensing.velocity_cutoff_hz=inf",
        "scenario.backend=planar",  # a bare word is a string
        'scenario.reference_flip=["knee"]',
        "scenario.model=mine/exo.xml",  # relative to the working directory, like any path typed there
    ]
    cfg = config.with_overrides(paper, [config.parse_override(t) for t in sets], base=Path("/somewhere"))
    assert cfg.alpha_grid.step == 0.05 and cfg.gradient.starts == (0.3, 0.7) and cfg.wearer.allow_implausible
    assert cfg.sensing.velocity_cutoff_hz == float("inf") and cfg.scenario.backend == "planar"
    assert cfg.scenario.reference_flip == ("knee",) and cfg.scenario.model == str(Path("/somewhere/mine/exo.xml"))
    changed = {"alpha_grid", "gradient", "wearer", "sensing", "scenario"}
    assert all(getattr(cfg, name) == getattr(paper, name) for name in config.SECTIONS if name not in changed)
    assert cfg.scenario.name == "paper" and cfg.gradient.steps == paper.gradient.steps
    quick = config.with_overrides(
        config.load(ROOT / "tuning" / "paper.toml", quick=True),
        [config.parse_override("gradient.steps=100")],
        quick=True,
    )
    assert quick.gradient.steps == config.QUICK["gradient"]["steps"]  # --quick still coarsens a --set value
    for path in sorted((ROOT / "tuning").glob("*.toml")):  # the round trip the overrides ride on
        for q in (False, True):
            c = config.load(path, quick=q)
            assert config.with_overrides(c, [config.parse_override(f"scenario.name={c.scenario.name}")], q) == c


@pytest.mark.parametrize(
    "text, toml",
    [
        ("weights.w3=1", "[weights]\nw3 = 1\n"),
        ("weight.w1_per_rad=1", "[weight]\nw1_per_rad = 1\n"),
        ("alpha_grid.step=2", "[alpha_grid]\nstep = 2\n"),
        ("weights.w1_per_rad=one", '[weights]\nw1_per_rad = "one"\n'),
        ("gradient.steps=1.5", "[gradient]\nsteps = 1.5\n"),
        ("scenario.operating_point=middle", '[scenario]\noperating_point = "middle"\n'),
        ("wearer.height_m=0.3", "[wearer]\nheight_m = 0.3\n"),
        ("weights.w1_per_rad=nan", "[weights]\nw1_per_rad = nan\n"),
    ],
)
def test_a_bad_set_gets_the_files_own_message_naming_the_key(tmp_path, text, toml):
    with pytest.raises(config.ConfigError) as in_file:
        config.load(_write(tmp_path, toml))
    file_message = str(in_file.value).removeprefix(f"{tmp_path / 'c.toml'}: ")
    with pytest.raises(config.ConfigError) as by_set:
        config.with_overrides(config.Config(), [config.parse_override(text)])
    assert str(by_set.value) == f"--set {text}: {file_message}"


@pytest.mark.parametrize(
    "text, message",
    [
        ("alpha_grid.step", r"--set alpha_grid\.step: expected section\.key=value"),
        ("step=0.1", r"--set step=0\.1: expected section\.key=value"),
        ("a.b.c=1", r"expected section\.key=value"),
        ("scenario.reference_flip=[knee]", r"not a TOML value .*'\[\"knee\"\]'"),
    ],
)
def test_a_malformed_set_is_refused_as_it_is_parsed(text, message):
    with pytest.raises(config.ConfigError, match=message):
        config.parse_override(text)


def test_backend_option_runs_the_configs_own_checks():
    """``--backend`` is refused where the same key in the file or through ``--set`` is (the contact plant runs
    on MJX only), so a summary's ``backend`` always says what ran."""
    contact = config.load(config.config_dir() / "paper_contact.toml")
    with pytest.raises(config.ConfigError, match=r"^--backend planar: scenario.contact = true runs on backend 'mjx'"):
        config.with_seed(contact, None, "planar")
    assert config.with_seed(config.load(config.config_dir() / "paper.toml"), 3, "planar").scenario.backend == "planar"


@pytest.mark.parametrize("name", ["../elsewhere", "/tmp/abs", "a/b", "..", "two words"])
def test_scenario_name_cannot_aim_the_default_output_outside_results(name):
    """``scenario.name`` names ``results/<name>``: one folder name, never a path (``--out`` writes anywhere)."""
    with pytest.raises(config.ConfigError, match="must be one folder name"):
        config.from_dict({"scenario": {"name": name}})
    assert config.from_dict({"scenario": {"name": "my_study-2.1"}}).scenario.name == "my_study-2.1"
