"""What a run did: one report, with a row per cell (a garment on a target)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


@dataclass
class RowReport:
    """What a run did for one garment on one target: docs/method.md's measures (retarget), the
    binding's facts, the warnings, what the drape did, the work counted (nearest-point queries)."""

    target: int  #: the target's index in the job
    garment: int  #: the garment's index in the job (inner to outer)
    output: str
    objects: dict[str, str]  #: the cell's four objects' names by role
    frames: list[int]
    rest_frame: int
    vertices: int
    options: dict
    bind: dict
    warnings: list[str]
    drape: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    per_frame: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)


@dataclass
class RunReport:
    """What a run did (``mode`` "bake" or "retarget"): a row per cell, in the job's order, and
    the seconds per stage of the whole run, in ``processes`` processes (0: a farm's join). A run
    of characters named by a selection or a collection (dressing.py) says how each came by its
    cloths, and which objects were skipped and why."""

    mode: str
    rows: list[RowReport]
    seconds: dict = field(default_factory=dict)
    processes: int = 1
    characters: list[dict] = field(default_factory=list)  #: dressing.Dressing.as_dict of each
    skipped: list[dict] = field(default_factory=list)  #: selection.Skipped.as_dict of each

    @property
    def warnings(self) -> list[str]:
        """Every row's warnings, each once."""
        return list(dict.fromkeys(warning for row in self.rows for warning in row.warnings))

    @property
    def frames(self) -> list[int]:
        return self.rows[0].frames

    def as_dict(self) -> dict:
        """The report as plain data (the command's JSON): its rows, the frames and every warning once."""
        return {"mode": self.mode, "frames": self.frames, "warnings": self.warnings,
                "rows": [dataclasses.asdict(row) for row in self.rows], "seconds": self.seconds,
                "processes": self.processes, "characters": self.characters, "skipped": self.skipped}
