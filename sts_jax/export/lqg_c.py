"""The contact-designed LQG law (format ``sts_jax.contact_lqg/1``) as dependency-free C99, estimator included.

:func:`write` reads an export of :mod:`sts_jax.export.lqg` through :func:`sts_jax.export.lqg_runtime.load` and
writes ``<stem>.h`` and ``<stem>.c``: the law of :class:`~sts_jax.export.lqg_runtime.ContactLQG` (its Kalman
update, the delay's queue, the motor lag's state and the command), with every array as a ``static const
double`` table in C99 hexadecimal literals (bit for bit)::

    sts_contact_lqg_ideal_state s;  sts_contact_lqg_ideal_reset(&s);
    every dt: sts_contact_lqg_ideal_command(&s, k, y, c);   /* y (10): see the export's "measurement" */

``c`` is the unclipped command (N m, the export's joint order); the caller clips it to the limits and sends it,
and computes ``y`` from its sensors (:func:`sts_jax.export.lqg_runtime.measure` says how). The export has no
``safety`` block, so this file enforces none. ``samples`` cuts the tables to the first samples (the whole law
is about 3 million numbers: a 70 MB source that takes the compiler a while); past the last sample the last
sample's arrays are used, as in the runtime.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from sts_jax.export.c_source import _table, prefix_of
from sts_jax.export.lqg_runtime import ContactLQG, load

_LAW = r"""
void P_reset(P_state *s) {
    int i, r;
    for (i = 0; i < NX; ++i) { s->prior[i] = 0.0; s->estimate[i] = 0.0; }
    for (i = 0; i < NU; ++i) s->tau_prev[i] = U[0][i];
    for (r = 0; r < DELAY; ++r)
        for (i = 0; i < NU; ++i) s->held[r][i] = CMD[r < NS ? r : NS - 1][i];
}

void P_command(P_state *s, long k_raw, const double *y, double *c) {
    long k = k_raw < 0 ? 0 : (k_raw > NS - 1 ? NS - 1 : k_raw);
    double innov[NY], post[NX], z[NZ], tau[NU], du[NU], queue0[NU];
    int i, j, r;
    for (j = 0; j < NY; ++j) {
        double cx = 0.0, cp = 0.0;
        for (i = 0; i < NX; ++i) cx += C[j][i] * X[k][i];
        for (i = 0; i < NX; ++i) cp += C[j][i] * s->prior[i];
        innov[j] = (y[j] - cx) - cp;
    }
    for (i = 0; i < NX; ++i) {
        double acc = 0.0;
        for (j = 0; j < NY; ++j) acc += L[k][i][j] * innov[j];
        post[i] = s->prior[i] + acc;
    }
    for (i = 0; i < NX; ++i) z[i] = post[i];
    for (i = 0; i < NU; ++i) z[NX + i] = s->tau_prev[i] - U[k > 0 ? k - 1 : 0][i];
    for (r = 0; r < DELAY; ++r) {
        long kr = k + r < NS - 1 ? k + r : NS - 1;
        for (i = 0; i < NU; ++i) z[NX + NU + NU * r + i] = s->held[r][i] - CMD[kr][i];
    }
    for (i = 0; i < NU; ++i) {
        double acc = 0.0;
        long kd = k + DELAY < NS - 1 ? k + DELAY : NS - 1;
        for (j = 0; j < NZ; ++j) acc += K[k][i][j] * z[j];
        c[i] = CMD[kd][i] - acc;
    }
    for (i = 0; i < NU; ++i) queue0[i] = DELAY > 0 ? s->held[0][i] : c[i];
    for (i = 0; i < NU; ++i) {
        tau[i] = (1.0 - A_LAG[i]) * s->tau_prev[i] + A_LAG[i] * queue0[i];
        du[i] = tau[i] - U[k][i];
    }
    for (i = 0; i < NX; ++i) {
        double acc = 0.0, bcc = 0.0;
        for (j = 0; j < NX; ++j) acc += A[k][i][j] * post[j];
        for (j = 0; j < NU; ++j) bcc += B[k][i][j] * du[j];
        s->prior[i] = acc + bcc;
        s->estimate[i] = post[i];
    }
    for (r = 0; r + 1 < DELAY; ++r)
        for (i = 0; i < NU; ++i) s->held[r][i] = s->held[r + 1][i];
    if (DELAY > 0)
        for (i = 0; i < NU; ++i) s->held[DELAY - 1][i] = c[i];
    for (i = 0; i < NU; ++i) s->tau_prev[i] = tau[i];
}

