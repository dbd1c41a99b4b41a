"""Output files that are complete or absent, and a row journal that is cut only at a row boundary.

The process can die at any instruction and the disk can fill at any write, so:

- :func:`atomic_file` (and :func:`write_atomic`) writes a file under a temporary name in the same folder
  (``NAME.PID.part``), flushes and fsyncs it, then renames it over ``NAME`` (``os.replace``: atomic on POSIX
  and Windows within one file system) and fsyncs the folder. A reader sees the old file, or the new one
  whole, never a part. On any failure the temporary file is removed, so no ``.part`` is left behind
  (only SIGKILL or power loss between the write and the rename can leave one; the next run that owns the
  folder removes it: harness/runs/outputs.py).
- :class:`RowJournal` is how rows reach ``results.csv`` while a run records them (harness/engine/observers.py
  ``Recorder``): the header, then blocks of whole rows appended with one ``write`` each. A write that fails
  (full disk, file size limit, I/O error) is undone by truncating the file back to the end of the last
  whole row, so the file always ends at a row boundary; SIGKILL keeps every row written before it, power
  loss every row up to the last :meth:`RowJournal.sync` (every few seconds and at the end).
- every I/O error on an output is an :class:`OutputError` naming the file (``flexarm`` exits with code 3
  for it, not 2, which means bad input).

Writes go through :data:`os_write` (``os.write``), one place where the tests inject a full disk.
"""
from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path
from typing import IO, Iterator

__all__ = ["OutputError", "atomic_file", "write_atomic", "RowJournal", "part_name", "is_part_file", "os_write"]

os_write = os.write
"""The one write call of every output (tests replace it to inject ENOSPC)."""


class OutputError(OSError):
    """An output file could not be written: the message names the file and the cause (one line)."""

    def __init__(self, path: str | os.PathLike, cause: BaseException | str):
        self.path = Path(path)
        if isinstance(cause, OSError):
            code = errno.errorcode.get(cause.errno or 0, "")
            why = f"{cause.strerror or cause}" + (f" ({code})" if code else "")
            super().__init__(cause.errno, f"cannot write {self.path}: {why}")
        else:
            super().__init__(None, f"cannot write {self.path}: {cause}")

    def __str__(self) -> str:
        return self.strerror or super().__str__()

    def __reduce__(self):  # sent back from worker processes
        return type(self), (str(self.path), self.strerror.split(": ", 1)[-1] if self.strerror else "")


def part_name(path: Path) -> Path:
    """The temporary name of ``path`` while this process writes it: ``NAME.PID.part`` beside it."""
    return path.with_name(f"{path.name}.{os.getpid()}.part")


def is_part_file(name: str) -> bool:
    """Whether a file name is one :func:`part_name` makes (``NAME.PID.part``)."""
    stem, _, pid = name[:-5].rpartition(".") if name.endswith(".part") else ("", "", "")
    return bool(stem) and pid.isdigit()


class _RawFile:
    """A binary file written with :data:`os_write` only (buffered here, so a test can fail any write)."""

    def __init__(self, fd: int, path: Path, buffer_size: int = 1 << 16):
        self.fd, self.path, self._buf, self._size = fd, path, bytearray(), buffer_size
        self._pos = 0

    def write(self, data) -> int:
        if isinstance(data, str):
            data = data.encode("utf-8")
        self._buf += data
        self._pos += len(data)
        if len(self._buf) >= self._size:
            self.flush()
        return len(data)

    def flush(self) -> None:
        data, self._buf = bytes(self._buf), bytearray()
        view = memoryview(data)
        while view:
            n = os_write(self.fd, view)
            view = view[n:]

    def tell(self) -> int:
        return self._pos

    def seekable(self) -> bool:
        return False

    def writable(self) -> bool:
        return True

    def close(self) -> None:
        pass


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (best effort: not every platform opens folders)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[IO]:
    """Write ``path`` complete or not at all: yields a binary file-like object (``write``, ``flush``;
    text is encoded as UTF-8) on ``NAME.PID.part``, renamed over ``path`` once the block ends without an
    exception. Raises :class:`OutputError` naming ``path`` for any I/O error; the part file never stays."""
    path = Path(path)
    tmp = part_name(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    except OSError as exc:
        raise OutputError(path, exc) from None
    done = False
    try:
        f = _RawFile(fd, path)
        try:
            yield f
            f.flush()
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        done = True
        _fsync_dir(path.parent)
    except OSError as exc:
        if isinstance(exc, OutputError):
            raise
        raise OutputError(path, exc) from None
    finally:
        if not done:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (text: UTF-8) to ``path`` complete or not at all (see :func:`atomic_file`)."""
    with atomic_file(path) as f:
        f.write(data)
    return Path(path)


class RowJournal:
    """A file that grows by whole rows: ``append(block)`` writes bytes that end with a newline in one go;
    a failing write is undone (the file truncated back to the last whole row) and raised as
    :class:`OutputError`. Opened (truncated) on construction, with ``header`` written first."""

    def __init__(self, path: str | os.PathLike, header: bytes):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        except OSError as exc:
            raise OutputError(self.path, exc) from None
        self.size = 0  # bytes of whole rows on disk
        self.rows = 0  # data rows (the header not counted)
        self.append(header, rows=0)

    def append(self, block: bytes, rows: int) -> None:
        if self.fd is None:
            raise OutputError(self.path, "the file is closed (an earlier write failed)")
        view = memoryview(block)
        try:
            while view:
                n = os_write(self.fd, view)
                view = view[n:]
        except OSError as exc:
            self._undo()
            raise OutputError(self.path, exc) from None
        self.size += len(block)
        self.rows += rows

    def _undo(self) -> None:
        """Cut a partly written block (truncating needs no free space), then stop writing."""
        fd, self.fd = self.fd, None
        with contextlib.suppress(OSError):
            os.ftruncate(fd, self.size)
        with contextlib.suppress(OSError):
            os.close(fd)

    def sync(self) -> None:
        if self.fd is not None:
            try:
                os.fsync(self.fd)
            except OSError as exc:
                self._undo()
                raise OutputError(self.path, exc) from None

    def close(self) -> None:
        if self.fd is not None:
            self.sync()
            fd, self.fd = self.fd, None
            try:
                os.close(fd)
            except OSError as exc:
                raise OutputError(self.path, exc) from None
