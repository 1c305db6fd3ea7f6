"""Batches sharded over several devices give the unsharded results, in order (subprocesses: the device count
is fixed when JAX starts)."""

import json
import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import dataclasses, json
    import jax, numpy as np
    jax.config.update("jax_enable_x64", True)
    from sts_jax.controllers import pid_lqr as controllers, linearize, presets
    from sts_jax import scenario
    from sts_jax.tuning import evaluator as tuning
    from sts_jax.loop.rollout import Trajectory
    scn = scenario.build()
    f = scn.trajectory
    scn = dataclasses.replace(scn, trajectory=Trajectory(f.t[:300], f.q[:300], f.qd[:300], f.t_motion_end))
    lin = linearize.linearize(scn.sim, scn.plant_params, scn.q_op)
    base = tuning.as_hybrid(0.5, presets.paper_pid("hybrid_pid"),
                            linearize.design_lqr(lin, *presets.paper_lqr_weights()))
    ev = tuning.Evaluator(scn, controllers.hybrid(), chunk=5)   # 11 rows: padded chunks of 6 on 2 devices
    c = tuning.alpha_grid_search(ev, base, np.linspace(0, 1, 11))
    print(json.dumps({"devices": len(jax.devices()), "chunk": ev.padded_chunk,
                      "rmse": c.rmse_total.tolist(), "effort": c.effort.tolist()}))
""")


def _run(devices: int) -> dict:
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", JAX_PLATFORMS="cpu")
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_sharded_batches_equal_the_unsharded_run():
    one, two = _run(1), _run(2)
    assert one["devices"] == 1 and two["devices"] == 2 and two["chunk"] == 6
    assert two["rmse"] == one["rmse"] and two["effort"] == one["effort"]  # bit for bit, in order