void P_run(P_state *s, long n, const long *k, const double *y, double *c) {
    long i;
    for (i = 0; i < n; ++i) P_command(s, k[i], y + NY * i, c + NU * i);
}
"""


def write(export: str | os.PathLike, out_dir: str | os.PathLike, samples: int | None = None) -> tuple[Path, Path]:
    """Write ``<stem>.h`` and ``<stem>.c`` of the contact LQG export at ``export`` into ``out_dir``.

    Args:
        export: The export's JSON (its ``.npz`` beside it).
        out_dir: Folder to write into (made if missing).
        samples: Keep only the first ``samples`` control samples (``None``: all).

    Raises:
        ValueError: the export does not load, or ``samples`` < 1.
    """
    law = load(export)
    stem = Path(export).stem
    return write_law(law, out_dir, stem, samples)


def write_law(law: ContactLQG, out_dir: str | os.PathLike, stem: str, samples: int | None = None) -> tuple[Path, Path]:
    """:func:`write` of a loaded law."""
    from sts_jax.fileio import write_text

    n = law.samples if samples is None else min(int(samples), law.samples)
    if n < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    p = prefix_of(stem)
    nx, nu, ny, d = law.X.shape[1], law.U.shape[1], law.C.shape[0], law.delay
    nz = law.K.shape[2]
    if nz != nx + nu + nu * d:
        raise ValueError(f"{stem}: K has {nz} columns, the state z needs {nx + nu + nu * d}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    h, c = out / f"{stem}.h", out / f"{stem}.c"
    joints = ", ".join(law.joints)
    held = f"double held[{max(d, 1)}][{nu}];  /* the commands in the delay's queue, N m */"
    write_text(
        h,
        f"""/* {stem}: the contact-designed LQG law with its estimator, generated by sts_jax.export.lqg_c.
 * y (10): {"; ".join(law.measurement)}. c: N m, joints {joints}. Do not edit. */
#ifndef {p.upper()}_H
#define {p.upper()}_H

#define {p.upper()}_SAMPLES {n}
#define {p.upper()}_NY {ny}
#define {p.upper()}_NU {nu}

typedef struct {{
    double prior[{nx}];     /* the predicted deviation from the nominal X[k] */
    double estimate[{nx}];  /* the last posterior */
    double tau_prev[{nu}];  /* the delivered torque of the last sample, N m */
    {held}
}} {p}_state;

void {p}_reset({p}_state *s);
void {p}_command({p}_state *s, long k, const double *y, double *c);
void {p}_run({p}_state *s, long n, const long *k, const double *y, double *c);

