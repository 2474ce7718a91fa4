"""PC2 point caches, in exactly the layout Blender's Mesh Cache modifier reads.

Little-endian header ``char[12] "POINTCACHE2\\0", int32 version = 1, int32 points,
float32 start frame, float32 sampling (frames per sample), int32 samples``, then float32 xyz
per point, sample after sample. :class:`PC2Writer` streams samples into a file of an
:class:`~.files.Outputs`, so the destination only changes, whole, when the outputs are committed.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .checks import first_non_finite
from .files import Outputs

HEADER = struct.Struct("<12siiffi")
SIGNATURE = b"POINTCACHE2\0"


class PC2Writer:
    """Write samples (N, 3) one at a time into ``file``; :meth:`finish` completes the header."""

    def __init__(self, file: BinaryIO, num_points: int, start_frame: float, sampling: float = 1.0):
        self.num_points = num_points
        self.samples = 0
        self._file = file
        self._start, self._sampling = float(start_frame), float(sampling)
        self._file.write(self._header())

    def _header(self) -> bytes:
        return HEADER.pack(SIGNATURE, 1, self.num_points, self._start, self._sampling, self.samples)

    def write(self, positions: np.ndarray) -> None:
        positions = np.ascontiguousarray(positions, dtype="<f4")
        if positions.shape != (self.num_points, 3):
            raise ValueError(f"expected ({self.num_points}, 3) positions, got {positions.shape}")
        bad = first_non_finite(positions)
        if bad is not None:  # a cache that plays NaN or inf breaks every tool that reads it: never written
            raise ValueError(
                f"sample {self.samples} has a coordinate that is not a finite number (vertex {bad})"
            )
        self._file.write(positions.tobytes())
        self.samples += 1

    def append(self, path: str | os.PathLike, start_frame: int, samples: int) -> None:
        """Copy the samples of the PC2 at ``path`` (a chunk of this one) after those written so
        far; it must hold ``samples`` samples of this cache's points from ``start_frame`` on."""
        try:
            file = open(path, "rb")
        except OSError as error:
            raise ValueError(f"{path} is missing ({error.strerror})") from None
        with file:
            header = file.read(HEADER.size)
            signature, _version, points, start, sampling, count = (
                HEADER.unpack(header) if len(header) == HEADER.size else (b"", 0, 0, 0.0, 0.0, 0)
            )
            size = os.fstat(file.fileno()).st_size
            expected = (
                self.num_points,
                float(start_frame),
                self._sampling,
                samples,
                HEADER.size + samples * self.num_points * 12,
            )
            if signature != SIGNATURE or (points, start, sampling, count, size) != expected:
                raise ValueError(
                    f"{path} holds {count} samples of {points} points from frame {start:g} "
                    f"({size} bytes): expected {samples} of {self.num_points} "
                    f"from {start_frame}"
                )
            while block := file.read(1 << 20):
                self._file.write(block)
        self.samples += samples

    def finish(self) -> None:
        """Write the final sample count into the header."""
        end = self._file.tell()
        self._file.seek(0)
        self._file.write(self._header())
        self._file.seek(end)


def write_pc2(
    path: str | os.PathLike, samples: np.ndarray, start_frame: float, sampling: float = 1.0
) -> Path:
    """Write all ``samples`` (F, N, 3) at once, whole or not at all."""
    with Outputs() as outputs:
        writer = PC2Writer(outputs.open(path), samples.shape[1], start_frame, sampling)
        for sample in samples:
            writer.write(sample)
        writer.finish()
    return Path(path)


def read_pc2(path: str | os.PathLike) -> tuple[np.ndarray, float, float]:
    """Samples (F, N, 3) float32, start frame and sampling of a PC2 file."""
    data = Path(path).read_bytes()
    signature, _version, points, start, sampling, count = HEADER.unpack_from(data)
    if signature != SIGNATURE:
        raise ValueError(f"{path} is not a PC2 file")
    expected = HEADER.size + count * points * 12
    if len(data) != expected:
        raise ValueError(f"{path}: {len(data)} bytes, the header promises {expected}")
    samples = np.frombuffer(data, dtype="<f4", offset=HEADER.size).reshape(count, points, 3)
    return samples, start, sampling


def read_header(path: str | os.PathLike) -> tuple[int, float, float, int]:
    """Points, start frame, sampling and samples of the PC2 file at ``path`` (its header only)."""
    with open(path, "rb") as file:
        header = file.read(HEADER.size)
    if len(header) != HEADER.size or HEADER.unpack(header)[0] != SIGNATURE:
        raise ValueError(f"{path} is not a PC2 file")
    return HEADER.unpack(header)[2:]
