"""A run of a job, what its stages share (runs.py's bake and retarget, farm.py's tasks): the
inputs and bindings, a retargeter per cell (the cells of a garment share its source side, but for
draped ones: a drape changes the source's rest shape), the quality measures, the clock and the
shape-key caches. Each frame is evaluated once for the whole job. Whatever happens, the user's
scene is left as it was (evaluation.py), files appear whole or not at all (core/files.py), and
shape-key caches and a new binding are stored only once the run is complete.
"""

from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager
from typing import Iterator

import numpy as np

from ..core.checks import first_non_finite
from ..core.collision import BodySurface
from ..core.files import Outputs
from ..core.options import RetargetOptions, as_plain
from ..core.pc2 import PC2Writer
from ..core.quality import QualityAccumulator, Records, body_height, per_frame
from ..core.quality import summary as quality_summary
from ..core.retarget import FrameResult, RestState, Retargeter, SourceFrame, SourceMotion
from ..core.segments import Segments
from . import (
    binding_store,
    dynamics,
    kernels,
    outfits,
)
from .binding_store import StoredBinding
from .bindings import bindings_for
from .errors import RetargetError
from .inputs import CellInputs, FrameMeshes, Inputs
from .jobs import Job
from .mesh_io import evaluated_mesh
from .proximity import BVHFirstHits
from .reports import RowReport, RunReport
from .shape_key_cache import ShapeKeyCache
from .stages import Steps

#: Detail vectors shorter than this cannot pierce anything but their own triangles (scene units).
SELF_COLLISION_MIN_DETAIL = 1e-3


def facing_degrees(turn: np.ndarray) -> float:
    """The angle (degrees, counter-clockwise seen from above) of a turn (3, 3) about the vertical."""
    return float(np.degrees(np.arctan2(turn[1, 0], turn[0, 0])))


def make_retargeter(
    cell: CellInputs,
    binding: StoredBinding,
    options: RetargetOptions,
    source: SourceMotion | None = None,
    layer_clearance: np.ndarray | None = None,
) -> Retargeter:
    """The core's retargeter for ``cell`` with ``options``, from its rest shapes as bound;
    ``source`` a source side shared with other cells of its garment; ``layer_clearance`` (N,)
    what it keeps from the garments beneath it (outfits.py)."""
    meshes = cell.meshes
    cloth_topology = meshes["source_cloth"].topology
    own_triangles: dict[int, set[int]] = {}  # filled as rays need them, for all frames
    return Retargeter(
        RestState(
            source_binding=binding.source,
            target_binding=binding.target,
            source_body_triangles=meshes["source_body"].topology.triangles,
            target_body_triangles=meshes["target_body"].topology.triangles,
            cloth_triangles=cloth_topology.triangles,
            cloth_edges=cloth_topology.edges,
            source_cloth_rest=cell.source_shapes.bound.world,
            target_cloth_rest=cell.target_shapes.bound.world,
            target_rest_distance=binding.target_rest_distance,
            pinned=cell.pinned,
            body_height_ratio=body_height(meshes["target_body"].sample.world)
            / body_height(meshes["source_body"].sample.world),
            layer_clearance=layer_clearance,
        ),
        options,
        make_hits=lambda positions, _: BVHFirstHits(
            positions, cloth_topology.triangle_list, SELF_COLLISION_MIN_DETAIL, own_triangles
        ),
        source=source,
    )


