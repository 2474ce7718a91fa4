"""Step 1 for a job: each cell's cloths registered to their bodies at the rest frame.

The source cloth of a garment is bound once for every target that wears it, but for a draped
cell: its drape changed the source's rest shape too (drape.py). Bodies of one mesh (one
character reshaped) are bound alike: the target cloth follows the same body triangles as the
source's, whichever are nearest on each. The Bind command stores a one-cell job's binding in
the .blend (binding_store.py); runs reuse it while it fits.
"""

from __future__ import annotations

import numpy as np

from ..core.binding import Binding, bind_like
from ..core.binding import bind as bind_cloth
from . import binding_store
from .binding_store import StoredBinding
from .errors import RetargetError
from .inputs import CellInputs, Inputs
from .jobs import Job
from .mesh_io import MeshSample
from .proximity import BVHNearestTriangles, body_surface
from .stages import Progress, Steps


def _bind(cloth: MeshSample, body: MeshSample, cell: CellInputs, side: str, job: Job) -> tuple[Binding, int]:
    """``side``'s cloth at its rest shape bound to its body: the binding, the vertices out of reach."""
    topology = cell.meshes[f"{side}_body"].topology
    options = job.bind_options
    candidates, in_reach = BVHNearestTriangles(topology, body.world).binding_candidates(
        cloth.world, options.control_faces, options.max_distance)
    return (bind_cloth(cloth.world, body.world, topology.triangles, options, candidates),
            int(np.count_nonzero(~in_reach)))


def make_bindings(inputs: Inputs) -> Steps[tuple[StoredBinding, ...]]:
    """Each cell's binding at the rest frame, in the cells' order (not stored: see :func:`bind`);
    yields after each cell."""
    job = inputs.job
    shared: dict[int, tuple[Binding, int]] = {}  # a garment's source binding, undraped
    bindings = []
    for done, cell in enumerate(inputs.cells, start=1):
        source_body = cell.meshes["source_body"].sample
        if cell.draped:
            source, source_out = _bind(cell.source_shapes.bound, source_body, cell, "source", job)
        else:
            if cell.cell.garment not in shared:
                shared[cell.cell.garment] = _bind(cell.source_shapes.bound, source_body, cell, "source", job)
            source, source_out = shared[cell.cell.garment]
        body_mesh, cloth = cell.meshes["target_body"], cell.target_shapes.bound
        corresponding = np.array_equal(body_mesh.topology.triangles,
                                       cell.meshes["source_body"].topology.triangles)
        if corresponding:
            target = bind_like(source, cloth.world, body_mesh.sample.world, body_mesh.topology.triangles)
        else:
            target = _bind(cloth, body_mesh.sample, cell, "target", job)[0]
        rest_distance = body_surface(body_mesh.topology, body_mesh.sample).sample(cloth.world)[2]
        bindings.append(StoredBinding(
            rest_frame=job.rest_frame, objects=job.objects(cell.cell),
            vertex_counts={role: len(mesh.sample.world) for role, mesh in cell.meshes.items()},
            source=source, target=target, target_rest_distance=rest_distance, options=job.bind_options,
            corresponding_faces=corresponding,
            out_of_reach={"source": source_out,
                          "target": int(np.count_nonzero(np.abs(rest_distance)
                                                         > job.bind_options.max_distance))},
            warnings=cell.warnings, draped=cell.draped,
        ))
        yield Progress("bind", done, len(inputs.cells), "cloth",
                       detail=job.objects(cell.cell)["target_cloth"].name)
    return tuple(bindings)


def bindings_for(inputs: Inputs, rebind: bool) -> Steps[tuple[tuple[StoredBinding, ...], bool]]:
    """The bindings to run with, and whether they are new (to store once a one-cell run is
    complete); yields after each cell bound.

    A one-cell job's is the scene's unless ``rebind``, it was made for other objects, or either
    was draped (the drape's shapes follow its options: made anew each time); one made for these
    objects when their meshes had other vertex counts is refused. Jobs of more cells bind anew.
    """
    job = inputs.job
    one = len(inputs.cells) == 1
    stored = binding_store.load(job.scene) if one and not rebind else None
    cell = inputs.cells[0]
    if (stored is None or stored.draped or cell.draped
            or any(stored.objects[role] != obj for role, obj in job.objects(cell.cell).items())):
        return (yield from make_bindings(inputs)), one
    for role, mesh in cell.meshes.items():
        if len(mesh.sample.world) != stored.vertex_counts[role]:
            raise RetargetError(f"{job.name(cell.cell, role)} has {len(mesh.sample.world)} vertices at the "
                                f"rest frame but had {stored.vertex_counts[role]} when bound: bind again")
    return (stored,), False


def bind(job: Job) -> Steps[StoredBinding]:
    """The Bind command as a stage (the drape's frames are its progress): register the first
    cell's cloths to their bodies at the rest frame, and store that binding in the .blend."""
    inputs = yield from Inputs(job.of_cell(job.cells[0]), writes_output=False).opening()
    with inputs:
        (stored,) = yield from make_bindings(inputs)
    binding_store.save(job.scene, stored)
    return stored
