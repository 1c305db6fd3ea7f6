"""Tests for sts_jax.loop.metrics (SPEC §6 tracking metrics)."""

import jax

jax.config.update("jax_enable_x64", True)

import control
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from sts_jax.loop import metrics

DT = 1e-3
T_REC = np.arange(4000) * DT  # 0 .. 3.999 s, motion 0..3 s + 1 s hold


def underdamped(t, zeta, wn):
    wd = wn * np.sqrt(1 - zeta**2)
    phi = np.arccos(zeta)
    return 1 - np.exp(-zeta * wn * t) / np.sqrt(1 - zeta**2) * np.sin(wd * t + phi)


def min_jerk(t, q0, qf, duration=3.0):
    s = np.clip(t / duration, 0.0, 1.0)[:, None]
    return q0 + (qf - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)


# --------------------------------------------------------------------------- step_info


@pytest.mark.parametrize("zeta,wn", [(0.3, 5.0), (0.6, 8.0)])
def test_second_order_analytic(zeta, wn):
    t = np.arange(0, 6.0, DT)
    y = underdamped(t, zeta, wn)
    si = metrics.step_info(t, y, yf=1.0, t_from=None)

    os_true = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    assert abs(float(si.overshoot_pct) - os_true) < 0.05

    tp = np.pi / (wn * np.sqrt(1 - zeta**2))  # y is monotone on [0, tp]
    t10 = brentq(lambda x: underdamped(x, zeta, wn) - 0.1, 0.0, tp)
    t90 = brentq(lambda x: underdamped(x, zeta, wn) - 0.9, 0.0, tp)
    assert abs(float(si.rise_time) - (t90 - t10)) < 1e-3

    fine = np.arange(0, 6.0, 1e-6)
    outside = np.abs(underdamped(fine, zeta, wn) - 1.0) > 0.02
    ts_true = fine[np.nonzero(outside)[0][-1]]
    assert abs(float(si.settling_time) - ts_true) < 2e-3


def test_rise_time_is_interpolated():
    # Ramp 0 -> 1 over 1 s sampled coarsely; 10-90 % rise is exactly 0.8 s only with interpolation.
    t = np.arange(0, 2.0, 0.03)
    y = np.clip(t, 0, 1)
    si = metrics.step_info(t, y, yf=1.0, t_from=None)
    assert abs(float(si.rise_time) - 0.8) < 1e-9
    assert float(si.overshoot_pct) == 0.0


@pytest.mark.parametrize(
    "num,den",
    [([50.0], [1.0, 4.0, 25.0]), ([3.0], np.polymul([1.0, 1.2, 1.0], [0.2, 1.0]))],
)
def test_matches_python_control(num, den):
    t = np.linspace(0, 12, 2401)  # dt = 5 ms
    dt = t[1] - t[0]
    y = np.squeeze(control.step_response(control.tf(num, den), t).outputs)
    ref = control.step_info(y, T=t, SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9))
    si = metrics.step_info(t, y, t_from=t[0])  # y0 = y[0] = 0, yf = y[-1], as python-control
    # Same sample-based max -> identical overshoot.
    assert float(si.overshoot_pct) == pytest.approx(ref["Overshoot"], abs=1e-9)
    # python-control picks whole samples; we interpolate: rise within 2 dt, settling within 1 dt.
    assert abs(float(si.rise_time) - ref["RiseTime"]) <= 2 * dt
    assert abs(float(si.settling_time) - ref["SettlingTime"]) <= dt + 1e-12


def test_negative_excursion_mirrors_positive():
    t = np.arange(0, 6.0, DT)
    step = underdamped(t, 0.35, 6.0)
    y0 = 1.2
    pos = y0 + 0.8 * step
    neg = y0 - 0.8 * step
    y = np.stack([pos, neg], axis=1)
    si = metrics.step_info(t, y, yf=np.array([2.0, 0.4]), t_from=None)
    for field in si:
        assert np.all(np.isfinite(field))
        np.testing.assert_allclose(field[1], field[0], rtol=1e-10, atol=1e-12)
    assert float(si.overshoot_pct[0]) > 10.0