class Run:
    """What a run of a job keeps (see the module's notes); made by :func:`opened`, left with
    ``with``: what it made is discarded on leaving with an error or stopped (its shape-key
    caches), and the inputs are closed."""

    def __init__(
        self,
        mode: str,
        inputs: Inputs,
        bindings: tuple[StoredBinding, ...],
        started: float,
        new_binding: bool = False,
    ):
        self.mode, self.inputs, self.bindings, self.started = mode, inputs, bindings, started
        self.new_binding = new_binding  #: a one-cell job's binding, to store once the run is complete
        job = inputs.job
        self.timings: defaultdict[str, float] = defaultdict(float)
        self.beneath, layered = outfits.beneath(job, inputs.cells)
        sources: dict[tuple, SourceMotion] = {}
        self.retargeters: list[Retargeter] = []
        for index, (cell, binding) in enumerate(zip(inputs.cells, bindings)):
            options = job.options(cell.cell)
            key = (cell.cell.garment, SourceMotion.key(options), cell.cell.target if cell.draped else None)
            clearance = self.beneath[index].clearance if index in self.beneath else None
            retargeter = make_retargeter(
                cell, binding, options, source=sources.get(key), layer_clearance=clearance
            )
            sources.setdefault(key, retargeter.source)
            self.retargeters.append(retargeter)
        self.sources = list(sources.values())
        self.rows = [
            RowReport(
                target=cell.cell.target,
                garment=cell.cell.garment,
                output=job.output(cell.cell) if mode == "retarget" else "",
                objects={role: obj.name for role, obj in job.objects(cell.cell).items()},
                frames=[job.frame_start, job.frame_end],
                rest_frame=binding.rest_frame,
                vertices=binding.source.num_vertices,
                options={
                    **as_plain(binding.options),
                    **as_plain(job.options(cell.cell)),
                    **as_plain(job.run_options),
                },
                bind={
                    "corresponding_faces": binding.corresponding_faces,
                    "out_of_reach": binding.out_of_reach,
                    "facing_degrees": facing_degrees(retargeter.facing),
                },
                warnings=[*cell.warnings, *layered.get(index, []), *kernels.warnings()],
                drape=dict(cell.drape),
            )
            for index, (cell, binding, retargeter) in enumerate(zip(inputs.cells, bindings, self.retargeters))
        ]
        self.counts = [defaultdict(int) for _ in inputs.cells]
        self.segments = Segments(job.frame_start, job.frame_end)
        self.caches: dict[tuple[str, int], ShapeKeyCache] = {}  #: by side and garment or cell index

    def __enter__(self) -> Run:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc_info: object) -> None:
        try:
            if exc_type is not None:
                self.discard()
        finally:
            self.inputs.__exit__(exc_type, *exc_info)

    def pc2_writers(self, outputs: Outputs) -> list[PC2Writer]:
        """A writer of each cell's PC2 at its output, from the job's first frame, in ``outputs``."""
        job = self.inputs.job
        return [PC2Writer(outputs.open(job.output(cell.cell)),
                          cell.meshes["source_cloth"].topology.num_vertices, job.frame_start)
                for cell in self.inputs.cells]

    def cell_indices(self, targets: tuple[int, ...] | None = None) -> list[int]:
        """The indices of the cells of ``targets`` (all when None), in the job's order."""
        return [
            index
            for index, cell in enumerate(self.inputs.cells)
            if targets is None or cell.cell.target in targets
        ]

    def lap(self, name: str, since: float) -> float:
        now = time.perf_counter()
        self.timings[name] += now - since
        return now

    def qualities(self, indices: list[int]) -> list[QualityAccumulator]:
        """A fresh accumulator of the quality measures for each of the cells ``indices``: stretch
        against the cloths' own lengths, as read (not as draped)."""
        cells = [self.inputs.cells[index] for index in indices]
        return [
            QualityAccumulator(
                cell.meshes["source_cloth"].topology.edges,
                cell.target_shapes.read.world,
                cell.source_shapes.read.world,
                body_height(cell.meshes["target_body"].sample.world),
                body_height(cell.meshes["source_body"].sample.world),
            )
            for cell in cells
        ]

    def compute(
        self, frame: int, indices: list[int]
    ) -> tuple[FrameMeshes, dict[int, BodySurface], list[FrameResult]]:
        """Retarget ``frame`` for the cells ``indices`` (every garment of their targets): the
        frame evaluated once, each source side once, each target body's surface once (by target),
        a target's garments inner to outer, each kept outside those beneath."""
        clock = time.perf_counter()
        meshes = self.inputs.read_frame(frame)
        self.lap("evaluate", clock)
        shared: dict[int, SourceFrame] = {}
        surfaces: dict[int, BodySurface] = {}
        clothes: dict[int, np.ndarray] = {}  # by cell index: what the garments beneath are this frame
        results = []
        for index in indices:
            cell, retargeter = self.inputs.cells[index].cell, self.retargeters[index]
            source = shared.get(id(retargeter.source))
            if source is None:
                source_cloth = meshes.source_cloths[cell.garment]
                source = shared[id(retargeter.source)] = retargeter.source.frame(
                    meshes.source_body, source_cloth
                )
            if cell.target not in surfaces:
                clock = time.perf_counter()
                surfaces[cell.target] = self.inputs.body_surface(meshes, cell.target)
                self.lap("evaluate", clock)
            layers = self.beneath[index].surface(clothes) if index in self.beneath else None
            turn = self.inputs.cells[index].turn_at(meshes.source_turned, meshes.targets[cell.target].turned)
            result = retargeter.frame_from(source, surfaces[cell.target], layers, turn)
            clothes[index] = result.cloth
            results.append(result)
        return meshes, surfaces, results

    def chunk(
        self, first: int, last: int, indices: list[int], qualities: list[QualityAccumulator]
    ) -> Iterator[tuple[FrameMeshes, list[FrameResult]]]:
        """The frames ``first..last`` of the cells ``indices``, in order, each accounted in
        ``qualities`` (one per cell): retargeted, then, for targets whose options ask for it,
        carried on by the dynamics pass (dynamics.py), which starts from the frames its
        segments need before ``first`` (segments.py): any chunk of the range gives the same."""
        passes = dynamics.passes(self, indices)
        for frame in range(self.segments.first_needed(first) if passes else first, last + 1):
            meshes, surfaces, results = self.compute(frame, indices)
            if passes:
                clock = time.perf_counter()
                results = dynamics.carry_on(self, frame, indices, passes, surfaces, results)
                self.lap("dynamics", clock)
            if frame < first:
                continue  # read for the pass only: the chunk before writes it
            clock = time.perf_counter()
            for quality, index, result in zip(qualities, indices, results):
                bad = first_non_finite(result.cloth)
                if bad is not None:  # never written: a cache that plays NaN breaks every tool reading it
                    raise RetargetError(
                        f"{self.inputs.job.name(self.inputs.cells[index].cell, 'target_cloth')} "
                        f"has a coordinate that is not a finite number at frame {frame} "
                        f"(vertex {bad})"
                    )
                source_cloth = meshes.source_cloths[self.inputs.cells[index].cell.garment]
                quality.add_frame(
                    frame,
                    result.cloth,
                    result.signed_distance,
                    result.body_oriented_target,
                    source_cloth,
                    result.body_oriented_source,
                    result.inside_before,
                    result.layer_distance,
                )
            self.lap("quality", clock)
            yield meshes, results

    def collect(self) -> None:
        """Move the retargeters' own seconds and counts so far into the run's."""
        for source in self.sources:
            for name, seconds in source.timings.items():
                self.timings[name] += seconds
            source.timings.clear()
        for counts, retargeter in zip(self.counts, self.retargeters):
            for name, seconds in retargeter.timings.items():
                self.timings[name] += seconds
            counts["nearest_queries"] += retargeter.nearest_queries
            retargeter.timings.clear()
            retargeter.nearest_queries = 0

    def start_caches(self) -> None:
        """Shape-key caches of each garment's body-oriented source cloth and of each cell's
        body-oriented target cloth (kept only if finished)."""
        inputs, job = self.inputs, self.inputs.job
        depsgraph = inputs.evaluation.go(job.rest_frame)
        for index, cell in enumerate(inputs.cells):
            sides = [("target", index, job.objects(cell.cell)["target_cloth"], cell.target_shapes)]
            if ("source", cell.cell.garment) not in self.caches:
                sides.append(
                    ("source", cell.cell.garment, job.objects(cell.cell)["source_cloth"], cell.source_shapes)
                )
            for side, key, cloth, shapes in sides:
                self.caches[(side, key)] = ShapeKeyCache(
                    job.scene,
                    f"{cloth.name} body-oriented",
                    f"body_oriented_{side}",
                    cloth,
                    evaluated_mesh(inputs.evaluated(cloth), depsgraph),
                    shapes.bound.world,
                )

    def add_to_caches(
        self, frame: int, indices: list[int], sources: list[np.ndarray], targets: list[np.ndarray]
    ) -> None:
        """The body-oriented cloths of ``frame`` of the cells ``indices``: source (N, 3) and
        target (N, 3) of each."""
        clock = time.perf_counter()
        done = set()
        for index, source, target in zip(indices, sources, targets):
            self.caches[("target", index)].add_frame(frame, target)
            garment = self.inputs.cells[index].cell.garment
            if garment not in done:
                self.caches[("source", garment)].add_frame(frame, source)
                done.add(garment)
        self.lap("shape_keys", clock)

    def discard(self) -> None:
        for cache in self.caches.values():
            cache.discard_unless_finished()

    def finish(
        self, records: list[Records] | None, processes: int = 1, notes: list[list[str]] | None = None
    ) -> RunReport:
        """The report, with each cell's quality (``records``), the seconds and further warnings
        (``notes``, per cell); the caches linked and a one-cell job's new binding stored."""
        clock = time.perf_counter()
        for cache in self.caches.values():
            cache.finish()
        if self.new_binding:
            binding_store.save(self.inputs.job.scene, self.bindings[0])
        self.lap("finish", clock)
        self.timings["total"] = time.perf_counter() - self.started
        for index, (row, cell) in enumerate(zip(self.rows, self.inputs.cells)):
            row.warnings += notes[index] if notes is not None else []
            if records is not None:
                heights = (
                    body_height(cell.meshes["target_body"].sample.world),
                    body_height(cell.meshes["source_body"].sample.world),
                )
                row.quality = quality_summary(records[index], row.vertices, heights)
                row.per_frame = per_frame(records[index], row.vertices)
            row.counts = dict(self.counts[index])
        return RunReport(self.mode, self.rows, dict(self.timings), processes)


def opened(job: Job, mode: str, rebind: bool, writes_output: bool) -> Steps[Run]:
    """A run of ``job`` in ``mode`` as a stage: its inputs checked and read (each object, the
    drape's frames and each cell's binding are its progress), its cells bound, the clock
    started. Leave the run with ``with``."""
    started = time.perf_counter()
    inputs = yield from Inputs(job, writes_output=writes_output).opening()
    try:
        bindings, is_new = yield from bindings_for(inputs, rebind)
        return Run(mode, inputs, bindings, started, is_new)
    except BaseException:
        inputs.__exit__(None, None, None)
        raise


@contextmanager
def written(outputs: Outputs | None) -> Iterator[Outputs]:
    """``outputs`` (committed by their owner), else files of the run's own, committed on leaving
    (all of them together) or discarded on an error."""
    if outputs is not None:
        yield outputs
        return
    with Outputs() as own:
        yield own
