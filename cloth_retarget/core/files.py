"""Files that appear whole or not at all, and several of them together.

Each file is written to a temporary file beside its destination (so the final rename is atomic)
and renamed into place by :meth:`Outputs.commit`: until then every destination keeps what it
had, and :meth:`Outputs.discard` (or leaving the ``with`` block on an error) removes the
temporary files. The renames run with SIGINT and SIGTERM held back, so a stopped run leaves all
of its destinations as they were or all of them new.
"""

from __future__ import annotations

import os
import signal
import tempfile
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

#: Signals held back while the renames run (a stop between two renames would mix old and new).
STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _usual_mode(fd: int) -> None:
    """The permissions a plain ``open()`` would give (mkstemp's are 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)


class Outputs:
    """Files to replace together: :meth:`open` or :meth:`reserve` them, then :meth:`commit`."""

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path, BinaryIO | None]] = []

    def open(self, path: str | os.PathLike) -> BinaryIO:
        """A new temporary file beside ``path``, open for binary writing, that becomes ``path``."""
        path = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        _usual_mode(fd)
        file = os.fdopen(fd, "wb")
        self._pending.append((Path(tmp), path, file))
        return file

    def reserve(self, path: str | os.PathLike, suffix: str = ".tmp") -> Path:
        """A free temporary name beside ``path`` for another writer (Blender saving a .blend,
        say) to create; it becomes ``path``. Nothing is there yet, so no writer makes a backup."""
        path = Path(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
        os.close(fd)
        os.unlink(tmp)
        self._pending.append((Path(tmp), path, None))
        return Path(tmp)

    def write(self, path: str | os.PathLike, data: bytes) -> None:
        self.open(path).write(data)

    def commit(self) -> list[Path]:
        """Flush every file to disk and rename each into place; the destinations, in order."""
        for tmp, path, file in self._pending:
            if file is not None:
                file.flush()
                os.fsync(file.fileno())
                file.close()
            elif not tmp.exists():
                raise FileNotFoundError(f"nothing was written for {path}")
        held = hasattr(signal, "pthread_sigmask")
        if held:
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            for tmp, path, _ in self._pending:
                os.replace(tmp, path)
        finally:
            if held:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        done = [path for _, path, _ in self._pending]
        self._pending.clear()
        return done

    def discard(self) -> None:
        """Remove every temporary file; the destinations keep what they had."""
        for tmp, _, file in self._pending:
            if file is not None:
                file.close()
            tmp.unlink(missing_ok=True)
        self._pending.clear()

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()