def _tail(t, motion_end_value, tail):
    """0 -> motion_end_value ramp on [0, 3] s, then `tail(t - 3)` for t > 3."""
    y = np.where(t <= 3.0, motion_end_value * t / 3.0, 0.0)
    return np.where(t > 3.0, tail(t - 3.0), y)


def test_settling_from_motion_end():
    tau = 0.2 / np.log(5.0)  # 0.1 exp(-x/tau) hits the 2 % band at x = 0.2 s
    y_settle = _tail(T_REC, 1.1, lambda x: 1 + 0.1 * np.exp(-x / tau))
    y_inside = _tail(T_REC, 1.01, lambda x: 1 + 0.01 * np.exp(-x))
    y_never = _tail(T_REC, 1.0, lambda x: 1 + 0.1 * np.sin(2 * np.pi * 1.7 * x))

    def bump(x):
        return 1 + np.where((x > 0.5) & (x < 0.6), 0.05, 0.0)

    y_bump = _tail(T_REC, 1.0, bump)
    y = np.stack([y_settle, y_inside, y_never, y_bump], axis=1)
    st = np.asarray(metrics.step_info(T_REC, y, yf=1.0).settling_time)  # default t_from = 3.0
    assert st[0] == pytest.approx(0.2, abs=1e-4)
    assert st[1] == 0.0
    assert np.isnan(st[2])
    assert st[3] == pytest.approx(0.6, abs=DT)
    # Classic (from t[0]) settling time of the first signal is 3.2 s.
    assert float(metrics.step_info(T_REC, y_settle, yf=1.0, t_from=None).settling_time) == pytest.approx(3.2, abs=1e-4)


def test_degenerate_excursion_is_nan():
    y = np.stack([np.full_like(T_REC, 0.7), 0.7 + 0.3 * np.sin(np.pi * T_REC / 3.999)], axis=1)
    si = metrics.step_info(T_REC, y)  # yf == y0 for both columns
    for field in si:
        assert np.all(np.isnan(np.asarray(field)))
    si1 = metrics.step_info(T_REC, y[:, 0])
    assert all(jnp.ndim(f) == 0 and np.isnan(float(f)) for f in si1)


# --------------------------------------------------------------------------- error / effort


def test_constant_offset_errors():
    q_ref = min_jerk(T_REC, np.array([0.1, -1.5, 1.6]), np.array([0.0, 0.0, 0.1]))
    c = -0.05
    q = q_ref + c
    for fn in (metrics.rmse, metrics.mae, metrics.peak_abs_error):
        out = fn(q, q_ref, t=T_REC)
        assert out.shape == (3,)
        np.testing.assert_allclose(out, abs(c), rtol=1e-12)
    assert float(metrics.rmse_total(q, q_ref, t=T_REC)) == pytest.approx(abs(c), rel=1e-12)


def test_motion_mask_and_pooled_rmse():
    m = metrics.motion_mask(T_REC, 3.0)
    assert int(m.sum()) == 3001 and bool(m[3000]) and not bool(m[3001])
    rng = np.random.default_rng(0)
    q_ref = rng.normal(size=(4000, 3))
    q = q_ref + rng.normal(size=(4000, 3)) * np.array([0.01, 0.02, 0.03])
    q[3001:] += 10.0  # hold-phase error must be ignored by the default window
    r = metrics.rmse(q, q_ref, t=T_REC)
    e = (q_ref - q)[:3001]
    np.testing.assert_allclose(r, np.sqrt(np.mean(e**2, axis=0)), rtol=1e-12)
    pooled = metrics.rmse_total(q, q_ref, t=T_REC)
    assert float(pooled) == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-12)
    assert float(pooled) == pytest.approx(float(jnp.sqrt(jnp.mean(r**2))), rel=1e-12)
    np.testing.assert_allclose(metrics.mae(q, q_ref, m), np.mean(np.abs(e), axis=0), rtol=1e-12)
    np.testing.assert_allclose(metrics.peak_abs_error(q, q_ref, m), np.max(np.abs(e), axis=0))


