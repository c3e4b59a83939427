"""Result files written atomically: a temporary file next to the target, then a rename.

A reader (or a later run) sees either the previous complete file or the new
complete file, never a half-written one: the content goes to a temporary
file in the target's folder (same file system), is flushed and fsync'ed, and
replaces the target with :func:`os.replace`, which is atomic on POSIX and
Windows. If anything fails before the rename -- an exception, a full disk,
Ctrl-C -- the temporary file is removed and the target is left as it was.
"""

import contextlib
import os
import tempfile
from pathlib import Path

__all__ = ["atomic_file", "write_atomic"]

# mkstemp creates files readable by their owner only; result files get the
# permissions of a plain open() under the process's umask (read at import).
_UMASK = os.umask(0o022)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_file(path, mode="w", **kwargs):
    """Open a temporary file that replaces ``path`` when the block succeeds.

    Parameters
    ----------
    path : str or Path
        The file to write; its folder is created if missing.
    mode : {'w', 'wb'}
        Text or binary.
    **kwargs
        Passed to :func:`open` (``newline``, ``encoding``, ...).

    Yields
    ------
    file object
        Write the complete content to it.
    """
    if mode not in ("w", "wb"):
        raise ValueError("atomic_file: mode must be 'w' or 'wb', got %r" % (mode,))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, 0o666 & ~_UMASK)
        with open(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_atomic(path, data, **kwargs):
    """Write ``data`` (str or bytes) to ``path`` atomically; return the Path."""
    with atomic_file(path, "wb" if isinstance(data, bytes) else "w", **kwargs) as fh:
        fh.write(data)
    return Path(path)
