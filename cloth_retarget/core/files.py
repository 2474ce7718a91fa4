"""Files that appear whole or not at all: written beside their destination, then renamed."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import BinaryIO


def temporary_beside(path: Path) -> tuple[BinaryIO, Path]:
    """A new temporary file in ``path``'s folder (so the final rename is atomic), opened for
    binary writing, with the permissions a plain ``open()`` would give (mkstemp's are 0600)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    return os.fdopen(fd, "wb"), Path(tmp)


def commit(file: BinaryIO, tmp: Path, path: Path) -> Path:
    """Flush ``file`` to disk and rename it to ``path``."""
    file.flush()
    os.fsync(file.fileno())
    file.close()
    os.replace(tmp, path)
    return path


def write_atomically(path: str | os.PathLike, data: bytes) -> Path:
    path = Path(path)
    file, tmp = temporary_beside(path)
    try:
        file.write(data)
        return commit(file, tmp, path)
    except BaseException:
        file.close()
        tmp.unlink(missing_ok=True)
        raise
