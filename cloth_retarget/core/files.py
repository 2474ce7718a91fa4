"""Files that appear whole or not at all, and several of them together.

Each file is written to a temporary file beside its destination (so the final rename is atomic)
and renamed into place by :meth:`Outputs.commit`: until then every destination keeps what it
had, and :meth:`Outputs.discard` (or leaving the ``with`` block on an error) removes the
temporary files. A file may also be written at commit time, once the files before it are in
place (:meth:`Outputs.at_commit`: a .blend whose Mesh Cache reads a PC2 of the same run). The
commit runs with SIGINT and SIGTERM held back, and a failure in its middle puts every
destination back as it was: a stopped or failed run leaves all of them as they were, or all new.
"""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import BinaryIO, Callable

#: Signals held back while the commit runs (a stop between two renames would mix old and new).
STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _usual_mode(fd: int) -> None:
    """The permissions a plain ``open()`` would give (mkstemp's are 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)


def _free_name(path: Path, suffix: str) -> Path:
    """A name beside ``path`` that nothing uses (nothing is created there)."""
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    os.unlink(name)
    return Path(name)


@dataclass
class _Pending:
    temporary: Path
    destination: Path
    file: BinaryIO | None = None  #: open for writing until the commit
    write: Callable[[Path], None] | None = None  #: writes ``temporary`` at the commit


class Outputs:
    """Files to replace together: :meth:`open`, :meth:`reserve` or :meth:`at_commit` them, then
    :meth:`commit`."""

    def __init__(self) -> None:
        self._pending: list[_Pending] = []
        self.committed: list[Path] = []  #: the destinations of the last commit, once all are in place

    def open(self, path: str | os.PathLike) -> BinaryIO:
        """A new temporary file beside ``path``, open for binary writing, that becomes ``path``."""
        path = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        _usual_mode(fd)
        file = os.fdopen(fd, "wb")
        self._pending.append(_Pending(Path(tmp), path, file=file))
        return file

    def reserve(self, path: str | os.PathLike, suffix: str = ".tmp") -> Path:
        """A free temporary name beside ``path`` for another writer to create; it becomes
        ``path``. Nothing is there yet, so no writer makes a backup."""
        path = Path(path)
        pending = _Pending(_free_name(path, suffix), path)
        self._pending.append(pending)
        return pending.temporary

    def at_commit(self, path: str | os.PathLike, write: Callable[[Path], None], suffix: str = ".tmp") -> None:
        """``path`` written by ``write(temporary)`` during the commit, once the files given before
        it are in place (they are what it may read)."""
        path = Path(path)
        self._pending.append(_Pending(_free_name(path, suffix), path, write=write))

    def write(self, path: str | os.PathLike, data: bytes) -> None:
        self.open(path).write(data)

    def commit(self) -> list[Path]:
        """Flush every file to disk and rename each into place, in order; the destinations.

        A file written at the commit is written once the ones before it are in place. Should
        anything fail, the destinations renamed so far get back what they had, and the error
        is raised."""
        for pending in self._pending:
            if pending.file is not None:
                pending.file.flush()
                os.fsync(pending.file.fileno())
                pending.file.close()
            elif pending.write is None and not pending.temporary.exists():
                self.discard()
                raise FileNotFoundError(f"nothing was written for {pending.destination}")
        held = hasattr(signal, "pthread_sigmask")
        if held:
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            self._put_in_place()
            self.committed = [pending.destination for pending in self._pending]
            self._pending.clear()
        finally:  # the last step: a stop held back is raised from here, once all is done or undone
            if held:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        return self.committed

    def _put_in_place(self) -> None:
        replaced: list[tuple[Path, Path | None]] = []  # destination, what it had (a backup)
        try:
            for pending in self._pending:
                if pending.write is not None:
                    pending.write(pending.temporary)
                replaced.append((pending.destination, _backup(pending.destination)))
                os.replace(pending.temporary, pending.destination)
        except BaseException:
            for destination, backup in reversed(replaced):
                if backup is not None:
                    os.replace(backup, destination)
                else:
                    destination.unlink(missing_ok=True)
            self.discard()
            raise
        for _, backup in replaced:
            if backup is not None:
                backup.unlink(missing_ok=True)

    def discard(self) -> None:
        """Remove every temporary file; the destinations keep what they had."""
        for pending in self._pending:
            if pending.file is not None:
                pending.file.close()
            pending.temporary.unlink(missing_ok=True)
        self._pending.clear()

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def _backup(path: Path) -> Path | None:
    """A second name for what ``path`` holds now (a hard link: nothing is copied), so that it can
    be put back; None where there is nothing."""
    if not path.exists():
        return None
    backup = _free_name(path, ".old")
    try:
        os.link(path, backup)
    except OSError:  # a file system without hard links
        shutil.copy2(path, backup)
    return backup
