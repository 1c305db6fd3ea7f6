"""Property-based tests (hypothesis): the trajectory loader and the config loader never crash with anything but
their own errors; the tracking metrics keep their algebraic properties.

Examples are kept few (60 each, no deadline) so the suite stays fast on a shared machine; set
``STS_FUZZ_EXAMPLES`` (e.g. 2000) for a longer search.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import fields
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sts_jax import conventions
from sts_jax.config import loader as config
from sts_jax.loop import metrics
from sts_jax.reference import ReferenceFileError, load_file
from sts_jax.reference.io import ANGLE_NAMES, FILE_SUFFIXES, TIME_NAMES

N_EXAMPLES = int(os.environ.get("STS_FUZZ_EXAMPLES", "60"))
FAST = settings(max_examples=N_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# ----------------------------------------------------------------------------------------------------
# The trajectory loader: a Reference with finite (T, 6) arrays, or ReferenceFileError; nothing else

SUFFIXES = [*FILE_SUFFIXES, *(s.upper() for s in FILE_SUFFIXES), ".xlsx", ""]
ANGLE_COLUMNS = [
    f"{alias}{side}{unit}"
    for aliases in ANGLE_NAMES.values()
    for alias in aliases
    for side in ("", "_r", "_l")
    for unit in ("", "_deg", "_rad")
]
HEADER_NAMES = st.one_of(
    st.sampled_from(
        [
            *TIME_NAMES,
            "TIME",
            *ANGLE_COLUMNS,
            "pelvis_tilt",
            "/jointset/knee_r/knee_angle_r/value",
            "/jointset/knee_r/knee_angle_r/speed",
        ]
    ),
    st.text(max_size=12),
)
LOAD_OPTIONS = st.fixed_dictionaries(
    {
        "in_degrees": st.sampled_from([None, True, False]),
        "duration": st.sampled_from([None, 3.0]),
        "cutoff_hz": st.sampled_from([6.0, None]),
        "fs": st.sampled_from([1000.0, 200.0]),
    }
)


def _load_or_refuse(content: bytes, suffix: str, options: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"fuzz{suffix}"
        path.write_bytes(content)
        try:
            ref = load_file(path, **options)
        except ReferenceFileError as e:
            assert str(e) and "\n" not in str(e), repr(str(e))
            return
    T = ref.t.shape[0]
    assert ref.t.shape == (T,) and T >= 2
    for a in (ref.q, ref.qd, ref.qdd):
        assert a.shape == (T, 6)
        assert np.isfinite(a).all()
    assert np.isfinite(ref.t).all() and math.isfinite(ref.t_motion_end)


@FAST
@given(content=st.binary(max_size=600), suffix=st.sampled_from(SUFFIXES), options=LOAD_OPTIONS)
def test_loader_fuzz_random_bytes(content, suffix, options):
    _load_or_refuse(content, suffix, options)


CSV_TOKENS = st.one_of(
    st.sampled_from(
        [
            ",",
            ",",
            "\t",
            " ",
            "#",
            "endheader",
            "inDegrees=yes",
            "inDegrees=no",
            "nan",
            "inf",
            "-",
            "e",
            ".",
            "1e400",
            "0",
            "1",
            "90",
            "0.5",
            "\r",
            "\ufeff",
            *TIME_NAMES,
            *ANGLE_COLUMNS[:12],
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=5),
)


@FAST
@given(
    lines=st.lists(st.lists(CSV_TOKENS, max_size=8).map("".join), max_size=12),
    suffix=st.sampled_from(SUFFIXES),
    options=LOAD_OPTIONS,
)
def test_loader_fuzz_csvish_text(lines, suffix, options):
    _load_or_refuse("\n".join(lines).encode("utf-8", "surrogatepass"), suffix, options)


EXTRA_NAMES = st.sampled_from(["pelvis_tilt", "/jointset/knee_r/knee_angle_r/speed", "lumbar", "hip_moment"])


def _angle_column(joint: str, unit: str) -> st.SearchStrategy[str]:
    return st.builds(
        lambda a, side: a + side + unit, st.sampled_from(ANGLE_NAMES[joint]), st.sampled_from(["", "_r", "_l"])
    )


def _lines_to_file(draw, header: list[str], rows: list[list[float]], suffix: str) -> tuple[bytes, str]:
    sep = draw(st.sampled_from([",", "\t", " "]))
    lines = []
    if suffix.lower() in (".sto", ".mot") and draw(st.integers(0, 4)) > 0:
        lines += ["fuzz", f"inDegrees={draw(st.sampled_from(['yes', 'no']))}", "endheader"]
    lines.append(sep.join(header))
    lines += [sep.join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines).encode("utf-8", "surrogatepass"), suffix


@st.composite
def numeric_tables(draw) -> tuple[bytes, str]:
    """Random column names (real and made up) over random numbers."""
    header = draw(st.lists(HEADER_NAMES, min_size=1, max_size=8))
    cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**6), 10**6))
    rows = [[draw(cells) for _ in header] for _ in range(draw(st.integers(0, 12)))]
    return _lines_to_file(draw, header, rows, draw(st.sampled_from(SUFFIXES)))


@st.composite
def trajectory_tables(draw) -> tuple[bytes, str]:
    """Well-formed files (time and each joint in random order, extra columns) with times and angles at the
    edges of what is plausible: most reach the unit checks and the processing."""
    unit = draw(st.sampled_from(["_deg", "_rad", "", "_DEG"]))
    header = [draw(st.sampled_from(TIME_NAMES)), *(draw(_angle_column(j, unit)) for j in ANGLE_NAMES)]
    header = draw(st.permutations(header + draw(st.lists(EXTRA_NAMES, max_size=2))))
    n = draw(st.integers(4, 25))
    t0 = draw(st.sampled_from([0.0, -1.0, 1e3, 1e-9]))
    scale = draw(st.sampled_from([1e-9, 1e-4, 0.01, 0.1, 0.5, 5.0]))
    steps = draw(hnp.arrays(np.float64, n, elements=st.floats(1e-3, 1.0))) * scale
    t = t0 + np.cumsum(steps)
    amp = draw(st.one_of(st.floats(0.01, 3.0), st.floats(3.0, 400.0)))
    noise = draw(hnp.arrays(np.float64, (n, len(header)), elements=st.floats(-0.05, 0.05)))
    s = 0.5 * (1.0 + np.cos(np.pi * (t - t[0]) / (t[-1] - t[0])))
    rows = [
        [t[i] if name.lower() in TIME_NAMES else amp * (s[i] + noise[i, k]) for k, name in enumerate(header)]
        for i in range(n)
    ]
    return _lines_to_file(draw, header, rows, draw(st.sampled_from([*FILE_SUFFIXES, ".CSV", ".Sto"])))


@FAST
@given(table=trajectory_tables(), options=LOAD_OPTIONS)
def test_loader_fuzz_trajectory_tables(table, options):
    content, suffix = table
    _load_or_refuse(content, suffix, options)


@FAST
@given(table=numeric_tables(), options=LOAD_OPTIONS)
@example(
    table=(b"time,hip_deg,knee_deg,ankle_deg\n0,90,90,10\n1e-300,80,80,9\n1,1,1,1\n2,0,0,0\n", ".csv"),
    options={"in_degrees": None, "duration": 3.0, "cutoff_hz": 6.0, "fs": 1000.0},
)
@example(
    table=(b"time,hip_rad,knee_rad,ankle_rad\n0,1,1,0.1\n5e-324,1,1,0.1\n1e-323,0,0,0\n2e-323,0,0,0\n", ".csv"),
    options={"in_degrees": None, "duration": 3.0, "cutoff_hz": 6.0, "fs": 1000.0},
)
def test_loader_fuzz_numeric_tables(table, options):
    content, suffix = table
    _load_or_refuse(content, suffix, options)


# ----------------------------------------------------------------------------------------------------
# Metrics (pure jax.numpy; float64 from conftest)

SHAPES = st.sampled_from([(6, 1), (7, 3), (9, 6)])
VALUES = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


@st.composite
def tracking(draw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    shape = draw(SHAPES)
    q = draw(hnp.arrays(np.float64, shape, elements=VALUES))
    q_ref = draw(hnp.arrays(np.float64, shape, elements=VALUES))
    mask = draw(hnp.arrays(np.bool_, shape[0]))
    mask[draw(st.integers(0, shape[0] - 1))] = True  # never empty (an empty mask gives NaN by definition)
    return q, q_ref, mask


def _f(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


@FAST
@given(data=tracking())
def test_metrics_error_orderings(data):
    q, q_ref, mask = data
    for m in (None, mask):
        rmse, mae, peak = (_f(f(q, q_ref, m)) for f in (metrics.rmse, metrics.mae, metrics.peak_abs_error))
        assert np.all(mae >= 0.0)
        assert np.all(rmse >= mae - 1e-12)
        assert np.all(peak >= rmse - 1e-12)


@FAST
@given(data=tracking(), shift=VALUES, per_joint=st.booleans())
def test_rmse_zero_on_itself_and_shift_invariant(data, shift, per_joint):
    q, q_ref, mask = data
    np.testing.assert_array_equal(_f(metrics.rmse(q_ref, q_ref, mask)), 0.0)
    c = shift * np.linspace(-1.0, 1.0, q.shape[1]) if per_joint else shift
    np.testing.assert_allclose(
        _f(metrics.rmse(q + c, q_ref + c, mask)), _f(metrics.rmse(q, q_ref, mask)), rtol=1e-9, atol=1e-12
    )


@FAST
@given(data=tracking())
def test_rmse_total_is_the_joint_mean_of_squares(data):
    q, q_ref, mask = data
    total = float(metrics.rmse_total(q, q_ref, mask))
    per_joint = _f(metrics.rmse(q, q_ref, mask))
    assert total**2 == pytest.approx(float(np.mean(per_joint**2)), rel=1e-9, abs=1e-12)


@FAST
@given(shape=SHAPES, dt=st.floats(1e-3, 0.1), t0=st.floats(-5.0, 5.0), data=st.data())
def test_step_info_bounds(shape, dt, t0, data):
    t = t0 + dt * np.arange(shape[0])
    y = data.draw(hnp.arrays(np.float64, shape, elements=VALUES))
    info = metrics.step_info(t, y, t_from=None)
    rise, overshoot = _f(info.rise_time), _f(info.overshoot_pct)
    span = t[-1] - t[0]
    assert np.all(np.isnan(rise) | ((rise >= -1e-12) & (rise <= span + 1e-12)))
    assert np.all(np.isnan(overshoot) | (overshoot >= 0.0))


@FAST
@given(shape=SHAPES, dt=st.floats(1e-4, 0.1), data=st.data())
def test_effort_is_quadratic_in_torque(shape, dt, data):
    t = dt * np.arange(shape[0])
    tau = data.draw(hnp.arrays(np.float64, shape, elements=st.floats(-500.0, 500.0)))
    e1, e2 = float(metrics.effort(t, tau)), float(metrics.effort(t, 2.0 * tau))
    assert e1 >= 0.0
    assert e2 == pytest.approx(4.0 * e1, rel=1e-12, abs=1e-300)


# ----------------------------------------------------------------------------------------------------
# The TOML config loader: from_dict gives a Config or raises ConfigError; nothing else

SECTIONS: dict[str, dict[str, Any]] = {name: get_type_hints(cls) for name, cls in get_type_hints(config.Config).items()}
STRINGS = sorted(
    {v for allowed in config.CHOICES.values() for v in allowed}
    | set(conventions.MODELS)
    | {"", " ", "plant.xml", "default", "adam"}
)


def _typed(typ: Any, big_ints: bool, subnormals: bool) -> st.SearchStrategy:
    """Values of the key's own type (so validation is reached), at the edges of their range."""
    ints = st.integers(-(10**400), 10**400) if big_ints else st.integers(-(2**63), 2**63 - 1)  # TOML: 64-bit
    floats = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=subnormals)
    if typ is bool:
        return st.booleans()
    if typ is int:
        return ints
    if typ is float:
        return st.one_of(floats, ints, st.sampled_from([0.0, 0.01, 0.5, 1.0, 1e-8, 1e-4]))
    if typ is str:
        return st.one_of(st.sampled_from(STRINGS), st.text(max_size=8))
    if typ == tuple[float, ...]:
        return st.lists(_typed(float, big_ints, subnormals), max_size=4)
    if typ == tuple[str, ...]:
        return st.lists(_typed(str, big_ints, subnormals), max_size=3)
    return st.nothing()


