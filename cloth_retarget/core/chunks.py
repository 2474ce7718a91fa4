"""Frames in chunks: the plan of a shared run, the files each task leaves, and the claims.

A retarget's frames are independent (nothing carried from one frame to the next changes a
result), so a run can be cut into tasks, each a chunk of consecutive frames for a group of
targets (every garment of each: a garment is kept outside the ones beneath it), computed by
several processes or machines and joined. A task leaves, in the run's chunk folder, per cell (a
garment on a target, by its index in the run): its cloth as a PC2 from its chunk's first frame,
its quality records
(core/quality.py ``Records``) and its seconds; then a mark that it is done. Processes on one
machine share the tasks by claiming them (a file created exclusively, so each task is computed
once, by whichever process gets there first; a process that stops leaves its claim without the
mark, and another computes the task again). A farm runs each task as a command of its own.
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
from .segments import segment_bounds

#: A chunk holds at least this many frames: fewer and a process's start costs more than it saves.
MIN_CHUNK_FRAMES = 8
#: Chunks per process: enough that processes finishing early take over others' work.
CHUNKS_PER_PROCESS = 4
#: Chunks per process of a run with the dynamics pass, each a run of whole segments: a chunk
#: computes the warm-up of its first segment (segments.py) that the chunk before computes too.
SEGMENT_CHUNKS_PER_PROCESS = 2
#: Targets per task at most: a task shares the source's side of each frame among its targets.
TARGETS_PER_TASK = 8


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


@dataclass(frozen=True)
class Task:
    chunk: Chunk
    targets: tuple[int, ...]  #: indices of the run's targets

    @property
    def name(self) -> str:
        return f"{self.chunk.name}.t{self.targets[0]}-{self.targets[-1]}"


@dataclass(frozen=True)
class Plan:
    """The tasks of a shared run: every chunk for every group of targets."""

    chunks: tuple[Chunk, ...]
    groups: tuple[tuple[int, ...], ...]
    bake_caches: bool = False

    @classmethod
    def make(cls, first: int, last: int, targets: int, processes: int, bake_caches: bool = False,
             dynamics: bool = False) -> Plan:
        """The tasks of frames ``first..last`` and ``targets`` targets shared among ``processes``:
        chunks of near-equal length (:func:`plan_chunks`), or, with the dynamics pass
        (``dynamics``), runs of whole segments (segments.segment_bounds), so that no chunk starts
        inside a segment and computes it from its warm-up on (segments.first_needed)."""
        groups = tuple(tuple(range(start, min(start + TARGETS_PER_TASK, targets)))
                       for start in range(0, targets, TARGETS_PER_TASK))
        if dynamics:
            chunks = [Chunk(start, end)
                      for start, end in segment_bounds(first, last, SEGMENT_CHUNKS_PER_PROCESS * processes)]
        else:
            chunks = plan_chunks(first, last, processes)
        return cls(tuple(chunks), groups, bake_caches)

    @property
    def tasks(self) -> list[Task]:
        return [Task(chunk, group) for chunk in self.chunks for group in self.groups]

    def to_json(self) -> str:
        return json.dumps({"chunks": [[c.first, c.last] for c in self.chunks],
                           "groups": [list(group) for group in self.groups], "bake_caches": self.bake_caches})

    @classmethod
    def from_json(cls, text: str) -> Plan:
        data = json.loads(text)
        return cls(tuple(Chunk(first, last) for first, last in data["chunks"]),
                   tuple(tuple(group) for group in data["groups"]), data["bake_caches"])


class ChunkFolder:
    """The files of a shared run in ``path``: its plan, each task's files, claims and marks."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    @property
    def plan(self) -> Plan:
        return Plan.from_json((self.path / "plan.json").read_text())

    def write_plan(self, plan: Plan) -> None:
        (self.path / "plan.json").write_text(plan.to_json())

    def pc2(self, cell: int, chunk: Chunk, kind: str = "") -> Path:
        """A cell's cloth of a chunk (``kind`` "", in the target cloth's object space), or its
        body-oriented target cloth ("bo_target", world space); a garment's body-oriented source
        cloth is ``kind`` "bo_source" of its cell on target 0."""
        return self.path / f"cell{cell}.{chunk.name}{'.' + kind if kind else ''}.pc2"

    def records(self, cell: int, chunk: Chunk) -> Path:
        return self.path / f"cell{cell}.{chunk.name}.json"

    def ends(self, cell: int, chunk: Chunk) -> Path:
        return self.path / f"cell{cell}.{chunk.name}.npz"

    def claim(self, task: Task) -> bool:
        """True if this process gets ``task`` (no other has claimed it)."""
        try:
            os.close(os.open(self.path / f"{task.name}.claim", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return False
        return True

    def _mark(self, task: Task) -> Path:
        return self.path / f"{task.name}.done"

    def done(self, task: Task) -> bool:
        return self._mark(task).exists()

    def unfinished(self, tasks: list[Task]) -> list[Task]:
        return [task for task in tasks if not self.done(task)]

    def write(self, cell: int, chunk: Chunk, records: Records, info: dict, outputs: Outputs) -> None:
        """A cell's records of a chunk, their end frames and ``info`` (seconds, counts) into
        ``outputs`` (its PC2 files are there already)."""
        with open(outputs.reserve(self.ends(cell, chunk), suffix=".npz"), "wb") as file:
            np.savez(file, frames=np.array(sorted(records.ends)),
                     **{f"{kind}_{frame}": cloths[index] for frame, cloths in records.ends.items()
                        for index, kind in enumerate(("result", "source"))})
        outputs.write(self.records(cell, chunk), json.dumps(
            {"frames": records.frames, "measures": records.measures, **info}).encode())

    def mark_done(self, task: Task, outputs: Outputs) -> None:
        """The task's mark, the last of its files that ``outputs`` renames into place."""
        outputs.write(self._mark(task), b"")

    def read(self, cell: int, chunk: Chunk) -> tuple[Records, dict]:
        """A cell's records and info of a chunk, refused with a message naming it if incomplete."""
        try:
            data = json.loads(self.records(cell, chunk).read_text())
            with np.load(self.ends(cell, chunk)) as ends:
                cloths = {int(frame): (ends[f"result_{frame}"], ends[f"source_{frame}"])
                          for frame in ends["frames"]}
        except (OSError, ValueError, KeyError) as error:
            raise ValueError(f"chunk {chunk.name} of cell {cell} in {self.path} is missing or damaged: "
                             f"{error}") from None
        if data["frames"] != list(chunk.frames) or set(data["measures"]) != set(MEASURES):
            raise ValueError(f"chunk {chunk.name} of cell {cell} in {self.path} holds frames "
                             f"{data['frames'][:1]}.. of {len(data['frames'])}, "
                             f"not {chunk.first}..{chunk.last}")
        info = {key: value for key, value in data.items() if key not in ("frames", "measures")}
        return Records(data["frames"], data["measures"], cloths), info

    def fail(self, message: str) -> None:
        """Record the first failure of any process; the others stop at their next task."""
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
