"""The C law of :mod:`sts_jax.export.c_source`, built with the system C compiler and called through ``ctypes``.

:func:`build` writes an export's C files, compiles them into a shared library (``cc -std=c99 -O2 ... -shared``)
and returns a :class:`CLaw`, whose ``torque``, ``start``, ``step`` and ``reset`` mirror
:class:`sts_jax.export.runtime.ExportedController`'s, and whose :meth:`CLaw.run` runs many samples in one C
call (what the tests compare against the NumPy runtime and the benchmark times). :func:`compiler` finds the
compiler (``$CC``, else ``cc``) or says there is none. Standard library and NumPy only.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from sts_jax.export import c_source
from sts_jax.export.runtime import ExportedController, load

CODES = {v: k for k, v in c_source.FAULTS.items()}
"""Fault kinds by the C law's codes."""


def compiler() -> str | None:
    """The C compiler to use: ``$CC`` or ``cc`` where it is on the ``PATH``, else ``None``."""
    name = os.environ.get("CC", "cc")
    return shutil.which(name)


def state_type(joints: int) -> type[ctypes.Structure]:
    """The ``ctypes`` mirror of the generated ``<prefix>_state`` struct for ``joints`` joints."""

    class State(ctypes.Structure):
        _fields_ = [
            ("integral", ctypes.c_double * joints),
            ("last_torque", ctypes.c_double * joints),
            ("k_last", ctypes.c_long),
            ("has_last", ctypes.c_int),
            ("bad_in_a_row", ctypes.c_int),
            ("tripped", ctypes.c_int),
            ("started", ctypes.c_int),
            ("t_start", ctypes.c_double),
            ("fault_counts", ctypes.c_long * 8),
        ]

    return State


class CLaw:
    """A compiled law: the shared library and its functions, with one ``state`` struct."""

    def __init__(self, library: Path, prefix: str, joints: int, samples: int) -> None:
        self.library, self.prefix, self.n, self.samples = library, prefix, joints, samples
        self._lib = ctypes.CDLL(str(library))
        self.state = state_type(joints)()
        self._state = ctypes.byref(self.state)
        d, i, lg = ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_long
        st = ctypes.POINTER(type(self.state))
        self._torque = self._fn("torque", i, [st, lg, d, d, d])
        self._step = self._fn("step", i, [st, ctypes.c_double, d, d, d])
        self._start = self._fn("start", None, [st, ctypes.c_double])
        self._reset = self._fn("reset", None, [st])
        self._run = self._fn("run", lg, [st, lg, ctypes.POINTER(lg), d, d, d, ctypes.POINTER(i)])
        self.dt = float(ctypes.c_double.in_dll(self._lib, f"{prefix}_dt_s").value)
        self.fault: int = 0
        self.reset()

    def _fn(self, name: str, restype: object, argtypes: list) -> ctypes._CFuncPtr:  # type: ignore[name-defined]
        f = getattr(self._lib, f"{self.prefix}_{name}")
        f.restype, f.argtypes = restype, argtypes
        return f

    @staticmethod
    def _ptr(a: np.ndarray) -> ctypes._Pointer:
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    @property
    def tripped(self) -> str | None:
        """The fault kind that tripped the safe state, or ``None``."""
        return CODES.get(int(self.state.tripped)) if self.state.tripped else None

    @property
    def fault_counts(self) -> dict[str, int]:
        """Faulty samples since :meth:`reset`, by kind (as the runtime's)."""
        return {CODES[c]: int(self.state.fault_counts[c]) for c in CODES if self.state.fault_counts[c]}

    @property
    def integral(self) -> np.ndarray:
        """The PID integrator, rad s."""
        return np.array(self.state.integral[:])

    def reset(self) -> None:
        """The state before the motion."""
        self._reset(self._state)
        self.fault = 0

    def start(self, t: float) -> None:
        """The start command at time ``t`` (s)."""
        self._start(self._state, float(t))

    def torque(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The command of sample ``k`` (N m, (n,)); :attr:`fault` the C law's code (0: none)."""
        q, qd = np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(qd, dtype=np.float64)
        tau = np.zeros(self.n)
        self.fault = int(self._torque(self._state, int(k), self._ptr(q), self._ptr(qd), self._ptr(tau)))
        return tau

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The hardware loop's call at time ``t`` (s): zero torque before the start (:attr:`fault` =
        :data:`~sts_jax.export.c_source.WAITING`), then :meth:`torque` at the phase's sample."""
        q, qd = np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(qd, dtype=np.float64)
        tau = np.zeros(self.n)
        self.fault = int(self._step(self._state, float(t), self._ptr(q), self._ptr(qd), self._ptr(tau)))
        return tau

    def run(self, k: np.ndarray, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``torque`` over the rows of ``k`` (m,), ``q``, ``qd`` (m, n) in one C call: (tau (m, n), codes (m,))."""
        k = np.ascontiguousarray(k, dtype=np.int64)
        q, qd = np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(qd, dtype=np.float64)
        if q.shape != (k.size, self.n) or qd.shape != q.shape:
            raise ValueError(f"q and qd must have shape ({k.size}, {self.n}), got {q.shape}, {qd.shape}")
        tau, codes = np.zeros_like(q), np.zeros(k.size, dtype=np.intc)
        self._run(
            self._state,
            k.size,
            k.ctypes.data_as(ctypes.POINTER(ctypes.c_long)),
            self._ptr(q),
            self._ptr(qd),
            self._ptr(tau),
            codes.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
        )
        return tau, codes


def build_law(ctrl: ExportedController, folder: str | os.PathLike, stem: str, cc: str | None = None) -> CLaw:
    """Write ``ctrl``'s C files into ``folder``, compile them into ``folder/lib<stem>.so`` and load it.

    Raises:
        RuntimeError: no C compiler, or the compiler's error (its last lines).
    """
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError("no C compiler: set $CC or put cc on the PATH")
    _, source = c_source.write_law(ctrl, folder, stem)
    lib = Path(folder) / f"lib{stem}.so"
    out = subprocess.run(c_source.compile_command(source, lib, cc), capture_output=True, text=True, check=False)
    if out.returncode:
        raise RuntimeError(f"{cc} failed on {source.name}: {out.stderr.strip()[-2000:]}")
    return CLaw(lib, c_source.prefix_of(stem), ctrl.tau_limit.size, ctrl.samples)


def build(export: str | os.PathLike, folder: str | os.PathLike, cc: str | None = None) -> CLaw:
    """:func:`build_law` of the export at ``export`` (its JSON), named by its stem."""
    return build_law(load(export), folder, Path(export).stem, cc)
