"""``python -m bench.dynamics_cost``: what a frame of the guided dynamics pass costs, in us per
vertex and frame on one thread (``NUMBA_NUM_THREADS=1``), for the skirt of bench/dynamics_scene.py
at about 2k vertices on its 2.9k-vertex body and about 30k vertices on a 19k-vertex body, over the
scene's first 40 frames (settling, then the sway: the body moving through the cloth's contacts):

- XPBD, the product's (core/dynamics.py), compiled: the whole step, and the part of it that is
  the obstacle's queries (the frame's proximity at the predicted positions and the exact
  push-out's re-queries) and the rest of the step outside the solver;
- the same steps by the solver's numpy twin (the queries still compiled);
- Vertex Block Descent (bench/dynamics_vbd.py), compiled, at Blender's 5 steps x 4 sweeps.

Times are this process's CPU time (the machine is shared: its other processes' load lengthens
the wall time, not this), each frame's the least over ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import dynamics_scene as ds  # noqa: E402
from bench import dynamics_vbd  # noqa: E402
from cloth_retarget.core import compiled, dynamics, dynamics_solver  # noqa: E402
from cloth_retarget.core.collision import BodySurface  # noqa: E402
from cloth_retarget.core.compiled.surface import SurfaceTree  # noqa: E402
from cloth_retarget.core.dynamics_model import ClothModel, Material  # noqa: E402

FRAMES = 40
#: (skirt rings, segments), (body rings, segments)
SIZES = {"2k skirt": ((32, 64), (60, 48)), "30k skirt": ((128, 240), (150, 128))}
MATERIAL = Material(shear_stiffness=15.0)  # the demo's cloth (bench/solver_vs_blender.py)


def case(skirt: tuple[int, int], body: tuple[int, int]):
    scene = ds.scene(*skirt, frames=FRAMES)
    body_rest, triangles = ds.body(*body)
    scene = ds.Scene(body_rest, triangles, scene.skirt_rest, scene.skirt_quads, scene.pinned, scene.hem,
                     scene.matrices)
    tree = SurfaceTree(compiled.load(), body_rest, triangles)
    bodies = [BodySurface(scene.body_at(f), triangles, tree.at(scene.body_at(f)))
              for f in range(1, FRAMES + 1)]
    model = ClothModel.build(scene.skirt_rest, scene.topology, MATERIAL, scene.pinned)
    return scene, bodies, model


def timed_run(scene, bodies, model, stepper) -> np.ndarray:
    """Seconds (F - 1, 2) of each frame's step, and of the solver's own part of it."""
    clearance = np.full(model.num_vertices, ds.CLEARANCE)
    state = dynamics.start(model, scene.pins_at(1))
    seconds = []
    for frame in range(2, FRAMES + 1):
        inside = [0.0]
        started = time.process_time()
        state = stepper(state, scene.pins_at(frame), [(bodies[frame - 1], clearance)], inside)
        seconds.append((time.process_time() - started, inside[0]))
    return np.array(seconds)


def solver_timed(solve):
    def timed(*arguments):
        started = time.process_time()
        result = solve(*arguments)
        timed.seconds += time.process_time() - started
        return result
    timed.seconds = 0.0
    return timed


def xpbd(model, solve):
    substeps = dynamics.STEPS_PER_QUALITY * MATERIAL.quality

    def stepper(state, guide, obstacles, inside):
        timed = solver_timed(solve)
        state = dynamics._step(model, state, guide, obstacles, 1 / ds.FPS, np.inf, substeps, timed)
        inside[0] += timed.seconds
        return state
    return stepper


def vbd(model):
    vertices = dynamics_vbd.Vertices(model)

    def stepper(state, guide, obstacles, inside):
        return dynamics_vbd.step(model, vertices, state, guide, obstacles, 1 / ds.FPS, np.inf, 4,
                                 MATERIAL.quality)
    return stepper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    kernels = compiled.load()
    print(f"{compiled.status()}; NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS']}; {FRAMES - 1} frames; "
          f"XPBD {dynamics.STEPS_PER_QUALITY * MATERIAL.quality} steps per frame; us per vertex and frame, "
          f"each frame's least of {args.repeats} runs")
    for name, (skirt, body) in SIZES.items():
        scene, bodies, model = case(skirt, body)
        per = 1e6 / (FRAMES - 1) / model.num_vertices
        runs = {"XPBD": xpbd(model, kernels.dynamics.frame),
                "XPBD numpy twin": xpbd(model, dynamics_solver.frame), "VBD 5 x 4": vbd(model)}
        for label, stepper in runs.items():
            # each frame's least time over the repeats: the machine is shared
            least = np.min([timed_run(scene, bodies, model, stepper) for _ in range(args.repeats)], axis=0)
            total, inside = least.sum(axis=0)
            detail = (f"solver {inside * per:.2f}, queries and the rest {(total - inside) * per:.2f}"
                      if label.startswith("XPBD") else "queries included")
            print(f"{name} ({model.num_vertices} vertices, body {len(scene.body_rest)}): {label:16} "
                  f"{total * per:6.2f} us/vertex-frame ({detail})")


if __name__ == "__main__":
    main()
