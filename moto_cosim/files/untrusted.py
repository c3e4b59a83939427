"""Files from outside: bounded before they are read.

Every reader of a file a user hands in (an ``.ssp`` archive, an ``.ssd``, an
``.ssv``, an ``.fmu``) calls these checks first, so that a path to a device,
a FIFO, a huge file or a zip bomb is refused with one line naming the file
and the limit, before a byte of it is read or extracted:

* :func:`check_regular_file`: the path is a regular file (not a folder, a
  device such as ``/dev/zero``, a FIFO or a socket), of at most ``limit``
  bytes;
* :func:`check_zip`: a zip archive's central directory (which is all that is
  read) declares at most :data:`MAX_MEMBERS` members, no member twice, no
  member above :data:`MAX_MEMBER_SIZE` uncompressed, no member whose
  uncompressed size exceeds :data:`MAX_RATIO` times its compressed size (above
  1 MiB), and at most :data:`MAX_TOTAL_SIZE` in all. The declared sizes are
  also what is extracted: :func:`extract_zip` stops a member that inflates
  beyond its declared size.

The limits are module attributes; a caller may lower or raise them.
"""

from __future__ import annotations

import os
import stat
import zipfile
import zlib
from pathlib import Path
from typing import Optional

from moto_cosim.errors import UntrustedFileError

__all__ = [
    "MAX_XML_SIZE",
    "MAX_ARCHIVE_SIZE",
    "MAX_MEMBER_SIZE",
    "MAX_TOTAL_SIZE",
    "MAX_RATIO",
    "MAX_MEMBERS",
    "check_regular_file",
    "check_zip",
    "extract_zip",
]

#: Largest ``.ssd`` / ``.ssv`` read (bytes): 64 MiB.
MAX_XML_SIZE = 64 << 20
#: Largest ``.ssp`` or ``.fmu`` archive opened (bytes): 2 GiB.
MAX_ARCHIVE_SIZE = 2 << 30
#: Largest member of an archive, uncompressed (bytes): 1 GiB.
MAX_MEMBER_SIZE = 1 << 30
#: Largest total of an archive's members, uncompressed (bytes): 2 GiB.
MAX_TOTAL_SIZE = 2 << 30
#: Largest ratio of uncompressed to compressed size of a member above 1 MiB.
MAX_RATIO = 200
#: Most members of an archive.
MAX_MEMBERS = 10000

_RATIO_FLOOR = 1 << 20


class _ZipFile(zipfile.ZipFile):
    """A :class:`zipfile.ZipFile` that a Ctrl-C can neither half-build nor get lost in.

    * ``ZipFile.__init__`` opens the file and only then sets ``_fileRefCnt``
      and ``_writing``; a KeyboardInterrupt in between leaves a half-built
      object. The class defaults below are what ``__init__`` sets first, so
      :meth:`close` closes such an object's file like a complete one's
      (:func:`check_zip` closes it).
    * ``ZipFile.__del__`` is Python code, and a SIGINT that lands while it runs
      is printed as "Exception ignored in ZipFile.__del__" and lost: the Ctrl-C
      does not stop the caller. Every ``_ZipFile`` is closed explicitly
      (:func:`check_zip` on any exception, its callers by ``with`` or
      ``close()``), so the finalizer has nothing left to do and is a C-level
      no-op that runs no bytecode: a pending SIGINT is raised where the
      caller's code goes on. (A file object that no ``close()`` reached is
      still closed by its own finalizer, in C.)
    """

    fp = None
    _writing = False
    _fileRefCnt = 1
    _filePassed = 0
    _didModify = False
    __del__ = object.__sizeof__  # type: ignore[assignment]  # C, returns an int, no effect


