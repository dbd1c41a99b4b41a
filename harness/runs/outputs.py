"""A run's (or sweep's) output folder: owned by one process at a time, cleared of what the run replaces,
not left empty behind by a run that failed before writing.

:func:`own_folder` creates the folder (remembering which folders it made), takes its lock file
``.flexarm.lock`` (``fcntl.flock`` on Linux and macOS, held while the run lasts, with the owner's pid and
start time written in it), and on leaving gives it back. A second process asking for the same folder
gets :class:`FolderInUse` (an :class:`OutputError`: one line naming the folder and the owner's pid,
``flexarm`` exit code 3). The kernel drops a flock when its process ends, however it ends, so the lock
file of a process that died (SIGKILL, power loss) is simply taken over; the pid inside is then only
history. Where flock does not exist the lock file is created exclusively and a lock whose pid is no
longer alive counts as stale.

If the block raises before anything was written in the folder, the folders :func:`own_folder` made are
removed again (only those, and only when empty): a bad parameter found after ``--out`` was made leaves
nothing behind.

:func:`set_aside` moves, before a run writes, what an earlier run wrote there and this one would replace
or leave inconsistent beside its own files into a hidden folder, put back if the new run is refused before
its first step (bad input loses nothing), deleted once it ran (:func:`clear_outputs` deletes at once): summary.json first (the mark of a complete run), then
the files the old summary lists, the fixed names a run writes, left-over part files, and the variant
folders of an earlier run of the same scenario (a subfolder whose summary.json names that scenario and, as
its variant, the folder). Nothing else is touched: ``--out`` may be a folder holding other files.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
from pathlib import Path
from typing import Iterable, Iterator

from harness.engine.files import OutputError, is_part_file

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = ["FolderInUse", "own_folder", "clear_outputs", "set_aside", "SetAside", "LOCK_NAME", "RUN_FILES"]

LOCK_NAME = ".flexarm.lock"
RUN_FILES = ("summary.json", "results.csv", "system.ssp", "comparison.png", "sweep.csv", "sweep.png")
"""Files a run or sweep writes under fixed names (the plots of a run are listed in its summary.json)."""


class FolderInUse(OutputError):
    """Another live process owns the output folder."""

    def __init__(self, folder: Path, owner: str):
        self.folder, self.owner = Path(folder), owner
        super().__init__(folder, f"the folder is in use by {owner} (lock file {LOCK_NAME}); wait for it to "
                                 "end or choose another --out")

    def __reduce__(self):
        return type(self), (str(self.folder), self.owner)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _owner_text(path: Path) -> str:
    try:
        info = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        return "another process"
    pid = info.get("pid")
    since = info.get("since")
    return f"process {pid}" + (f" (since {since})" if since else "")


class _Lock:
    """The lock file of one folder, held by this process."""

    def __init__(self, folder: Path):
        self.path = folder / LOCK_NAME
        self.fd: int | None = None

    def acquire(self) -> None:
        record = json.dumps({"pid": os.getpid(), "since": time.strftime("%Y-%m-%dT%H:%M:%S")}).encode()
        for _ in range(20):  # the file may be replaced between open and lock: try again
            try:
                fd = self._open()
            except FileExistsError:
                continue
            except OSError as exc:
                raise OutputError(self.path, exc) from None
            if fd is None:
                raise FolderInUse(self.path.parent, _owner_text(self.path))
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except OSError:
                same = False
            if not same:  # the owner removed it as we opened it: ours is an orphan inode
                os.close(fd)
                continue
            try:
                os.ftruncate(fd, 0)
                os.write(fd, record)
            except OSError as exc:
                os.close(fd)
                raise OutputError(self.path, exc) from None
            self.fd = fd
            return
        raise FolderInUse(self.path.parent, _owner_text(self.path))

    def _open(self) -> int | None:
        """The lock file, opened and locked by this process; None if a live process holds it."""
        if fcntl is not None:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                return None
            return fd
        try:  # pragma: no cover - no flock: exclusive creation, a dead owner's file is stale
            return os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            try:
                pid = int(json.loads(self.path.read_text(encoding="utf-8")).get("pid"))
            except (OSError, ValueError, TypeError):
                pid = None
            if pid is not None and _alive(pid):
                return None
            with contextlib.suppress(OSError):
                self.path.unlink()
            raise

    def release(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                self.path.unlink()  # while still holding it: a waiting process then finds a new file
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = None


def _make(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; returns those created, deepest last."""
    missing = []
    p = folder
    while not p.exists():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(folder, f"cannot create the output folder: {exc.strerror or exc}") from None
    if not os.access(folder, os.W_OK):
        raise OutputError(folder, "the output folder is not writable")
    return list(reversed(missing))


def _remove_empty(created: list[Path]) -> None:
    for p in reversed(created):  # deepest first
        try:
            p.rmdir()
        except OSError:
            break


