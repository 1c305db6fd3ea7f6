"""The contact-designed LQG law in C (estimator, delay queue and motor-lag state included) computes what its
NumPy runtime computes over a native replay's measurements, to 1e-12 relative (tables cut to the first
samples so the source compiles in seconds). Skipped, saying so, without a C compiler."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from sts_jax.export import c_runtime, lqg_c, lqg_runtime

ROOT = Path(__file__).resolve().parents[1]
EXPORTS = ROOT / "results" / "contact_design" / "controllers"
N = 300

pytestmark = pytest.mark.skipif(
    c_runtime.compiler() is None, reason="no C compiler (cc or $CC) on this machine: the C export is not compiled"
)


def measurements(law: lqg_runtime.ContactLQG, n: int) -> np.ndarray:
    """y of the first n samples of the law's own replay on the shipped contact MJCF (noise-free sensors)."""
    m = mujoco.MjModel.from_xml_path(str(ROOT / "mjcf" / "human_exo_contact.xml"))
    nm = lqg_runtime.native_map(law.doc, m)
    d, scratch = mujoco.MjData(m), mujoco.MjData(m)
    d.qpos[nm.qpos], d.qvel[nm.qvel] = law.start_qpos, law.start_qvel  # type: ignore[attr-defined]
    d.qacc_warmstart[nm.qvel] = law.start_warmstart  # type: ignore[attr-defined]
    law.reset()
    held, tau_prev, ys = law.command_ff[: law.delay].copy(), law.U[0].copy(), []
    for k in range(n):
        ys.append(lqg_runtime.measure(m, d, nm, law.heels[k], scratch))
        c = law.command(k, ys[-1])
        queue = np.concatenate([held, np.clip(c, -law.limit, law.limit)[None]])
        tau = (1.0 - law.a) * tau_prev + law.a * queue[0]
        held, tau_prev = queue[1:], tau
        d.ctrl[nm.actuator] = tau * nm.sign
        mujoco.mj_step(m, d)
    return np.array(ys)


@pytest.mark.parametrize("loop", ["ideal", "realistic"])
def test_the_c_lqg_is_the_runtime_over_a_replay(loop, tmp_path):
    path = EXPORTS / f"contact_lqg_{loop}.json"
    law = lqg_runtime.load(path)
    y = measurements(law, N)
    c_law = lqg_c.build(path, tmp_path, samples=N)
    law.reset()
    want = np.array([law.command(k, y[k]) for k in range(N)])
    got = c_law.run(np.arange(N), y)
    keep = N - law.delay  # the cut tables' last samples stand in for the samples past them
    scale = np.abs(want[:keep]).max()
    err = np.abs(got[:keep] - want[:keep]).max() / scale
    print(f"\n{loop}: max |c_C - c_NumPy| / max |c| = {err:.1e} over {keep} samples (delay {law.delay})")
    assert err <= 1e-12 and scale > 1.0
    # one sample at a time, and the estimator's state, agree too
    c_law.reset()
    law.reset()
    for k in range(50):
        np.testing.assert_allclose(c_law.command(k, y[k]), law.command(k, y[k]), rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(c_law.estimate, law.estimate, rtol=1e-10, atol=1e-13)
    assert '#include "contact_lqg_' in (tmp_path / f"contact_lqg_{loop}.c").read_text()[:400]


def test_a_bad_cut_is_one_line(tmp_path):
    with pytest.raises(ValueError, match="samples must be >= 1, got 0"):
        lqg_c.write(EXPORTS / "contact_lqg_ideal.json", tmp_path, samples=0)