def _size_text(n: int) -> str:
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if n >= 1 << shift:
            return "%.3g %s" % (n / (1 << shift), unit)
    return "%d bytes" % n


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_regular_file(path: str | os.PathLike, limit: Optional[int], what: str = "file") -> int:
    """Refuse ``path`` unless it is a regular file of at most ``limit`` bytes.

    Parameters
    ----------
    path : str or Path
    limit : int or None
        Largest size in bytes (None: no limit).
    what : str
        What the file is, for the message (``'system file'``, ``'FMU file'``; ``''``:
        the path alone).

    Returns
    -------
    int
        The size in bytes.

    Raises
    ------
    UntrustedFileError
        (a ValueError) naming the path: it does not exist, is a folder, a
        device, a FIFO or a socket, or is larger than ``limit``. ``stat`` is
        all that is done: nothing is opened.
    """
    named = ("%s %s" % (what, path)) if what else str(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise UntrustedFileError("%s does not exist" % named) from None
    except OSError as exc:
        raise UntrustedFileError("%s: cannot stat it: %s" % (named, exc.strerror or exc)) \
            from None
    if not stat.S_ISREG(st.st_mode):
        raise UntrustedFileError("%s is %s, not a regular file" % (named, _kind(st.st_mode)))
    if limit is not None and st.st_size > limit:
        raise UntrustedFileError(
            "%s is %s (%d bytes), above the limit of %s for a %s (moto_cosim.untrusted)"
            % (named, _size_text(st.st_size), st.st_size, _size_text(limit), what or "file"))
    return st.st_size


def check_zip(path: str | os.PathLike, what: str = "archive") -> zipfile.ZipFile:
    """Check a zip archive's declared members before anything is extracted.

    Returns the open :class:`zipfile.ZipFile` (the caller closes it).

    Raises
    ------
    UntrustedFileError
        Naming the archive and the member: not a regular file or too large
        (:func:`check_regular_file`), not a zip archive, too many members, a
        member named twice, a member above :data:`MAX_MEMBER_SIZE`, a
        compression ratio above :data:`MAX_RATIO`, a total above
        :data:`MAX_TOTAL_SIZE`.
    """
    check_regular_file(path, MAX_ARCHIVE_SIZE, what)
    zf = _ZipFile.__new__(_ZipFile)  # nothing open yet: a Ctrl-C here leaves nothing behind
    try:
        try:
            zipfile.ZipFile.__init__(zf, path)
        except (zipfile.BadZipFile, OSError, ValueError) as exc:
            raise UntrustedFileError("%s %s is not a zip archive: %s"
                                     % (what, path, exc)) from None
        infos = zf.infolist()
        if len(infos) > MAX_MEMBERS:
            raise UntrustedFileError("%s %s has %d members, more than the limit of %d"
                                     % (what, path, len(infos), MAX_MEMBERS))
        seen = set()
        total = 0
        for info in infos:
            name = info.filename.rstrip("/")
            if name in seen:
                raise UntrustedFileError("%s %s holds the member %r twice (which one is meant "
                                         "is ambiguous)" % (what, path, info.filename))
            seen.add(name)
            if info.file_size > MAX_MEMBER_SIZE:
                raise UntrustedFileError(
                    "%s %s: member %r declares %s uncompressed, above the limit of %s"
                    % (what, path, info.filename, _size_text(info.file_size),
                       _size_text(MAX_MEMBER_SIZE)))
            if (info.file_size > _RATIO_FLOOR
                    and info.file_size > MAX_RATIO * max(info.compress_size, 1)):
                raise UntrustedFileError(
                    "%s %s: member %r would inflate %d times (%s from %s), above the limit "
                    "ratio of %d (a zip bomb?)"
                    % (what, path, info.filename, info.file_size // max(info.compress_size, 1),
                       _size_text(info.file_size), _size_text(info.compress_size), MAX_RATIO))
            total += info.file_size
        if total > MAX_TOTAL_SIZE:
            raise UntrustedFileError("%s %s: its members declare %s uncompressed in all, above "
                                     "the limit of %s" % (what, path, _size_text(total),
                                                          _size_text(MAX_TOTAL_SIZE)))
    except BaseException:
        zf.close()
        raise
    return zf


def extract_zip(path: str | os.PathLike, folder: str | os.PathLike, what: str = "archive") -> None:
    """Extract a checked archive (:func:`check_zip`) into ``folder``.

    Members that would land outside ``folder`` are refused. The extraction
    reads each member to its declared size at most (:mod:`zipfile` stops
    there, and a member whose data does not match is refused by its CRC).
    """
    folder = Path(folder).resolve()
    with check_zip(path, what) as zf:
        for info in zf.infolist():
            target = (folder / info.filename).resolve()
            if folder not in target.parents and target != folder:
                raise UntrustedFileError("%s %s: member %r would be extracted outside the "
                                         "archive" % (what, path, info.filename))
        try:
            zf.extractall(folder)
        except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
            raise UntrustedFileError("%s %s is corrupt: %s" % (what, path, exc)) from None