ANY_VALUE = st.recursive(
    st.one_of(
        st.integers(), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6), st.booleans(), st.none()
    ),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)


@st.composite
def config_dicts(draw, big_ints: bool = True, subnormals: bool = True) -> dict[str, Any]:
    """Nested dicts of the real sections and keys (values mostly of the right type) plus random ones."""
    data: dict[Any, Any] = {}
    for name in draw(st.lists(st.sampled_from(sorted(SECTIONS)), unique=True, max_size=5)):
        if draw(st.integers(0, 19)) == 0:
            data[name] = draw(ANY_VALUE)  # a section that is not a table
            continue
        keys = SECTIONS[name]
        section: dict[Any, Any] = {}
        for key in draw(st.lists(st.sampled_from(sorted(keys)), unique=True, max_size=len(keys))):
            typed = draw(st.integers(0, 4)) > 0
            section[key] = draw(_typed(keys[key], big_ints, subnormals) if typed else ANY_VALUE)
        if draw(st.integers(0, 9)) == 0:
            section[draw(st.text(max_size=6))] = draw(ANY_VALUE)
        data[name] = section
    if draw(st.integers(0, 9)) == 0:
        data[draw(st.one_of(st.text(max_size=6), st.integers()))] = draw(ANY_VALUE)
    return data


def _config_or_error(data: dict[str, Any], quick: bool) -> None:
    try:
        cfg = config.from_dict(data, quick=quick)
    except config.ConfigError as e:
        assert str(e)
        return
    assert isinstance(cfg, config.Config)
    assert [f.name for f in fields(cfg)] == list(SECTIONS)


@settings(FAST, report_multiple_bugs=False)
@given(data=config_dicts(), quick=st.booleans())
@example(data={"weights": {"w1_per_rad": 10**400}}, quick=False)
@example(data={"alpha_grid": {"step": 5e-324}}, quick=False)
@example(data={"realism": {"alpha_step": 4e-309}}, quick=False)
def test_config_fuzz(data, quick):
    _config_or_error(data, quick)


@FAST
@given(data=config_dicts(big_ints=False, subnormals=False), quick=st.booleans())
def test_config_fuzz_toml_ranges(data, quick):
    """As above within TOML's 64-bit integers and without subnormal floats (passes today)."""
    _config_or_error(data, quick)
