"""The product's rows: each is the product's headless command (``python -m cloth_retarget``)
with some extra flags, run on a built case's .blend for one target as a process of its own, and
its PC2 files read back in world space."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cloth_retarget.core.pc2 import read_pc2

REPO = Path(__file__).resolve().parents[2]
PIN_GROUP = "pin"


class RowFailed(RuntimeError):
    """A row's command exited with an error (its message, the command's last output)."""


@dataclass(frozen=True)
class Row:
    """A product row: its name and the flags added to the product's default command."""

    name: str
    flags: tuple[str, ...] = ()


#: The rows known by name (``--rows``); "geometric" is the product's default command.
ROWS = {"geometric": Row("geometric"), "dynamics": Row("dynamics", ("--dynamics",))}


def parse_row(text: str) -> Row:
    """A row named in ``--rows``: a known name, or NAME=FLAGS (the flags split at spaces)."""
    if "=" in text:
        name, flags = text.split("=", 1)
        return Row(name, tuple(flags.split()))
    if text not in ROWS:
        raise ValueError(f"unknown row {text!r}: one of {sorted(ROWS)}, or NAME='--flag ...'")
    return ROWS[text]


def command(blend: Path, facts: dict, target: dict, row: Row, folder: Path) -> list[str]:
    """The product's command retargeting the case's garments onto ``target``, writing into
    ``folder`` (an outfit's PC2 files are ``<target cloth>.pc2`` there)."""
    source = facts["source"]
    first, last = facts["frames"]
    args = [sys.executable, "-m", "cloth_retarget", str(blend), "--source-body", source["body"],
            "--target-body", target["body"], "--frames", str(first), str(last),
            "--rest-frame", str(facts["rest_frame"]), "--report", str(folder / "report.json")]
    pairs = list(zip(source["garments"], (g["cloth"] for g in target["garments"])))
    if len(pairs) == 1:
        (source_cloth, target_cloth), = pairs
        args += ["--source-cloth", source_cloth, "--target-cloth", target_cloth, "--pin-group", PIN_GROUP,
                 "--output", str(pc2_path(folder, target_cloth))]
    else:
        for source_cloth, target_cloth in pairs:
            args += ["--garment", source_cloth, target_cloth, PIN_GROUP]
        args += ["--output", str(folder)]
    return [*args, *row.flags]


def pc2_path(folder: Path, cloth: str) -> Path:
    return folder / f"{cloth.replace('/', '_').replace(chr(92), '_')}.pc2"


def run(blend: Path, facts: dict, target: dict, row: Row, folder: Path, progress) -> dict:
    """Run the row on ``target``; its command, wall seconds and report (the product's own)."""
    folder.mkdir(parents=True, exist_ok=True)
    args = command(blend, facts, target, row, folder)
    started = time.perf_counter()
    done = subprocess.run(args, cwd=REPO, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise RowFailed(f"{row.name} on {target['name']} failed (exit {done.returncode}): "
                           f"{done.stderr.strip()[-2000:] or done.stdout.strip()[-2000:]}")
    progress(f"  {row.name} on {target['name']}: {seconds:.1f} s")
    report = json.loads((folder / "report.json").read_text())
    return {"command": args, "seconds": seconds, "report_seconds": report.get("seconds", {}),
            "warnings": [w for r in report.get("rows", []) for w in r.get("warnings", [])]}


def played(folder: Path, cloth: str, matrix: np.ndarray) -> np.ndarray:
    """The PC2 a row wrote for ``cloth`` (F, N, 3), in world space by the cloth's ``matrix``."""
    samples = read_pc2(pc2_path(folder, cloth))[0].astype(np.float64)
    return samples @ matrix[:3, :3].T + matrix[:3, 3]
