"""Multi-process runs on ``jax.distributed``: start-up from the environment, and the moves between host data and
the global arrays a batch is split into.

Every process of a run holds the same host inputs (configs, scenario, ensembles: all deterministic and seeded)
and runs the same code. A batch (:meth:`~sts_jax.tuning.evaluator.Evaluator.costs`,
:func:`~sts_jax.tuning.ensemble.evaluate`) is laid out over every process's devices
(:func:`~sts_jax.tuning.evaluator.batch_sharding`): :func:`place_batch` builds its global arrays from the host
data (each process fills its own devices' rows), :func:`place_args` replicates the rest of what the jitted
function takes, and after the call :func:`fetch` brings the results back to every process, in batch order.
Everything else (a gradient descent, a linearisation, a single rollout) runs whole on each process. With one
process nothing here changes a run: :func:`place_batch`, :func:`place_args` and :func:`fetch` do what the
evaluator always did.

:func:`initialize` starts a run: ``STS_JAX_COORDINATOR`` (``host:port`` of process 0),
``STS_JAX_NUM_PROCESSES`` and ``STS_JAX_PROCESS_ID``; or ``STS_JAX_DISTRIBUTED=1`` to let JAX detect the
cluster (SLURM's ``srun``, Open MPI, ...; JAX's own ``JAX_COORDINATOR_ADDRESS`` is read too). CPU collectives
go through gloo.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator, Mapping
from typing import Any

import jax
import numpy as np

COORDINATOR_ENV = "STS_JAX_COORDINATOR"
"""``host:port`` of process 0's coordinator service (every process names the same)."""
NUM_PROCESSES_ENV = "STS_JAX_NUM_PROCESSES"
"""How many processes the run has."""
PROCESS_ID_ENV = "STS_JAX_PROCESS_ID"
"""This process's id, ``0`` to ``STS_JAX_NUM_PROCESSES - 1`` (0 writes the results)."""
INIT_TIMEOUT_ENV = "STS_JAX_INIT_TIMEOUT_S"
"""How long a process waits for the run to assemble, s (default :data:`INIT_TIMEOUT_S`): a process other than
0 first waits this long for the coordinator's port to answer, then refuses in one line; JAX is given as long."""
INIT_TIMEOUT_S = 120
"""Default of :data:`INIT_TIMEOUT_ENV`, s (JAX's own is 300 s, and ends in a crash dump)."""
DETECT_ENV = "STS_JAX_DISTRIBUTED"
"""``1``: start ``jax.distributed`` with whatever JAX detects (SLURM, Open MPI, ...) for the unset values;
``0``: never start it, whatever else is set."""


def requested(environ: Mapping[str, str] | None = None) -> bool:
    """Whether the environment asks for a multi-process run (:data:`COORDINATOR_ENV` or :data:`DETECT_ENV`)."""
    env = os.environ if environ is None else environ
    switch = env.get(DETECT_ENV, "").strip().lower()
    if switch in ("0", "false", "no", "off"):
        return False
    return switch in ("1", "true", "yes", "on") or bool(env.get(COORDINATOR_ENV, "").strip())


