"""Write files so that a crash never leaves a half-written output behind."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from rollers.core.validate import InputError

LOCK_NAME = ".rollers.lock"


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary file lives in the destination folder so that the final ``os.replace``
    is atomic on POSIX file systems. On any exception the temporary file is removed and
    ``path`` is left untouched (absent, or as it was before).

    Parameters
    ----------
    path : path-like
        The final destination. Its parent folder is created if missing.

    Yields
    ------
    pathlib.Path
        Where the caller writes. It keeps the destination's suffix so that libraries
        which choose a format from the extension still do the right thing.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{final.name}.", suffix=f".part{final.suffix}", dir=final.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    # mkstemp creates 0600; outputs should get the usual permissions (0666 less the umask).
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def check_output_path(
    path: str | os.PathLike[str], *, folder: bool = False, what: str = "output"
) -> Path:
    """Check, before any work, that ``path`` can be written; return it as a Path.

    Writes nothing that stays: a probe file is created and removed in the nearest folder
    that exists, so a read-only or full location fails here, in one line, rather than
    after an hour of tracking. Permission bits are not trusted (``os.access`` says yes to
    root on a read-only mount): only an actual creation proves the folder writable.

    Parameters
    ----------
    path : path-like
        Where a file (or, with ``folder=True``, a folder of files) will be written.
    folder : bool
        ``path`` is an output folder: it may exist as a folder, never as a file.
    what : str
        How to name ``path`` in the message (e.g. ``"--out"``).

    Raises
    ------
    InputError
        If ``path`` exists as the wrong kind (a folder where a file goes, or the other
        way round), if a parent is a file, or if nothing can be created where it goes.
    """
    if not isinstance(path, str | os.PathLike):
        raise InputError(f"{what} must be a path, got {type(path).__name__} {path!r}")
    target = Path(path)
    if str(path) == "":
        raise InputError(f"{what} is an empty path")
    if folder and target.exists() and not target.is_dir():
        raise InputError(f"{what} {target}: exists and is not a folder")
    if not folder and target.is_dir():
        raise InputError(f"{what} {target}: is a folder; give a file name")
    parent = target if folder else target.parent
    existing = parent
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{what} {target}: {existing} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".rollers-probe-", dir=existing)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise InputError(f"{what} {target}: cannot write in {existing} ({reason})") from None
    os.close(fd)
    with contextlib.suppress(FileNotFoundError):
        os.unlink(probe)
    return target


@contextlib.contextmanager
def atomic_outputs(*paths: str | os.PathLike[str]) -> Iterator[tuple[Path, ...]]:
    """Several files that appear together or not at all (e.g. a lattice and its overlay).

    Yields one temporary path per destination (as :func:`atomic_output` does); only when
    the block succeeds are they all renamed into place, one quick rename after the other.
    On any exception every temporary file is removed and every destination is untouched.
    """
    with contextlib.ExitStack() as stack:
        temporaries = tuple(stack.enter_context(atomic_output(p)) for p in paths)
        yield temporaries
    # ExitStack leaves the contexts last-in first-out: every rename happens after the
    # block has fully succeeded, and an exception inside it renames none.


@contextlib.contextmanager
def atomic_folder(
    path: str | os.PathLike[str], *, replace: Callable[[Path], bool] | None = None
) -> Iterator[Path]:
    """Write a folder of outputs that appears whole or not at all.

    Yields a fresh temporary folder beside ``path``. When the block succeeds the folder is
    renamed onto ``path``; on any exception it is deleted and ``path`` is untouched. An
    existing ``path`` is swapped out whole (renamed aside, then deleted), so no stale file
    of an earlier run survives beside the new ones; ``replace`` decides whether an
    existing folder may be replaced at all (checked before the block runs).

    Parameters
    ----------
    path : path-like
        The final folder. Its parent is created if missing.
    replace : callable, optional
        ``replace(path) -> bool`` for an existing ``path``; False raises
        :class:`~rollers.core.InputError` before any work. Default: replace only an
        empty folder.

    Yields
    ------
    pathlib.Path
        The temporary folder to write into.
    """
    final = Path(path)
    if final.exists() and not final.is_dir():
        raise InputError(f"{final}: exists and is not a folder")
    allowed = replace or (lambda folder: not any(folder.iterdir()))
    if final.exists() and not allowed(final):
        raise InputError(
            f"{final}: folder exists and holds files this command did not write; "
            "give a new or empty folder"
        )
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".part", dir=final.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        yield tmp
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".old", dir=final.parent))
            os.rename(final, old / final.name)
            os.rename(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def folder_lock(
    folder: str | os.PathLike[str], *, what: str = "command", name: str = LOCK_NAME
) -> Iterator[Path]:
    """Hold an exclusive lock on an output folder for the duration of the block.

    The lock is a file ``name`` (``.rollers.lock``) holding ``"<host> <pid>"``, created with
    ``O_EXCL``. A lock whose process is gone (killed with SIGKILL) is stale and taken
    over; a live one makes the second writer fail at once with a one-line message
    instead of both computing everything and the last writer winning.

    Raises
    ------
    InputError
        Naming the folder and the holder of the lock.
    """
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    lock = root / name
    owner = f"{socket.gethostname()} {os.getpid()}"
    fd = None
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            if not _lock_is_stale(lock):
                break
            with contextlib.suppress(FileNotFoundError):
                lock.unlink()
    if fd is None:
        holder = lock.read_text(encoding="utf-8", errors="replace").split()
        who = f"process {holder[1]} on {holder[0]}" if len(holder) == 2 else "unknown process"
        raise InputError(
            f"{root}: another {what} is writing here ({who}); wait for it, or "
            f"delete {lock} if it is dead"
        )
    with os.fdopen(fd, "w") as handle:
        handle.write(owner)
    try:
        yield lock
    finally:
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()


def _lock_is_stale(lock: Path) -> bool:
    try:
        host, pid_text = lock.read_text(encoding="utf-8").split()
        pid = int(pid_text)
    except (OSError, ValueError):
        return True  # unreadable, or half-written by a process killed while taking it
    if host != socket.gethostname():
        return False  # a process on another machine cannot be checked
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False
