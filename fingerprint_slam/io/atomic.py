"""Atomic file writes: a reader sees the old file or the new one, never half of one.

The data goes to a temporary file in the destination's folder (same file system, so the
final ``os.replace`` is atomic), is flushed and fsynced, then renamed over the target, and
the folder is fsynced so that the rename itself survives a power loss.  On any failure
that Python sees the temporary file is removed and the old file is left untouched.

A process killed during a save (SIGKILL, power loss) cannot remove its temporary file.
The temporary file's name carries the writer's process id,
``.<name>.<pid>.<random>.tmp``; each save first removes the temporary files of the same
target whose writer is no longer running, so at most the one of the last interrupted save
is ever left over, and only until the next save.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
from pathlib import Path

__all__ = ["atomic_write_bytes", "atomic_write_text", "stale_temporaries"]


def _temporary_pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"\.{re.escape(name)}\.(\d+)\.[A-Za-z0-9_]+\.tmp")


def _running(pid: int) -> bool:
    """Whether a process with this id exists (on this machine)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process, or an id we cannot test: leave its file alone
    return True


def stale_temporaries(path: str | Path) -> list[Path]:
    """The temporary files left in ``path``'s folder by interrupted saves of ``path``.

    Args:
        path: the target of the saves.

    Returns:
        The temporary files of ``path`` whose writing process is no longer running.
    """
    path = Path(path)
    pattern = _temporary_pattern(path.name)
    try:
        names = os.listdir(path.parent)
    except OSError:
        return []
    stale = []
    for name in names:
        match = pattern.fullmatch(name)
        if match is not None and not _running(int(match.group(1))):
            stale.append(path.parent / name)
    return stale


def _fsync_folder(folder: Path) -> None:
    """Flush the folder's entries (the rename) to disk, where the OS allows it."""
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
    try:
        fd = os.open(folder, flags)
    except OSError:  # e.g. Windows cannot open a folder
        return
    try:
        with contextlib.suppress(OSError):  # some file systems refuse fsync on a folder
            os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (the folder must exist).

    Args:
        path: the file to write; its mode is kept when it exists (0644 otherwise).
        data: the new content.

    Returns:
        None.  On failure the old file is left as it was and the temporary file removed;
        temporary files of earlier interrupted saves of ``path`` are removed first.
    """
    path = Path(path)
    for leftover in stale_temporaries(path):
        with contextlib.suppress(FileNotFoundError):
            leftover.unlink()
    fd, tmp = tempfile.mkstemp(
        prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent
    )
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp makes the file private (0600); keep the target's mode, or a normal one
        mode = stat.S_IMODE(path.stat().st_mode) if path.exists() else 0o644
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_folder(path.parent)


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> None:
    """Replace ``path`` by ``text`` atomically (the folder must exist); see
    :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode(encoding))