def settings(environ: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The arguments of ``jax.distributed.initialize`` the environment gives (only those it sets).

    With :data:`COORDINATOR_ENV` set, :data:`NUM_PROCESSES_ENV` and :data:`PROCESS_ID_ENV` must be set too
    (JAX's cluster detection fills nothing in then); a value that is not a valid number raises ``ValueError``
    naming the variable."""
    env = os.environ if environ is None else environ
    out: dict[str, Any] = {}
    coordinator = env.get(COORDINATOR_ENV, "").strip()
    if coordinator:
        if ":" not in coordinator:
            raise ValueError(f"{COORDINATOR_ENV}={coordinator!r}: give host:port of process 0")
        out["coordinator_address"] = coordinator
    for name, key in ((NUM_PROCESSES_ENV, "num_processes"), (PROCESS_ID_ENV, "process_id")):
        text = env.get(name, "").strip()
        if not text:
            if coordinator:
                raise ValueError(f"{COORDINATOR_ENV} is set but {name} is not: set both it and the other")
            continue
        try:
            out[key] = int(text)
        except ValueError:
            raise ValueError(f"{name}={text!r}: not a whole number") from None
    n, i = out.get("num_processes"), out.get("process_id")
    if n is not None and n < 1:
        raise ValueError(f"{NUM_PROCESSES_ENV}={n}: at least 1")
    if i is not None and (i < 0 or (n is not None and i >= n)):
        raise ValueError(f"{PROCESS_ID_ENV}={i}: must be 0 to {NUM_PROCESSES_ENV} - 1")
    return out


_WHO = ("coordinator_address", "num_processes", "process_id", "cluster_detection_method")
"""Arguments of ``jax.distributed.initialize`` that say which run this process joins."""


def initialize(environ: Mapping[str, str] | None = None, **kwargs: Any) -> bool:
    """Start ``jax.distributed`` where the environment asks for it (:func:`requested`) or ``kwargs`` say which
    run to join; return whether this run spans several processes.

    Call it before any JAX computation. ``kwargs`` go to ``jax.distributed.initialize`` over the environment's
    values (:func:`settings`): ``coordinator_address``, ``num_processes``, ``process_id`` or
    ``cluster_detection_method`` start it whatever the environment says; others (``local_device_ids``,
    ``initialization_timeout``, ``shutdown_timeout_seconds``, ...) only apply where it starts. CPU collectives
    are set to gloo. A second call starts nothing and says whether the first made a multi-process run."""
    if jax.distributed.is_initialized():
        return jax.process_count() > 1
    if not any(k in kwargs for k in _WHO) and not requested(environ):
        return False
    args = {**settings(environ), **kwargs}
    timeout = args.setdefault("initialization_timeout", init_timeout(environ))
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    with _terminable():
        if args.get("process_id", 0) != 0 and "coordinator_address" in args:
            wait_for_coordinator(str(args["coordinator_address"]), float(timeout))
        jax.distributed.initialize(**args)
    return jax.process_count() > 1


def init_timeout(environ: Mapping[str, str] | None = None) -> int:
    """:data:`INIT_TIMEOUT_ENV` in whole seconds (``ValueError`` naming it for a value that is not > 0)."""
    env = os.environ if environ is None else environ
    text = env.get(INIT_TIMEOUT_ENV, "").strip()
    if not text:
        return INIT_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{INIT_TIMEOUT_ENV}={text!r}: not a number of seconds") from None
    if not value > 0 or value != value or value == float("inf"):
        raise ValueError(f"{INIT_TIMEOUT_ENV}={text!r}: must be a finite number of seconds > 0")
    return max(1, round(value))


def wait_for_coordinator(address: str, timeout_s: float, poll_s: float = 0.5) -> None:
    """Wait until something listens at ``address`` (``host:port``), at most ``timeout_s`` s; ``ValueError`` (one
    line naming the address and :data:`COORDINATOR_ENV`) if nothing does. JAX's own wait cannot be stopped and
    ends in an abort, so a process that is not the coordinator waits here first."""
    host, _, port = address.rpartition(":")
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host.strip("[]") or "localhost", int(port)), timeout=min(poll_s, 5.0)):
                return
        except (OSError, ValueError):
            if time.monotonic() >= deadline:
                raise ValueError(
                    f"{COORDINATOR_ENV}={address}: nothing answers there after {timeout_s:g} s (is process 0 "
                    f"running, and the port open?); {INIT_TIMEOUT_ENV} sets the wait"
                ) from None
            time.sleep(poll_s)


@contextlib.contextmanager
def _terminable() -> Iterator[None]:
    """SIGTERM's default action for the block: nothing is written yet, and a Python handler (the CLI's) cannot
    run while JAX waits inside its C++ runtime, so the signal would otherwise be held until JAX gives up."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def multi_process() -> bool:
    """Whether this JAX runtime spans several processes (``jax.process_count() > 1``)."""
    return jax.process_count() > 1


def is_primary() -> bool:
    """Whether this is process 0: the one that writes a run's results."""
    return jax.process_index() == 0


def any_process(flag: bool) -> bool:
    """Whether ``flag`` holds on any process (every process must call it; one process: ``flag``)."""
    if not multi_process():
        return bool(flag)
    from jax.experimental import multihost_utils

    return bool(np.any(multihost_utils.process_allgather(np.asarray([bool(flag)], dtype=np.int32), tiled=True)))


def batch_devices() -> list[Any]:
    """The devices a batch is split over: every process's (``jax.devices()``) in a multi-process run, else this
    process's own (``jax.local_devices()``)."""
    return list(jax.devices() if multi_process() else jax.local_devices())


def _is_key(x: Any) -> bool:
    return isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _global(x: Any, sharding: jax.sharding.Sharding) -> jax.Array:
    """One global array from host data every process holds equal (each process fills its own devices)."""
    if _is_key(x):  # a typed PRNG key: its raw data laid out, then wrapped again
        return jax.random.wrap_key_data(_global(jax.random.key_data(x), sharding), impl=jax.random.key_impl(x))
    if getattr(x, "weak_type", False) and not x.committed:
        # make_array_from_callback drops a weak type, which would change type promotion inside the function
        # (and so the numbers): device_put keeps it (and checks that every process holds the same value).
        return jax.device_put(x, sharding)
    a = np.asarray(x)
    return jax.make_array_from_callback(a.shape, sharding, lambda index: a[index])


def place_batch(batch: Any, sharding: jax.sharding.NamedSharding) -> Any:
    """A batch (leading axis a multiple of the mesh size) split along its leading axis over ``sharding``.

    One process: ``device_put`` on ``sharding`` where it has more than one device, else as it is (as the
    evaluator always did). Several: global arrays built from each process's (equal) host data."""
    if not multi_process():
        return jax.device_put(batch, sharding) if sharding.mesh.size > 1 else batch
    return jax.tree.map(lambda x: _global(x, sharding), batch)


def place_args(args: Any, sharding: jax.sharding.NamedSharding) -> Any:
    """Everything else a sharded batch call takes (scenario, trajectory, keys): as it is in one process;
    replicated on every device of ``sharding``'s mesh in several, so that no process-local array is passed."""
    if not multi_process():
        return args
    replicated = jax.sharding.NamedSharding(sharding.mesh, jax.sharding.PartitionSpec())
    return jax.tree.map(lambda x: _global(x, replicated), args)


def fetch(tree: Any) -> Any:
    """Results of a sharded call as numpy arrays on every process, in batch order (one process: ``np.asarray``
    of each leaf; several: gathered from every process, ``process_allgather``)."""
    if not multi_process():
        return jax.tree.map(np.asarray, tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)
