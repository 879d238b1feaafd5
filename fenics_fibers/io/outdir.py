"""Output folders of the commands: one run at a time, no stale results beside new ones.

:func:`claim_output` is what every command that writes a result folder (``stretch``,
``solve``, ``study``, ``microrheology``) does before any work starts:

* an empty name (``--out ''``) is refused (it would write into the current folder);
* a lock file (:data:`LOCK_NAME`, holding the process id and host) keeps a second run
  out of a folder a live run is writing; a lock left by a killed run is taken over;
* a folder that already holds results is refused unless the run resumes (``--resume``;
  a study always resumes its own folder) or ``--force`` is given, which first deletes the
  results of the earlier run (only files and folders fenics-fibers writes, see
  :data:`RESULT_PATTERNS`; anything else is kept, with a warning). A folder left by a run
  killed before its first checkpoint (``meta.json`` "running", no checkpoint, no live
  lock) holds nothing to resume and is cleared and reused, with a warning.

Everything is decided on rank 0 and broadcast, so every rank raises the same error.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from fenics_fibers.errors import InputError
from fenics_fibers.io.atomic import ensure_dir

__all__ = ["LOCK_NAME", "RESULT_PATTERNS", "claim_output"]

#: The lock file inside a folder being written.
LOCK_NAME = ".fenics-fibers.lock"

#: Entries of an output folder that fenics-fibers writes (glob patterns); ``--force``
#: deletes these and nothing else.
RESULT_PATTERNS = ("*.csv", "*.jsonl", "*.npz", "*.pvd", "*.png", "*.svg", "*.pdf", "meta.json", "*.vtu",
                   "*.xdmf", "*.h5", "*.tmp*", ".*.tmp*", "fields", "figures", "runs", "networks", "summary", "notes.txt")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def _lock_owner(lock: Path) -> tuple[int, str] | None:
    """(pid, host) of a live run holding ``lock``, or None if there is none (or it died)."""
    try:
        info = json.loads(lock.read_text())
        pid, host = int(info["pid"]), str(info["host"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        return None  # unreadable: a lock torn by a kill while it was written
    if host == socket.gethostname() and not _alive(pid):
        return None
    return pid, host


def _is_result(entry: Path) -> bool:
    return any(entry.match(p) for p in RESULT_PATTERNS)


def _killed_before_checkpoint(folder: Path) -> bool:
    try:
        meta = json.loads((folder / "meta.json").read_text())
    except (OSError, ValueError):
        return False
    return meta.get("status") == "running" and not (folder / "checkpoint.npz").exists()


def _clear(folder: Path, entries: list[Path], field: str, keep: set[Path]) -> None:
    kept = []
    for e in entries:
        if not _is_result(e) or e.resolve() in keep:
            kept.append(e.name)
            continue
        try:
            shutil.rmtree(e) if e.is_dir() and not e.is_symlink() else e.unlink()
        except OSError as exc:
            raise InputError(f"cannot delete an earlier result ({exc.strerror})", file=e, field=field) from None
    if kept:
        warnings.warn(f"{folder}: kept {len(kept)} entries fenics-fibers did not write: "
                      + ", ".join(sorted(kept)[:5]) + (" ..." if len(kept) > 5 else ""), stacklevel=4)


def _claim(path: Any, resume: bool, force: bool, study: bool, field: str, keep: set[Path]) -> Path:
    """Rank 0's part of :func:`claim_output`: checks, clearing, the lock; returns the folder."""
    if resume and force:
        raise InputError("give --resume (continue the run) or --force (replace it), not both", field="--force")
    text = os.fspath(path) if path is not None else ""
    if not str(text).strip():
        raise InputError("the output folder name is empty (it would write into the current folder)",
                         field=field, value=text)
    folder = Path(text)
    if folder.exists() and not folder.is_dir():
        raise InputError("exists and is not a folder", file=folder, field=field)
    lock = folder / LOCK_NAME
    owner = _lock_owner(lock) if folder.is_dir() else None
    if owner is not None:
        raise InputError(f"another fenics-fibers run (process {owner[0]} on {owner[1]}) is writing into this "
                         f"folder; wait for it, or use another {field} (delete {LOCK_NAME} if no run is going)",
                         file=folder, field=field)
    entries = sorted(e for e in folder.iterdir() if e.name != LOCK_NAME) if folder.is_dir() else []
    if entries and force:
        _clear(folder, entries, field, keep)
    elif entries and not resume:
        own_study = study and any((folder / d).is_dir() for d in ("runs", "networks"))
        if not own_study:
            if not study and _killed_before_checkpoint(folder):
                warnings.warn(f"{folder}: an earlier run was killed before its first checkpoint; "
                              "starting it again", stacklevel=4)
                _clear(folder, entries, field, keep)
            else:
                names = ", ".join(e.name for e in entries[:4]) + (" ..." if len(entries) > 4 else "")
                how = "--force to replace them" if study else "--resume to continue that run, or --force to " \
                                                            "replace its results"
                raise InputError(f"the folder already holds {len(entries)} entries ({names}): use {how}",
                                 file=folder, field=field)
    ensure_dir(folder, field)
    with contextlib.suppress(FileNotFoundError):
        if _lock_owner(lock) is None:
            lock.unlink()  # a dead run's lock
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:  # another run took the folder just now
        raise InputError("another fenics-fibers run is starting in this folder", file=folder,
                         field=field) from None
    with os.fdopen(fd, "w") as fh:
        json.dump({"pid": os.getpid(), "host": socket.gethostname()}, fh)
    return folder