#endif
""",
    )
    parts = [
        f"/* {stem}: generated by sts_jax.export.lqg_c from its export; do not edit. */\n",
        f'#include "{h.name}"\n\n',
        f"#define NX {nx}\n#define NU {nu}\n#define NY {ny}\n#define NZ {nz}\n#define DELAY {d}\n#define NS {n}L\n\n",
        _table("K", law.K[:n]),
        _table("L", law.L[:n]),
        _table("A", law.A[:n]),
        _table("B", law.B[:n]),
        _table("X", law.X[:n]),
        _table("U", law.U[:n]),
        _table("CMD", law.command_ff[:n]),
        _table("C", law.C),
        _table("A_LAG", np.broadcast_to(law.a, (nu,))),
        re.sub(r"\bP_", f"{p}_", _LAW),
    ]
    write_text(c, "".join(parts))
    return h, c


class CContactLQG:
    """The compiled law (a shared library) through ``ctypes``: :meth:`command` as the runtime's, :meth:`run`
    over many samples in one call."""

    def __init__(self, library: Path, prefix: str, law: ContactLQG) -> None:
        import ctypes

        nx, nu, d = law.X.shape[1], law.U.shape[1], law.delay

        class State(ctypes.Structure):
            _fields_ = [
                ("prior", ctypes.c_double * nx),
                ("estimate", ctypes.c_double * nx),
                ("tau_prev", ctypes.c_double * nu),
                ("held", ctypes.c_double * (max(d, 1) * nu)),
            ]

        self._ct, self.nu, self.ny = ctypes, nu, law.C.shape[0]
        self._lib = ctypes.CDLL(str(library))
        self.state = State()
        dp, lg = ctypes.POINTER(ctypes.c_double), ctypes.c_long
        st = ctypes.POINTER(State)
        self._reset = getattr(self._lib, f"{prefix}_reset")
        self._reset.restype, self._reset.argtypes = None, [st]
        self._command = getattr(self._lib, f"{prefix}_command")
        self._command.restype, self._command.argtypes = None, [st, lg, dp, dp]
        self._run = getattr(self._lib, f"{prefix}_run")
        self._run.restype, self._run.argtypes = None, [st, lg, ctypes.POINTER(lg), dp, dp]
        self.reset()

    def reset(self) -> None:
        """The memory at sample 0."""
        self._reset(self._ct.byref(self.state))

    @property
    def estimate(self) -> np.ndarray:
        """The last posterior deviation from the nominal."""
        return np.array(self.state.estimate[:])

    def command(self, k: int, y: np.ndarray) -> np.ndarray:
        """The unclipped command of sample ``k`` (N m) for the measurement ``y``; advances the memory."""
        y = np.ascontiguousarray(y, dtype=np.float64)
        c = np.zeros(self.nu)
        dp = self._ct.POINTER(self._ct.c_double)
        self._command(self._ct.byref(self.state), int(k), y.ctypes.data_as(dp), c.ctypes.data_as(dp))
        return c

    def run(self, k: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`command` over the rows of ``k`` (m,) and ``y`` (m, 10) in one C call: the commands (m, 6)."""
        k = np.ascontiguousarray(k, dtype=np.int64)
        y = np.ascontiguousarray(y, dtype=np.float64)
        if y.shape != (k.size, self.ny):
            raise ValueError(f"y must have shape ({k.size}, {self.ny}), got {y.shape}")
        c = np.zeros((k.size, self.nu))
        dp = self._ct.POINTER(self._ct.c_double)
        kp = k.ctypes.data_as(self._ct.POINTER(self._ct.c_long))
        self._run(self._ct.byref(self.state), k.size, kp, y.ctypes.data_as(dp), c.ctypes.data_as(dp))
        return c


def build(
    export: str | os.PathLike, folder: str | os.PathLike, samples: int | None = None, cc: str | None = None
) -> CContactLQG:
    """Write the C files of the export at ``export`` into ``folder``, compile them (strict C99, -O2) into a
    shared library and load it.

    Raises:
        RuntimeError: no C compiler, or its error.
    """
    import subprocess

    from sts_jax.export.c_runtime import compiler
    from sts_jax.export.c_source import compile_command

    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler: set $CC or put cc on the PATH")
    law = load(export)
    stem = Path(export).stem
    _, source = write_law(law, folder, stem, samples)
    lib = Path(folder) / f"lib{stem}.so"
    out = subprocess.run(compile_command(source, lib, cc), capture_output=True, text=True, check=False)
    if out.returncode:
        raise RuntimeError(f"{cc} failed on {source.name}: {out.stderr.strip()[-2000:]}")
    return CContactLQG(lib, prefix_of(stem), law)


def main(argv: list[str] | None = None) -> int:
    """``python -m sts_jax.export.lqg_c --controller FILE --out DIR [--samples N]``: the C files."""
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="python -m sts_jax.export.lqg_c", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--controller", type=Path, required=True, help="a contact LQG export's JSON")
    p.add_argument("--out", type=Path, required=True, help="folder for <stem>.h and <stem>.c")
    p.add_argument("--samples", type=int, default=None, help="keep the first N control samples (default all)")
    a = p.parse_args(argv)
    try:
        for path in write(a.controller, a.out, a.samples):
            print(path)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
