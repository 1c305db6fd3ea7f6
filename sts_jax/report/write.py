"""The one way results reach disk: a whole run's files staged, then swapped in at once.

A run (one study, or the default job's two studies and their side-by-side files) gives its complete summary
and a table ``{relative path: renderer}``. :func:`write_run` renders every file into a staging folder beside
``out_dir`` (``.<name>.staging-<pid>``), writes ``summary.json`` last, and only then swaps the staged
entries into ``out_dir``:

* The swap is journalled: the list of entries is written to ``.<name>.swap.json`` first, the old entries are
  renamed into a backup folder, the new ones renamed in, then the journal and the backup are removed.
  SIGINT and SIGTERM are held during those renames (milliseconds), so a signal lands before the swap
  (``out_dir`` exactly as it was) or after it (the new run complete). After a hard kill inside the swap the
  next run finishes it from the journal (the staged tree was complete before the journal was written).
* What a run owns in ``out_dir`` is recorded in ``out_dir/.sts_jax-manifest.json``. Entries the previous
  run owned and this one does not write (files of an earlier, different study) are removed by the swap;
  entries nobody recorded (a user's own files, another study's sub-folder) are left alone.
* A lock (``.<name>.lock`` beside ``out_dir``, ``fcntl.flock``) refuses a second concurrent run into the
  same ``out_dir`` with :class:`OutputBusy`; it is released when the process ends, however it ends. A run
  takes it before its first rollout (:func:`sts_jax.job.run` holds it over the computation and the write,
  and passes ``lock=False``), so the second run is refused at once, not after computing everything.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import signal
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from sts_jax.report.clock import Clock
from sts_jax.report.tables import write_json

MANIFEST = ".sts_jax-manifest.json"
"""The file in ``out_dir`` that lists the entries the last run wrote there."""

Renderer = Callable[[Path], Any]
"""Writes one file at the path it is given (its return value is ignored)."""


class OutputBusy(RuntimeError):
    """Another run holds the lock of this output folder."""


class OutputError(OSError):
    """The output folder cannot be written (checked before any work by :func:`check_writable`)."""


def _sibling(out_dir: Path, suffix: str) -> Path:
    return out_dir.parent / f".{out_dir.name}.{suffix}"


def check_writable(out_dir: Path) -> None:
    """Raise :class:`OutputError` unless ``out_dir`` can hold a run's results: it is a folder or can be made,
    and its staging folder can be created (and removed again) beside it. Nothing is left behind."""
    out_dir = Path(out_dir)
    try:  # a name the system refuses (too long, say) fails already here, in stat
        if out_dir.exists() and not out_dir.is_dir():
            raise OutputError(f"--out {out_dir}: exists and is not a folder")
        for p in out_dir.parents:
            if p.exists() and not p.is_dir():
                raise OutputError(f"--out {out_dir}: {p} is not a folder")
            if p.exists():
                break
        made = [p for p in [out_dir.parent, *out_dir.parent.parents] if not p.exists()]
    except OutputError:
        raise
    except OSError as e:
        raise OutputError(f"--out {out_dir}: cannot write there ({e.strerror or e})") from None
    probe = _sibling(out_dir, f"staging-{os.getpid()}-probe")
    try:
        probe.mkdir(parents=True)
        probe.rmdir()
        if out_dir.exists() and not os.access(out_dir, os.W_OK | os.X_OK):
            raise PermissionError(f"{out_dir} is not writable")
    except OSError as e:
        raise OutputError(f"--out {out_dir}: cannot write there ({e.strerror or e})") from None
    finally:
        for p in made:  # the deepest first: remove only the folders the probe made
            with contextlib.suppress(OSError):
                p.rmdir()


def check_file_writable(path: Path, option: str = "--out") -> None:
    """Raise :class:`OutputError` (one line, naming ``option`` and ``path``) unless a file can be written at
    ``path``: it is not a folder, and its folder is one or can be made (:func:`check_writable`). Nothing is
    left behind."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a folder, not a file")
    try:
        check_writable(path.parent)
    except OutputError as e:
        raise OutputError(f"{option} {path}: its folder {path.parent}: {str(e).split(': ', 1)[-1]}") from None


