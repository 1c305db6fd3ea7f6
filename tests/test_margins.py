"""Margins of the sampled, delayed loop (sts_jax.loop.margins): closed forms, python-control, the real plant.

Closed forms (discrete first-order plant x+ = p x + g u, u_k = -k x_{k-d}, c = g k > 0), from the
characteristic polynomial z^d (z - p) + c = 0 and Jury's conditions:

* d = 0: z = p - c, stable iff p - 1 < c < p + 1;
* d = 1: z^2 - p z + c: |c| < 1, 1 - p + c > 0, 1 + p + c > 0, i.e. max(p - 1, -1 - p) < c < 1;
* d = 2: z^3 - p z^2 + c: 1 - p + c > 0, 1 + p - c > 0, |c| < 1, 1 - c^2 > |c p|, i.e.
  max(p - 1, 0) < c < min(1, 1 + p, (sqrt(p^2 + 4) - |p|) / 2) for c > 0;
* p = 1 (an integrator), any d: on |z| = 1, |e^{iw} - 1| = 2 sin(w / 2) = c with phase w (2d + 1) / 2 = pi / 2,
  so stable iff 0 < c < 2 sin(pi / (2 (2d + 1))) (2, 1, 0.618, ... for d = 0, 1, 2).

The gain margin of u = -g k x is then c_high / c, the lower one c_low / c.
"""

import math

import jax

jax.config.update("jax_enable_x64", True)

import control
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from sts_jax.controllers import linearize as L
from sts_jax.controllers import presets
from sts_jax.controllers.pid_lqr import HybridParams, LQRParams, PIDParams
from sts_jax.loop import margins as M

RTOL = 1e-9  # bisection tolerance for the closed-form comparisons


def _c_bounds(p: float, d: int) -> tuple[float, float]:
    """Stable interval (c_low, c_high) of c = g k > 0 from the closed forms in the module docstring."""
    if d == 0:
        return max(p - 1.0, 0.0), p + 1.0
    if d == 1:
        return max(p - 1.0, -1.0 - p, 0.0), 1.0
    if d == 2:
        return max(p - 1.0, 0.0), min(1.0, 1.0 + p, (math.sqrt(p * p + 4.0) - abs(p)) / 2.0)
    raise ValueError(d)


def _scalar(p: float, g: float, k: float):
    return np.array([[p]]), np.array([[g]]), np.array([[k]])


@pytest.mark.parametrize("d", [0, 1, 2])
@pytest.mark.parametrize(
    "p, g, k", [(0.5, 0.2, 1.0), (0.9, 0.05, 4.0), (1.0, 0.1, 3.0), (1.1, 0.3, 1.5), (-0.5, 0.4, 0.5), (0.95, 1.0, 0.3)]
)
def test_first_order_delay_gain_margins_closed_form(p, g, k, d):
    Ad, Bd, K = _scalar(p, g, k)
    c = g * k
    c_low, c_high = _c_bounds(p, d)
    stable = c_low < c < c_high
    rho = M.spectral_radius(M.closed_loop(Ad, Bd, K, dt=1.0, delay_samples=d))
    assert (rho < 1.0) == stable
    # The roots of z^d (z - p) + c directly.
    roots = np.roots(np.concatenate([[1.0, -p], np.zeros(d - 1), [c]]) if d else [1.0, c - p])
    assert rho == pytest.approx(np.max(np.abs(roots)), rel=1e-10)
    gm = M.gain_margin(Ad, Bd, K, dt=1.0, delay_samples=d, rtol=RTOL)
    assert gm.nominal_stable == stable
    if stable:
        assert gm.high == pytest.approx(c_high / c, rel=1e-8)
        assert gm.low == pytest.approx(c_low / c, rel=1e-8, abs=1e-10)
    else:
        assert math.isnan(gm.high) and math.isnan(gm.low)


@pytest.mark.parametrize("c", [1.9, 1.2, 0.9, 0.5, 0.3, 0.1, 0.02])
def test_integrator_delay_margin_closed_form(c):
    """x+ = x + c u, u = -x delayed: stable iff c < 2 sin(pi / (2 (2d + 1)))."""
    Ad, Bd, K = _scalar(1.0, c, 1.0)
    expected = max(d for d in range(-1, 60) if d < 0 or c < 2.0 * math.sin(math.pi / (2 * (2 * d + 1))))
    dm, radii = M.delay_margin(Ad, Bd, K, dt=1.0, d_max=59)
    assert dm == expected
    assert all(r < 1.0 for r in radii[: dm + 1]) and (dm == 59 or radii[-1] >= 1.0)


