"""Files: results written atomically, and archives extracted once per file version.

Atomic writes (:func:`atomic_file`, :func:`write_atomic`): a temporary file
next to the target, then a rename.

A reader (or a later run) sees either the previous complete file or the new
complete file, never a half-written one: the content goes to a temporary
file in the target's folder (same file system), is flushed and fsync'ed, and
replaces the target with :func:`os.replace`, which is atomic on POSIX and
Windows. If anything fails before the rename -- an exception, a full disk,
Ctrl-C -- the temporary file is removed and the target is left as it was.

Extractions (:class:`ExtractionCache`): an archive (an FMU, an ``.ssp``) is
extracted into a temporary folder once per file version -- its absolute path,
modification time and size -- and the folder is reused until the file
changes; the folders are removed at interpreter exit. The master's FMUs and
the SSP reader's archives share this one mechanism.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Callable, Dict, Tuple, Union

from . import imports as _imports

__all__ = ["atomic_file", "write_atomic", "ExtractionCache"]

# Ctrl-C during the first import of a large package cannot break the process
_imports.install()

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


def write_atomic(path, data, **kwargs) -> Path:
    """Write ``data`` (str or bytes) to ``path`` atomically; return the Path."""
    with atomic_file(path, "wb" if isinstance(data, bytes) else "w", **kwargs) as fh:
        fh.write(data)
    return Path(path)


class ExtractionCache:
    """Archives extracted once per file version into temporary folders.

    Parameters
    ----------
    prefix : str
        Prefix of the temporary folders.
    extract : callable
        ``extract(path, folder)`` extracts the archive ``path`` (a Path) into
        the existing empty ``folder`` (a Path); whatever it raises propagates
        and the folder is removed.

    The folders are removed by :meth:`clear`, and at interpreter exit.
    """

    def __init__(self, prefix: str, extract: Callable[[Path, Path], None]) -> None:
        self._prefix = prefix
        self._extract = extract
        self._folders: Dict[Tuple[str, int, int], Path] = {}
        self._lock = threading.Lock()
        atexit.register(self.clear)

    def __len__(self) -> int:
        return len(self._folders)

    def folder(self, path: Union[str, os.PathLike]) -> Path:
        """The folder holding the extraction of ``path`` (extracted if needed)."""
        path = Path(path).resolve()
        st = path.stat()
        key = (str(path), st.st_mtime_ns, st.st_size)
        with self._lock:
            folder = self._folders.get(key)
            if folder is not None and folder.is_dir():
                return folder
            folder = Path(tempfile.mkdtemp(prefix=self._prefix))
            try:
                self._extract(path, folder)
            except BaseException:
                shutil.rmtree(folder, ignore_errors=True)
                raise
            self._folders[key] = folder
            return folder

    def forget(self, path: Union[str, os.PathLike]) -> None:
        """Remove every extraction of ``path`` (e.g. an FMU that cannot be loaded)."""
        path = str(Path(path).resolve())
        with self._lock:
            for key in [k for k in self._folders if k[0] == path]:
                shutil.rmtree(self._folders.pop(key), ignore_errors=True)

    def clear(self) -> None:
        """Remove every extracted folder."""
        with self._lock:
            for folder in self._folders.values():
                shutil.rmtree(folder, ignore_errors=True)
            self._folders.clear()