@contextlib.contextmanager
def locked(out_dir: Path) -> Iterator[None]:
    """Hold the output folder's lock for the block; :class:`OutputBusy` if another process holds it.

    The lock is ``.<name>.lock`` beside the folder, removed when the block ends: it is unlinked while still held,
    and a process that locked a file since unlinked (its path now names another, or none) takes the lock anew,
    so two runs never both hold it."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    lock = _sibling(out_dir, "lock")
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputBusy(
                f"--out {out_dir}: another run (pid {other}) is writing there; wait for it or choose another folder"
            ) from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder before us removed this file: lock the one the path names now
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)  # still held: nobody else can hold this file, and a newcomer makes a new one
        os.close(fd)


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists (one of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def recover(out_dir: Path) -> None:
    """Finish a swap a hard kill interrupted (from its journal) and remove staging folders of dead runs."""
    out_dir = Path(out_dir)
    journal = _sibling(out_dir, "swap.json")
    if journal.is_file():
        _swap(out_dir, json.loads(journal.read_text()))
    for stage in out_dir.parent.glob(f".{out_dir.name}.staging-*"):
        try:
            pid = int(stage.name.split("staging-", 1)[1].split("-", 1)[0])
        except ValueError:
            continue
        if pid != os.getpid() and not pid_alive(pid):
            shutil.rmtree(stage, ignore_errors=True)


def written_by(out_dir: Path, pid: int) -> bool:
    """Whether the run now in ``out_dir`` was swapped in by process ``pid`` (read from its manifest)."""
    try:
        return json.loads((Path(out_dir) / MANIFEST).read_text()).get("pid") == pid
    except (OSError, ValueError, AttributeError):
        return False


def _owned(out_dir: Path) -> list[str]:
    try:
        return list(json.loads((out_dir / MANIFEST).read_text())["entries"])
    except (OSError, ValueError, KeyError, TypeError):
        return []


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _swap(out_dir: Path, plan: Mapping[str, Any]) -> None:
    """Move the staged entries of ``plan`` in (idempotent: safe to repeat after a kill at any point)."""
    stage, backup = Path(plan["stage"]), Path(plan["backup"])
    out_dir.mkdir(parents=True, exist_ok=True)
    backup.mkdir(exist_ok=True)
    for name in plan["remove"]:
        if (out_dir / name).exists() or (out_dir / name).is_symlink():
            os.replace(out_dir / name, backup / name)
    for name in plan["entries"]:
        if (stage / name).exists():
            if (out_dir / name).exists() and not (backup / name).exists():
                os.replace(out_dir / name, backup / name)
            elif (out_dir / name).exists():
                _remove(out_dir / name)
            os.replace(stage / name, out_dir / name)
    _sibling(out_dir, "swap.json").unlink(missing_ok=True)
    shutil.rmtree(backup, ignore_errors=True)
    shutil.rmtree(stage, ignore_errors=True)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def write_run(out_dir: Path, summary: Mapping[str, Any], files: Mapping[str, Renderer], lock: bool = True) -> None:
    """Render ``files`` and ``summary.json`` into a staging folder, then swap them into ``out_dir`` at once.

    Args:
        out_dir: The run's output folder (made if missing).
        summary: The run's complete summary, written as ``summary.json`` (the last file staged). Where it
            has ``stage_times_s`` (a :meth:`~sts_jax.report.clock.Clock.stage_times` mapping), the written
            copy adds ``write_files_s``: the time rendering ``files`` took (the figures, tables and CSVs).
        files: ``{relative path: renderer}``; a path may name a sub-folder (``"paper/fig4_tracking.png"``):
            the sub-folder is then one entry of ``out_dir``, replaced as a whole.
        lock: Take the folder's lock (:func:`locked`) for the write; ``False`` where the caller holds it.

    A failure or a signal before the swap leaves ``out_dir`` exactly as it was; see the module docstring.
    """
    out_dir = Path(out_dir)
    with locked(out_dir) if lock else contextlib.nullcontext():
        recover(out_dir)
        stage = _sibling(out_dir, f"staging-{os.getpid()}")
        if stage.exists():
            shutil.rmtree(stage)
        stage.mkdir(parents=True)
        try:
            clock = Clock()
            for rel, render in files.items():
                path = stage / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                render(path)
            if isinstance(summary.get("stage_times_s"), Mapping):
                clock.mark("write_files_s")
                times = {**summary["stage_times_s"], "write_files_s": clock.stage_times()["write_files_s"]}
                summary = {**summary, "stage_times_s": times}
            write_json(stage / "summary.json", summary)
            entries = sorted({Path(rel).parts[0] for rel in files} | {"summary.json", MANIFEST})
            write_json(stage / MANIFEST, {"schema": "sts_jax.manifest/1", "pid": os.getpid(), "entries": entries})
            remove = sorted(set(_owned(out_dir)) - set(entries))
            plan = {
                "stage": str(stage),
                "backup": str(_sibling(out_dir, f"backup-{os.getpid()}")),
                "entries": entries,
                "remove": remove,
            }
            with _signals_held():
                write_json(_sibling(out_dir, "swap.json"), plan)
                _swap(out_dir, plan)
        finally:
            if not _sibling(out_dir, "swap.json").exists():
                shutil.rmtree(stage, ignore_errors=True)
