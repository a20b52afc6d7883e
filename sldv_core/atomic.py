"""Atomic file writes: a temporary file in the same folder, fsync, then rename.

Every file sldv writes whole (scanner TOML, scan lists, target CSV, reports,
UFF exports, campaign saves) goes through :func:`atomic_file`, so that a reader
never sees half a file and the permissions are those of an ordinary write: a
new file follows the umask (``mkstemp`` alone would leave it 0600), and a file
that is replaced keeps its mode.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "atomic_file",
    "atomic_write_bytes",
    "atomic_write_text",
    "fsync_dir",
    "fsync_file",
    "new_file_mode",
    "remove_quietly",
]


def fsync_file(path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """Make a rename in this folder durable (best effort: not every file system allows it)."""
    try:
        fsync_file(path)
    except OSError:
        pass


def remove_quietly(*paths) -> None:
    """Delete files that may not exist (the leftovers of a failed write)."""
    for path in paths:
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass


def current_umask() -> int:
    """The process umask, read without changing it where Linux allows (``/proc/self/status``)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    # Elsewhere the only way is to set it and put it back (briefly racy with threads creating files).
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_file_mode(path) -> int:
    """The mode a file written at ``path`` should get: that of the file it replaces, else 0666 & ~umask."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except (FileNotFoundError, NotADirectoryError):
        return 0o666 & ~current_umask()


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, *, suffix: str = ".tmp") -> Iterator[Path]:
    """Write a file atomically: ``with atomic_file(path) as tmp:`` write ``tmp``.

    On success ``tmp`` replaces ``path``.

    The temporary file is in the same folder (so the rename is atomic), gets the
    mode of :func:`new_file_mode`, is fsynced, renamed over ``path`` and the
    folder fsynced. On any error it is removed (with an SQLite ``-journal``
    beside it) and ``path`` is untouched.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; its folder is made if missing.
    suffix : str, optional
        Ends the temporary file's name, for writers that pick the format by
        extension (a ``.png`` screenshot, a ``.gif`` movie).

    Yields
    ------
    pathlib.Path
        The temporary file to write.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_file(target) as tmp:
    ...     _ = tmp.write_text("hello")
    >>> target.read_text()
    'hello'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = new_file_mode(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except PermissionError as exc:
        # Name the file meant and the folder that refused, not the temporary file's made-up name.
        raise PermissionError(
            exc.errno, f"permission denied: this user may not create files in {os.path.abspath(path.parent)}", str(path)
        ) from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, mode)
        fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        remove_quietly(tmp, tmp + "-journal")
        raise
    fsync_dir(path.parent)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    with atomic_file(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