def test_zoh_closed_forms():
    dt, a, b = 0.01, -3.0, 2.0
    Ad, Bd = M.zoh([[a]], [[b]], dt)
    assert Ad[0, 0] == pytest.approx(math.exp(a * dt), rel=1e-14)
    assert Bd[0, 0] == pytest.approx(b * math.expm1(a * dt) / a, rel=1e-12)
    Ad, Bd = M.zoh([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], dt)  # double integrator
    np.testing.assert_allclose(Ad, [[1.0, dt], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(Bd, [[dt**2 / 2], [dt]], rtol=1e-12)
    T = 0.004  # the lag alone: tau+ = e^{-dt/T} tau + (1 - e^{-dt/T}) u
    Ad, Bd = M.zoh(*M.with_motor_lag(np.zeros((1, 1)), np.ones((1, 1)), T), dt)
    assert Ad[1, 1] == pytest.approx(math.exp(-dt / T), rel=1e-12)
    assert Bd[1, 0] == pytest.approx(-math.expm1(-dt / T), rel=1e-12)
    # A continuous first-order plant gives the discrete closed form with p = e^{a dt}, g = b (e^{a dt} - 1) / a.
    k = 40.0
    p, g = math.exp(a * dt), b * math.expm1(a * dt) / a
    gm = M.gain_margin(*M.zoh([[a]], [[b]], dt), [[k]], dt=dt, rtol=RTOL)
    assert gm.high == pytest.approx((1.0 + p) / (g * k), rel=1e-8) and gm.low == 0.0


def _joint(inertia=0.5, stiffness=40.0, damping=2.0):
    """One joint: I q'' = -stiffness q - damping q' + u (open-loop stable)."""
    return np.array([[0.0, 1.0], [-stiffness / inertia, -damping / inertia]]), np.array([[0.0], [1.0 / inertia]])


@pytest.mark.parametrize("d, motor_tau", [(0, None), (3, None), (1, 0.01)])
def test_against_python_control_siso(d, motor_tau):
    """One joint under PID (integrator state), a delay of d samples and an optional motor lag, sampled at
    10 ms: the closed-loop poles and the gain margin equal python-control's (c2d zoh, feedback,
    stability_margins)."""
    dt, (kp, ki, kd) = 0.01, (30.0, 10.0, 3.0)
    A, B = _joint()
    plant = control.ss(A, B, np.eye(2), np.zeros((2, 1)))
    if motor_tau is not None:
        plant = plant * control.ss(control.tf([1.0], [motor_tau, 1.0]))
    P = control.c2d(plant, dt, method="zoh")
    Kc = control.ss([[1.0]], [[-dt, 0.0]], [[-ki]], [[kp, kd]], dt)  # y = [q, q'] -> -u; state int e dt
    Dz = control.ss(control.tf([1.0], [1.0] + [0.0] * d, dt)) if d else control.ss([], [], [], [[1.0]], dt)
    cl = control.feedback(P * Dz, Kc, sign=-1)
    loop = Kc * P * Dz
    # python-control's phase crossovers, less the spurious one at w = 0 (the integrator's pole at z = 1), and
    # the Nyquist frequency (z = -1), which stability_margins does not test: the smallest one above 1.
    crossings = [g for g in control.stability_margins(loop, method="poly", returnall=True)[0] if g > 1e-3]
    at_nyquist = complex(control.evalfr(loop, -1.0 + 0j))
    if at_nyquist.real < 0 and abs(at_nyquist.imag) < 1e-12:
        crossings.append(-1.0 / at_nyquist.real)
    gm_ref = min(g for g in crossings if g > 1.0)

    Kx, Ki = M.feedback_gains(PIDParams(np.array([kp]), np.array([ki]), np.array([kd])))
    Phi = M.sampled_loop(A, B, dt, Kx, Ki, delay_samples=d, motor_tau=motor_tau)
    assert Phi.shape == (cl.nstates,) * 2
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Phi)), np.sort_complex(cl.poles()), atol=1e-9)
    assert M.spectral_radius(Phi) == pytest.approx(np.max(np.abs(cl.poles())), rel=1e-10)
    sp = M.sampled_plant(A, B, dt, Kx, Ki, motor_tau=motor_tau)
    gm = M.gain_margin(sp.Ad, sp.Bd, sp.Kx, Ki, dt=dt, delay_samples=d, rtol=RTOL, C_int=sp.C_int)
    assert gm.high == pytest.approx(gm_ref, rel=1e-6)
    assert gm.low == 0.0  # integrator: stable for every g in (0, 1]
    # python-control's closed loop with the feedback scaled just below and just above the margin.
    for g, stable in ((gm.high * (1 - 1e-5), True), (gm.high * (1 + 1e-5), False)):
        assert (np.max(np.abs(control.feedback(P * Dz, g * Kc, sign=-1).poles())) < 1.0) == stable