@contextlib.contextmanager
def own_folder(folder: str | os.PathLike) -> Iterator[Path]:
    """Create ``folder`` if needed and own it for the length of the block (see the module docstring)."""
    folder = Path(folder)
    created = _make(folder)
    lock = _Lock(folder)
    try:
        lock.acquire()
    except BaseException:
        _remove_empty(created)
        raise
    ok = False
    try:
        yield folder
        ok = True
    finally:
        lock.release()
        if not ok:
            _remove_empty(created)


def _remove(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    except FileNotFoundError:
        pass
    except OSError as exc:
        raise OutputError(path, f"cannot remove the earlier run's file: {exc.strerror or exc}") from None


def _listed(summary_path: Path) -> list[str]:
    """The files an earlier run's summary.json says it wrote (single names only: ``name`` or ``name/``)."""
    try:
        files = json.loads(summary_path.read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        return []
    out = []
    for f in files if isinstance(files, list) else []:
        name = str(f).rstrip("/")
        if name and name not in (".", "..") and "/" not in name and "\\" not in name and name != LOCK_NAME:
            out.append(name)
    return out


def _variant_folder(sub: Path, scenario: str | None) -> bool:
    """A subfolder an earlier run of ``scenario`` wrote for one of its variants: it holds a summary.json of
    that scenario whose variant is the folder's name (a plain run folder never is)."""
    try:
        s = json.loads((sub / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(s, dict) and s.get("variant") == sub.name and (scenario is None or s.get("scenario") == scenario)


def _earlier_outputs(folder: Path, scenario: str | None) -> list[str]:
    """The names in ``folder`` an earlier run of ``scenario`` wrote (see the module docstring)."""
    listed = _listed(folder / "summary.json")
    names = ["summary.json"] + [n for n in listed if not (folder / n).is_dir()]
    names += [n for n in RUN_FILES if n != "summary.json"]
    for p in sorted(folder.iterdir()):
        if (is_part_file(p.name) and p.is_file()) or (p.name.startswith(ASIDE_PREFIX) and p.is_dir()):
            names.append(p.name)
        elif p.is_dir() and not p.is_symlink() and _variant_folder(p, scenario):
            names.append(p.name)
    return [n for n in dict.fromkeys(names) if n != LOCK_NAME and ((folder / n).exists() or (folder / n).is_symlink())]


def clear_outputs(folder: str | os.PathLike, scenario: str | None, variants: Iterable[str] = ()) -> list[str]:
    """Remove what an earlier run of ``scenario`` wrote in ``folder`` (see the module docstring); the
    folders of ``variants`` (this run's) are cleared the same way. Returns the names removed."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for name in _earlier_outputs(folder, scenario):
        _remove(folder / name)
        removed.append(name)
    for v in variants:
        if (folder / v).is_dir():
            removed += [f"{v}/{n}" for n in clear_outputs(folder / v, scenario)]
    return removed


ASIDE_PREFIX = ".flexarm-previous-"


class SetAside:
    """An earlier run's outputs moved out of the way (renames into a hidden folder beside them): the new run
    writes into a clean folder; :meth:`restore` puts them back when the new run was refused before it ran
    (bad input loses nothing), :meth:`discard` deletes them once it ran. A process killed in between leaves
    the hidden folder, which the next run owning the folder removes."""

    def __init__(self, folder: Path, scenario: str | None, variants: Iterable[str]):
        self.folder = folder
        self.aside = folder / f"{ASIDE_PREFIX}{os.getpid()}"
        self.moved: list[str] = []
        if not folder.is_dir():
            return
        stale = [n for n in _earlier_outputs(folder, scenario) if n.startswith(ASIDE_PREFIX)]
        for n in stale:  # a killed run's: never restored
            _remove(folder / n)
        names = _earlier_outputs(folder, scenario)  # an earlier run's variant folders go whole
        names += [f"{v}/{n}" for v in variants if v not in names and (folder / v).is_dir()
                  for n in _earlier_outputs(folder / v, scenario)]
        for name in names:
            dest = self.aside / name
            try:
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(folder / name, dest)
            except OSError as exc:
                raise OutputError(folder / name, f"cannot move the earlier run's file aside: {exc.strerror or exc}") from None
            self.moved.append(name)

    def restore(self) -> None:
        for name in reversed(self.moved):
            with contextlib.suppress(OSError):
                if not (self.folder / name).exists():
                    (self.folder / name).parent.mkdir(parents=True, exist_ok=True)
                    os.replace(self.aside / name, self.folder / name)
        self.discard()

    def discard(self) -> None:
        self.moved = []
        if self.aside.exists():
            shutil.rmtree(self.aside, ignore_errors=True)


def set_aside(folder: str | os.PathLike, scenario: str | None, variants: Iterable[str] = ()) -> SetAside:
    """Move an earlier run's outputs out of the way (see :class:`SetAside`)."""
    return SetAside(Path(folder), scenario, variants)
