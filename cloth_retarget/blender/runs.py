"""Steps 2-7 for a job: bake the body-oriented cloths, or retarget, frame by frame.

:func:`bake` and :func:`retarget` are stages (stages.py): generators yielding their progress
after every frame, so that the panel can draw it and stop between frames, over a :class:`~.run.Run`
(run.py). Frames shared among processes are farm.py's.
"""

from __future__ import annotations

import time

from ..core.files import Outputs
from ..core.mesh import to_local
from . import (
    binding_store,
    export,
    mesh_cache,
    modifier_stack,
    worst_frames_store,
)
from .jobs import Job, who
from .kernels import compile_kernels
from .modifier_stack import blocking_note
from .reports import RunReport
from .run import opened, written
from .shape_key_cache import cache_objects, remove_object
from .stages import Progress, Steps


def bake(job: Job, rebind: bool = False) -> Steps[RunReport]:
    """Bake the body-oriented source and target cloths as shape-key caches, frame by frame."""
    yield from compile_kernels()
    run = yield from opened(job, "bake", rebind, writes_output=False)
    with run:
        run.start_caches()
        run.timings["setup"] = time.perf_counter() - run.started
        indices, cells = run.cell_indices(), run.inputs.cells
        for done, frame in enumerate(job.frames, start=1):
            clock = time.perf_counter()
            meshes = run.inputs.read_frame(frame, cloths=False)
            clock = run.lap("evaluate", clock)
            pairs = [
                run.retargeters[index].body_oriented(
                    meshes.source_body, meshes.targets[cells[index].cell.target].body.world
                )
                for index in indices
            ]
            run.lap("body_oriented", clock)
            run.add_to_caches(frame, indices, [pair[0] for pair in pairs], [pair[1] for pair in pairs])
            yield Progress("bake", done, len(job.frames))
    return run.finish(None)


def retarget(
    job: Job, rebind: bool = False, bake_caches: bool = False, outputs: Outputs | None = None
) -> Steps[RunReport]:
    """Retarget frame by frame into the PC2 of each cell, played on its target cloth by its Mesh
    Cache modifier; with ``bake_caches`` also the body-oriented shape-key caches.

    The PC2 files, and the job's Alembic and USD files after them, go into ``outputs``
    (committed by the caller, with its other files), or, without them, into their own, committed
    at the end. Yields after each frame; the report is the stage's result.
    """
    yield from compile_kernels()
    with written(outputs) as files:
        run = yield from opened(job, "retarget", rebind, writes_output=True)
        with run:
            cells = run.inputs.cells
            if bake_caches:
                run.start_caches()
            indices = run.cell_indices()
            writers = run.pc2_writers(files)
            qualities = run.qualities(indices)
            run.timings["setup"] = time.perf_counter() - run.started
            for done, (meshes, results) in enumerate(
                run.chunk(job.frame_start, job.frame_end, indices, qualities), start=1
            ):
                clock = time.perf_counter()
                for writer, result, cell in zip(writers, results, cells):
                    matrix = meshes.targets[cell.cell.target].cloth_matrices[cell.cell.garment]
                    writer.write(to_local(result.cloth, matrix))
                run.lap("write", clock)
                if bake_caches:
                    run.add_to_caches(
                        meshes.frame,
                        indices,
                        [result.body_oriented_source for result in results],
                        [result.body_oriented_target for result in results],
                    )
                yield Progress("retarget", done, len(job.frames))
            for writer in writers:
                writer.finish()
            run.collect()
        notes = play_and_export(job, files)
    return run.finish([quality.finish() for quality in qualities], notes=notes)


def play_and_export(job: Job, files: Outputs) -> list[list[str]]:
    """The results played (:func:`play_results`), and the job's Alembic and USD files written
    from them at ``files``' commit, once the PC2 files they play are in place (export.py)."""
    notes = play_results(job)
    export.schedule(files, job)
    return notes


def play_results(job: Job) -> list[list[str]]:
    """Each target cloth plays its PC2 through its Mesh Cache modifier; per cell, the lines
    naming the modifiers that keep it from playing (modifier_stack.blocking)."""
    notes = []
    for cell in job.cells:
        cloth = job.objects(cell)["target_cloth"]
        cache = mesh_cache.apply_mesh_cache(cloth, job.output(cell), job.frame_start, scene=job.scene)
        notes.append(
            [
                blocking_note(who("target_cloth", cloth), modifier)
                for modifier in modifier_stack.blocking(cloth, cache)[:1]
            ]
        )
        if cloth.library is not None:  # linked, not overridden: Blender saves none of its changes
            notes[-1].append(
                f"{who('target_cloth', cloth)} is linked from '{cloth.library.filepath}' without a "
                "library override: its Cloth Retarget Mesh Cache plays the PC2 in this session only "
                "and is not saved with the .blend (make a library override of it)"
            )
    return notes


def clear(job: Job) -> list[str]:
    """Remove what Cloth Retarget added to the scene: modifiers, caches, binding, worst frames.
    Files stay."""
    removed = []
    cloths = [garment.cloth for garment in job.garments] + [
        cloth for target in job.targets for cloth in target.cloths
    ]
    for cloth in dict.fromkeys(cloth for cloth in cloths if cloth is not None):
        if mesh_cache.remove_mesh_cache(cloth):
            removed.append(f"Mesh Cache modifier on '{cloth.name}'")
        for obj in cache_objects(cloth):
            removed.append(f"shape-key cache '{obj.name}'")
            remove_object(obj)
    if binding_store.clear(job.scene):
        removed.append("binding")
    if worst_frames_store.clear(job.scene):
        removed.append("worst frames")
    return removed