@contextlib.contextmanager
def claim_output(path: Any, *, resume: bool = False, force: bool = False, study: bool = False,
                 field: str = "--out", comm: Any = "world", inputs: Any = ()) -> Iterator[Path]:
    """Take an output folder for one run (module docstring), and release it afterwards.

    Args:
        path: The folder (``--out``).
        resume: The run continues the results already in the folder.
        force: Delete the results of an earlier run first.
        study: The folder of a study (which resumes its own runs when started again).
        field: The option named in messages.
        comm: Communicator whose rank 0 decides ("world": COMM_WORLD; None: this process
            alone).
        inputs: Input files of the run (network, scene, study, data): never deleted.

    Yields:
        The folder (created).

    Raises:
        InputError: An empty name, a file in the way, a live run in the folder, earlier
            results without ``resume`` or ``force``, an unwritable folder.
    """
    if comm == "world":
        from fenics_fibers._mpi import COMM_WORLD as comm
    rank = 0 if comm is None else comm.rank
    outcome: Any = None
    created = False
    if rank == 0:
        created = not Path(os.fspath(path)).exists() if path is not None and str(path).strip() else False
        try:
            keep = {Path(os.fspath(f)).resolve() for f in inputs if f}
            outcome = ("ok", _claim(path, resume, force, study, field, keep))
        except InputError as exc:
            outcome = ("error", (exc.message, exc.file, exc.field, exc.value))
    if comm is not None and comm.size > 1:
        outcome = comm.bcast(outcome, root=0)
    if outcome[0] == "error":
        message, file, fld, value = outcome[1]
        raise InputError(message, file=file, field=fld, value=value)
    folder = Path(os.fspath(path))
    failed = True
    try:
        yield folder
        failed = False
        gone = rank == 0 and not (folder / LOCK_NAME).exists()
        if comm is not None and comm.size > 1:
            gone = comm.bcast(gone, root=0)
        if gone:
            raise InputError("the output folder (or its lock file) was deleted while the run was writing it; "
                             "its results are incomplete: run again", file=folder, field=field)
    finally:
        if rank == 0:
            lock = folder / LOCK_NAME
            with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
                if json.loads(lock.read_text())["pid"] == os.getpid():
                    lock.unlink()
            if failed and created:  # a run refused before it wrote anything leaves no folder
                with contextlib.suppress(OSError):
                    folder.rmdir()