def test_effort_peak_and_composite():
    tau = np.stack([np.full_like(T_REC, 2.0), -3.0 * np.ones_like(T_REC)], axis=1)
    # (4 + 9) N^2 m^2 * 4000 samples * 1 ms = 52 N^2 m^2 s
    assert float(metrics.effort(T_REC, tau)) == pytest.approx(52.0, rel=1e-12)
    m = metrics.motion_mask(T_REC)
    assert float(metrics.effort(T_REC, tau, m)) == pytest.approx(13.0 * 3001 * DT, rel=1e-12)
    tau[100, 1] = -7.0
    np.testing.assert_allclose(metrics.peak_torque(tau), [2.0, 7.0])
    assert float(metrics.composite_index(0.1, 52.0, 10.0, 0.01)) == pytest.approx(1.52)


# --------------------------------------------------------------------------- jit / vmap / grad


def _rollout(seed):
    rng = np.random.default_rng(seed)
    q0 = np.array([1.6, -1.6, 0.2]) + 0.05 * rng.normal(size=3)
    qf = np.array([0.0, 0.0, 0.0]) + 0.05 * rng.normal(size=3)
    q_ref = min_jerk(T_REC, q0, qf)
    lag = int(rng.integers(20, 80))
    q = np.concatenate([np.repeat(q_ref[:1], lag, 0), q_ref[:-lag]])
    q = q + 0.02 * (qf - q0) * np.exp(-(T_REC[:, None] - 3.0).clip(0) * 5) * (T_REC[:, None] > 3.0)
    tau = 30 * (q_ref - q) + rng.normal(size=q.shape)
    return q, q_ref, tau


def test_jit_vmap_matches_loop():
    batch = [_rollout(s) for s in range(3)]
    Q, QR, TAU = (np.stack(x) for x in zip(*batch))
    f = jax.jit(jax.vmap(metrics.tracking_metrics, in_axes=(None, 0, 0, 0)))
    out = f(T_REC, Q, QR, TAU)
    assert out.rmse.shape == (3, 3) and out.rmse_total.shape == (3,) and out.effort.shape == (3,)
    for i, (q, q_ref, tau) in enumerate(batch):
        ref = metrics.tracking_metrics(T_REC, q, q_ref, tau)
        for name, a, b in zip(metrics.TrackingMetrics._fields, out, ref):
            np.testing.assert_allclose(a[i], b, rtol=1e-10, atol=1e-12, equal_nan=True, err_msg=name)
    assert np.all(np.isfinite(out.rise_time)) and np.all(np.isfinite(out.settling_time))


def test_grad_composite_matches_finite_difference():
    q, q_ref, _ = _rollout(7)
    t = jnp.asarray(T_REC)

    def J(a):
        qa = a * q
        tau = 30.0 * (q_ref - qa)
        m = metrics.tracking_metrics(t, qa, q_ref, tau)
        return metrics.composite_index(m.rmse_total, m.effort, 10.0, 0.05)

    a0, h = 1.03, 1e-6
    g = jax.grad(J)(a0)
    fd = (J(a0 + h) - J(a0 - h)) / (2 * h)
    assert np.isfinite(float(g)) and abs(float(g)) > 1e-3
    assert float(g) == pytest.approx(float(fd), rel=1e-6)
    # Zero error: gradient of the pooled RMS is finite (0), not NaN.
    g0 = jax.grad(lambda a: metrics.rmse_total(a * q_ref, q_ref))(1.0)
    assert float(g0) == 0.0
