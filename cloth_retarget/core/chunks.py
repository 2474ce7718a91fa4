"""Frames in chunks: the plan, the files a chunk leaves, and the claims that share the work.

A retarget's frames are independent (nothing carried from one frame to the next changes a
result), so a range can be cut into consecutive chunks computed by several processes and joined:
each chunk leaves, in a chunk folder, its cloth as a PC2 starting at its first frame, its quality
records (core/quality.py ``Records``) and its seconds. Processes share the chunks by claiming
them: the claim is a file created exclusively, so each chunk is computed once, whichever process
gets there first; a process that stops leaves its claim without the chunk, which another process
computes again (:meth:`ChunkFolder.unfinished`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import Outputs
from .quality import MEASURES, Records

#: A chunk holds at least this many frames: fewer and a process's start costs more than it saves.
MIN_CHUNK_FRAMES = 8
#: Chunks per process: enough that processes finishing early take over others' work.
CHUNKS_PER_PROCESS = 4


@dataclass(frozen=True, order=True)
class Chunk:
    first: int
    last: int  #: inclusive

    @property
    def name(self) -> str:
        return f"{self.first:07d}-{self.last:07d}"

    @property
    def frames(self) -> range:
        return range(self.first, self.last + 1)


def plan_chunks(first: int, last: int, processes: int) -> list[Chunk]:
    """Consecutive chunks of near-equal length covering ``first..last``: ``CHUNKS_PER_PROCESS``
    per process, none shorter than ``MIN_CHUNK_FRAMES`` (so a short range is one chunk)."""
    count = last - first + 1
    chunks = max(1, min(CHUNKS_PER_PROCESS * processes, count // MIN_CHUNK_FRAMES))
    bounds = [first + math.floor(i * count / chunks) for i in range(chunks + 1)]
    return [Chunk(bounds[i], bounds[i + 1] - 1) for i in range(chunks)]


def processes_for(chunks: list[Chunk], processes: int) -> int:
    """How many processes are worth starting for ``chunks``."""
    return max(1, min(processes, len(chunks)))


class ChunkFolder:
    """The files of a chunked run in ``path``, for the outputs named by ``stem``."""

    def __init__(self, path: str | os.PathLike, stem: str = "cloth"):
        self.path = Path(path)
        self.stem = stem

    def pc2(self, chunk: Chunk, kind: str = "") -> Path:
        """The chunk's cloth (``kind`` "", in the target cloth's object space), or its body-oriented
        source or target cloth (``kind`` "bo_source", "bo_target", world space)."""
        return self.path / f"{self.stem}.{chunk.name}{'.' + kind if kind else ''}.pc2"

    def records(self, chunk: Chunk) -> Path:
        return self.path / f"{self.stem}.{chunk.name}.json"

    def ends(self, chunk: Chunk) -> Path:
        return self.path / f"{self.stem}.{chunk.name}.npz"

    def _claim(self, chunk: Chunk) -> Path:
        return self.path / f"{self.stem}.{chunk.name}.claim"

    def claim(self, chunk: Chunk) -> bool:
        """True if this process gets ``chunk`` (no other has claimed it)."""
        try:
            os.close(os.open(self._claim(chunk), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False
        return True

    def done(self, chunk: Chunk) -> bool:
        return self.records(chunk).exists()

    def unfinished(self, chunks: list[Chunk]) -> list[Chunk]:
        return [chunk for chunk in chunks if not self.done(chunk)]

    def write(self, chunk: Chunk, records: Records, info: dict, outputs: Outputs) -> None:
        """The chunk's records, ends and ``info`` (seconds, counts) into ``outputs``; its PC2 files
        are already there. The records file is renamed last: it marks the chunk done."""
        with open(outputs.reserve(self.ends(chunk), suffix=".npz"), "wb") as file:
            np.savez(file, frames=np.array(sorted(records.ends)),
                     **{f"{kind}_{frame}": cloths[index] for frame, cloths in records.ends.items()
                        for index, kind in enumerate(("result", "source"))})
        outputs.write(self.records(chunk), json.dumps(
            {"frames": records.frames, "measures": records.measures, **info}).encode())

    def read(self, chunk: Chunk) -> tuple[Records, dict]:
        """The chunk's records and info, refused with a message naming the chunk if incomplete."""
        try:
            data = json.loads(self.records(chunk).read_text())
            with np.load(self.ends(chunk)) as ends:
                cloths = {int(frame): (ends[f"result_{frame}"], ends[f"source_{frame}"]) for frame in ends["frames"]}
        except (OSError, ValueError, KeyError) as error:
            raise ValueError(f"chunk {chunk.name} in {self.path} is missing or damaged: {error}") from None
        if data["frames"] != list(chunk.frames) or set(data["measures"]) != set(MEASURES):
            raise ValueError(f"chunk {chunk.name} in {self.path} holds frames {data['frames'][:1]}.. "
                             f"of {len(data['frames'])}, not {chunk.first}..{chunk.last}")
        info = {key: value for key, value in data.items() if key not in ("frames", "measures")}
        return Records(data["frames"], data["measures"], cloths), info

    def fail(self, message: str) -> None:
        """Record the first failure of any process; the others stop at their next chunk."""
        try:
            fd = os.open(self.path / "error.txt", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        with os.fdopen(fd, "w") as file:
            file.write(message)

    def failure(self) -> str | None:
        try:
            return (self.path / "error.txt").read_text()
        except FileNotFoundError:
            return None