def _synthetic_plant(seed=0):
    """A 6-joint plant with the linearisation's structure [[0, I], [A21, A22]], [[0], [M^-1]], open-loop
    unstable (negative gravity stiffness)."""
    rng = np.random.default_rng(seed)
    Minv = np.linalg.inv(np.diag(rng.uniform(1.0, 10.0, 6)) + 0.1)
    A = np.block([[np.zeros((6, 6)), np.eye(6)], [Minv @ np.diag(rng.uniform(5.0, 50.0, 6)), -0.1 * Minv]])
    B = np.vstack([np.zeros((6, 6)), Minv])
    P = scipy.linalg.solve_continuous_are(A, B, np.diag([200.0] * 6 + [10.0] * 6), 0.1 * np.eye(6))
    K = np.linalg.solve(0.1 * np.eye(6), B.T @ P)
    lin = L.Linearization(jnp.asarray(A), jnp.asarray(B), jnp.zeros(6), jnp.zeros(6))
    pid = PIDParams(jnp.full(6, 300.0), jnp.full(6, 20.0), jnp.full(6, 30.0))
    return lin, pid, LQRParams(jnp.asarray(K), jnp.zeros(6))


def test_hybrid_ends_are_pid_and_lqr_exactly():
    lin, pid, lqr = _synthetic_plant()
    dt = 1e-3
    for alpha, ref in ((0.0, pid), (1.0, lqr)):
        hyb = HybridParams(jnp.asarray(alpha), pid, lqr)
        for d in (0, 2):
            assert np.array_equal(
                M.sampled_loop(lin.A, lin.B, dt, *M.feedback_gains(hyb), delay_samples=d),
                M.sampled_loop(lin.A, lin.B, dt, *M.feedback_gains(ref), delay_samples=d),
            )
        np.testing.assert_equal(M.margins(lin, hyb, dt, d_max=8), M.margins(lin, ref, dt, d_max=8))
        np.testing.assert_equal(M.margins(lin, hyb, dt, 1, 0.003, d_max=8), M.margins(lin, ref, dt, 1, 0.003, d_max=8))
    m = M.margins(lin, lqr, dt, d_max=8)
    assert m.stable and "0 integrator" in m.note
    assert "6 integrator" in M.margins(lin, HybridParams(jnp.asarray(0.5), pid, lqr), dt, d_max=8).note


def test_jnp_version_jits_and_vmaps():
    lin, pid, lqr = _synthetic_plant()
    dt = 1e-3

    @jax.jit
    @jax.vmap
    def rho(alpha):
        Kx, Ki = M.feedback_gains(HybridParams(alpha, pid, lqr), xp=jnp)
        return M.spectral_radius(
            M.sampled_loop(lin.A, lin.B, dt, Kx, Ki, delay_samples=2, motor_tau=0.002, xp=jnp), xp=jnp
        )

    alphas = jnp.linspace(0.0, 1.0, 5)
    expected = [
        M.spectral_radius(
            M.sampled_loop(
                lin.A, lin.B, dt, *M.feedback_gains(HybridParams(a, pid, lqr)), delay_samples=2, motor_tau=0.002
            )
        )
        for a in np.asarray(alphas)
    ]
    np.testing.assert_allclose(rho(alphas), expected, rtol=1e-10)


