"""Outfits: each garment of a target kept outside the garments beneath it (core/layers.py).

At the rest frame, for each garment over another on a target: the garments beneath as one mesh
(on the target, from their rest shapes; each turned to face away from the body), the distance the
garment keeps from them in the source (its layer clearance, where less than the collision
offset), and a warning where the target's garments already start inside each other. At every
frame, the garments beneath as they were retargeted at that frame: the surface the garment is
kept outside of. A run (runs.py) and the preview take them alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.layers import Layers, LayerSurface, layer_clearance, layer_penetration
from .inputs import CellInputs
from .jobs import Job
from .proximity import body_surface, nearest_query


@dataclass(frozen=True)
class Beneath:
    """The garments beneath one cell's garment on its target: the cells (their indices in the
    run, inner to outer), as one mesh, and the garment's layer clearance (N,)."""

    cells: tuple[int, ...]
    layers: Layers
    clearance: np.ndarray

    def surface(self, results: dict[int, np.ndarray]) -> LayerSurface:
        """The garments beneath as retargeted at one frame (``results``: cloth (N_i, 3) by cell index)."""
        positions = np.concatenate([results[index] for index in self.cells])
        return self.layers.surface(positions, nearest_query(self.layers.topology, positions))


def _layers(cells: list[CellInputs], side: str) -> tuple[Layers, np.ndarray]:
    """The ``side``'s ("source" or "target") garments of ``cells`` at rest as one mesh, and its
    vertices (M, 3) stacked."""
    shapes = [(getattr(cell, f"{side}_shapes").bound.world, cell.meshes[f"{side}_cloth"].topology.triangles)
              for cell in cells]
    body = cells[0].meshes[f"{side}_body"]
    return Layers.of(shapes, body_surface(body.topology, body.sample)), np.concatenate([p for p, _ in shapes])


def beneath(job: Job, cells: tuple[CellInputs, ...]) -> tuple[dict[int, Beneath], dict[int, list[str]]]:
    """For each cell of a garment over others on its target (by index in ``cells``): what is
    beneath it; and the warnings of the cells that start inside the garments beneath."""
    found: dict[int, Beneath] = {}
    warnings: dict[int, list[str]] = {}
    for index, cell in enumerate(cells):
        inner = [i for i, other in enumerate(cells) if other.cell.target == cell.cell.target
                 and other.cell.garment < cell.cell.garment]
        if not inner:
            continue
        source, source_positions = _layers([cells[i] for i in inner], "source")
        kept = source.surface(source_positions, nearest_query(source.topology, source_positions))
        clearance = layer_clearance(kept.sample(cell.source_shapes.bound.world)[2],
                                    job.options(cell.cell).collision_offset)
        target, target_positions = _layers([cells[i] for i in inner], "target")
        at_rest = target.surface(target_positions, nearest_query(target.topology, target_positions))
        inside = layer_penetration(at_rest.sample(cell.target_shapes.bound.world)[2])
        if inside:
            names = ", ".join(f"'{job.objects(cells[i].cell)['target_cloth'].name}'" for i in inner)
            warnings[index] = [f"{job.name(cell.cell, 'target_cloth')} starts inside {names} at the rest "
                               f"frame ({inside} of its vertices more than 1 mm): it is kept outside from "
                               "the first frame on"]
        found[index] = Beneath(tuple(inner), target, clearance)
    return found, warnings