def test_input_checks():
    A, B = _joint()
    with pytest.raises(ValueError, match="motor_tau"):
        M.with_motor_lag(A, B, 0.0)
    with pytest.raises(ValueError, match="delay_samples"):
        M.closed_loop(A, B, np.ones((1, 2)), dt=0.01, delay_samples=-1)
    with pytest.raises(TypeError):
        M.feedback_gains((1.0, 2.0))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def real(planar_scenario):
    scn = planar_scenario
    lin = L.linearize(scn.sim, scn.plant_params, scn.q_op)
    lqr = L.design_lqr(lin, *presets.paper_lqr_weights())
    pid = presets.paper_pid("pid")
    hyb = HybridParams(jnp.asarray(presets.PAPER_ALPHA), presets.paper_pid("hybrid_pid"), lqr)
    return lin, {"PID": pid, "LQR": lqr, "Hybrid": hyb}, scn


def test_real_plant_paper_presets(real):
    lin, ctrls, _ = real
    dt = 1e-3
    res = {name: M.margins(lin, c, dt) for name, c in ctrls.items()}
    for m in res.values():
        assert math.isfinite(m.spectral_radius) and m.dt == dt
        d = m.to_dict()
        assert isinstance(d["delay_margin_samples"], int) and all(
            isinstance(v, float) for k, v in d.items() if k not in ("delay_margin_samples", "note")
        )
    # The paper PID (Kp 80-150 N m/rad) cannot hold the standing wearer: unstable in continuous time already
    # (the rollout falls too), so it has no margins.
    Kx, Ki = M.feedback_gains(ctrls["PID"])
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    Acl = np.block([[A - B @ Kx, B @ Ki], [-np.eye(6, 12), np.zeros((6, 6))]])
    assert np.linalg.eigvals(Acl).real.max() > 0
    assert not res["PID"].stable and res["PID"].delay_margin_samples == -1 and math.isnan(res["PID"].gain_margin)
    for name in ("LQR", "Hybrid"):
        m = res[name]
        assert m.stable and 0 <= m.delay_margin_samples < M.D_MAX
        assert 0.0 <= m.gain_margin_low < 1.0 < m.gain_margin < M.K_MAX
        # The delay margin is where the loop loses stability: stable at it, unstable one sample later, and the
        # gain margin shrinks towards 1 as the delay grows to it.
        at = M.margins(lin, ctrls[name], dt, m.delay_margin_samples)
        past = M.margins(lin, ctrls[name], dt, m.delay_margin_samples + 1)
        assert at.stable and not past.stable
        assert 1.0 < at.gain_margin < m.gain_margin
    # Hybrid at its ends is PID and LQR (the real plant, the PID preset as its PID part).
    for alpha, ref in ((0.0, "PID"), (1.0, "LQR")):
        hyb = HybridParams(jnp.asarray(alpha), ctrls["PID"], ctrls["LQR"])
        np.testing.assert_equal(M.margins(lin, hyb, dt).to_dict(), res[ref].to_dict())  # NaN == NaN here


def test_real_plant_delay_margin_matches_the_rollout(real):
    """The rollout's delay buffer is the delay modelled here: regulating the standing pose from a 2 mrad
    offset, LQR's error decays at the delay margin and grows one sample past it (3 s, 1 kHz)."""
    from sts_jax.controllers import pid_lqr as C
    from sts_jax.loop.rollout import Loop, LoopParams, Trajectory, rollout_closed_loop

    lin, ctrls, scn = real
    dm = M.margins(lin, ctrls["LQR"], 1e-3).delay_margin_samples
    n = 3000
    q = jnp.broadcast_to(lin.q_op, (n, 6)).at[0].add(0.002)
    ref = Trajectory(jnp.arange(n) * scn.sim.dt, q, jnp.zeros((n, 6)), jnp.asarray(0.0))
    out = jax.jit(
        jax.vmap(
            lambda d: rollout_closed_loop(
                scn.sim,
                C.lqr(),
                ctrls["LQR"],
                scn.plant_params,
                ref,
                loop=Loop(max_delay=dm + 1),
                loop_params=LoopParams(delay_steps=d),
            )
        )
    )(jnp.asarray([dm, dm + 1]))
    dev = np.abs(np.asarray(out.q) - np.asarray(lin.q_op)).max(axis=-1)
    early, late = dev[:, :500].max(axis=1), dev[:, -500:].max(axis=1)
    assert not np.asarray(out.diverged).any()
    assert late[0] < 0.1 * early[0] and late[1] > early[1]
