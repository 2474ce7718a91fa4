"""``python -m bench.solver_vs_blender``: the guided dynamics pass's solvers against Blender's cloth.

Blender (the bpy module, headless) bakes the scene of bench/dynamics_scene.py: a body that sways
0.3 m sideways, stops and turns 90 degrees, and a skirt of quads pinned at its waist ring (the
demo's cloth settings: mass 0.3, air damping 1, tension / compression / shear 15, bending 0.5,
quality 5, cloth distance 4 mm + the body's outer 1 mm), 96 frames at 24 fps; and, to check the
units, a free square of cloth dropped in the air at 24 and 48 fps. Then, from the same rest shape,
pins and body motion, with the material read from the same Cloth settings:

- free (no guide but the pins): XPBD (the product's, core/dynamics.py) at 2, 4 (its default) and
  8 steps per Blender step, and Vertex Block Descent (bench/dynamics_vbd.py) at Blender's 5 steps
  x 4 sweeps and 20 steps x 1;
- guided (the product's XPBD): the guide is Blender's own skirt two frames late (its shape
  relative to the body then, carried by the body to now: where the cloth is on the body is
  right, its swing is late), at guide time constants from none to 0 (held on the guide), and
  graded by dynamics.guide_times from how much each vertex rests on the body at rest.

Printed per run: the mean distance (mm) of every vertex to Blender's over the frames; the hem's
sideways swing (its centre relative to the body's axis) against Blender's: how many frames it
trails Blender's (the best cross-correlation; negative: it leads) and its amplitude (RMS) over
Blender's; the mean stretch of the mesh edges (|length / rest - 1|) and the jitter (mean
|x(t+1) - 2 x(t) + x(t-1)| over the body's height), ours and Blender's; the cost in us per vertex
and frame, one thread, obstacle queries included (this process's CPU time: the machine is
shared). Blender's bake is kept in out/dynamics/ (pass
--bake to bake again).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench import dynamics_scene as ds  # noqa: E402
from cloth_retarget.core import dynamics  # noqa: E402
from cloth_retarget.core.dynamics_model import ClothModel, Material  # noqa: E402
from cloth_retarget.core.fit import support  # noqa: E402

CACHE = REPO / "out" / "dynamics"
DELAY = 2  #: frames the guided runs' guide is late
#: Where the skirt at rest is held to its guide quickly (up to 1 cm from the body) or left to
#: swing (from 5 cm on): fit.support's distances for dynamics.guide_times.
RESTING = (0.01, 0.05)
GUIDE_TIMES = (np.inf, 1.0, 0.5, 0.25, 0.1, 0.03, 0.0)
#: The names Material shares with bpy.types.ClothSettings.
SETTINGS = ("mass", "tension_stiffness", "compression_stiffness", "shear_stiffness", "bending_stiffness",
            "tension_damping", "compression_damping", "shear_damping", "bending_damping", "air_damping",
            "quality")


def material_of(cloth_settings, scene) -> Material:
    """The Material of a Cloth modifier's settings, as the Blender layer would read it."""
    values = {name: getattr(cloth_settings, name) for name in SETTINGS}
    gravity = np.array(scene.gravity) * cloth_settings.effector_weights.gravity
    return Material(**values, gravity=tuple(float(g) for g in gravity))


def _world(obj) -> np.ndarray:
    import bpy

    from cloth_retarget.blender.mesh_io import MeshSample

    return MeshSample.read(obj, bpy.context.evaluated_depsgraph_get()).world


def bake_blender(scene_: ds.Scene, collide: bool = True) -> dict:
    """Blender's skirt (F, N, 3), colliding with the body or not, and the Material read from its
    Cloth settings."""
    import bpy

    from demo.blender_objects import add_cloth, add_collision, add_pin_group, bake, new_mesh, new_object

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps = ds.FPS
    colliders = bpy.data.collections.new("Colliders")
    scene.collection.children.link(colliders)
    body = new_object("Body", new_mesh("Body", scene_.body_rest, scene_.body_triangles), colliders)
    skirt = new_object("Skirt", new_mesh("Skirt", scene_.skirt_rest, scene_.skirt_quads), scene.collection)
    skirt.parent = body  # its pins ride with the body
    for frame, matrix in enumerate(scene_.matrices, start=1):
        body.location = matrix[:3, 3].tolist()
        body.rotation_euler = (0.0, 0.0, float(np.arctan2(matrix[1, 0], matrix[0, 0])))
        body.keyframe_insert("location", frame=frame)
        body.keyframe_insert("rotation_euler", frame=frame)
    add_pin_group(skirt, scene_.pinned.astype(float))
    add_cloth(skirt, colliders, ds.FRAMES, quality=5)
    if collide:
        add_collision(body)
    material = material_of(skirt.modifiers["Cloth"].settings, scene)
    bake(scene, skirt)
    frames = []
    for frame in range(1, ds.FRAMES + 1):
        scene.frame_set(frame)
        frames.append(_world(skirt))
        if frame in (1, ds.FRAMES) and np.abs(_world(body) - scene_.body_at(frame)).max() > 1e-5:
            raise RuntimeError(f"Blender's body is not the bench's at frame {frame}")
    return {"skirt": np.array(frames), "material": material}


def bake_drops() -> dict[int, np.ndarray]:
    """Blender's drop of a free square of cloth at 24 and 48 fps (fps -> (20, M, 3))."""
    import bpy

    from demo.blender_objects import bake, new_mesh, new_object

    drops = {}
    for fps in (24, 48):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        scene.render.fps = fps
        square, quads = drop_square()
        obj = new_object("Drop", new_mesh("Drop", square, quads), scene.collection)
        cloth = obj.modifiers.new("Cloth", "CLOTH")
        cloth.point_cache.frame_end = 20
        bake(scene, obj)
        drop = []
        for frame in range(1, 21):
            scene.frame_set(frame)
            drop.append(_world(obj))
        drops[fps] = np.array(drop)
    return drops


def drop_square() -> tuple[np.ndarray, np.ndarray]:
    """A 0.3 m square of 10 x 10 vertices, 2 m up: positions, quads."""
    grid = np.stack(np.meshgrid(np.linspace(0.0, 0.3, 10), np.linspace(0.0, 0.3, 10)), axis=-1).reshape(-1, 2)
    index = np.arange(100).reshape(10, 10)
    quads = np.stack([index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]], axis=-1).reshape(-1, 4)
    return np.column_stack([grid, np.full(100, 2.0)]), quads


def blender_results(scene_: ds.Scene, rebake: bool) -> dict:
    path = CACHE / "blender.npz"
    if path.exists() and not rebake:
        data = np.load(path, allow_pickle=False)
        material = Material(**{name: data[name].item() for name in SETTINGS},
                            gravity=tuple(float(g) for g in data["gravity"]))
        drops = {24: data["drop24"], 48: data["drop48"]}
        return {"skirt": data["skirt"], "drops": drops, "material": material}
    results = {**bake_blender(scene_), "drops": bake_drops()}
    CACHE.mkdir(parents=True, exist_ok=True)
    m = results["material"]
    np.savez(path, skirt=results["skirt"], drop24=results["drops"][24], drop48=results["drops"][48],
             gravity=np.array(m.gravity), **{name: np.array(getattr(m, name)) for name in SETTINGS})
    return results


def surfaces(scene_: ds.Scene):
    """The body at each frame (1-based list, None first) as a compiled BodySurface."""
    from cloth_retarget.core import compiled
    from cloth_retarget.core.collision import BodySurface
    from cloth_retarget.core.compiled.surface import SurfaceTree

    tree = SurfaceTree(compiled.load(), scene_.body_rest, scene_.body_triangles)
    return [None] + [BodySurface(scene_.body_at(f), scene_.body_triangles, tree.at(scene_.body_at(f)))
                     for f in range(1, ds.FRAMES + 1)]


def run(model: ClothModel, bodies, guides: np.ndarray, guide_time: float, stepper) -> tuple:
    """Our cloth (F, N, 3) over the frames of ``guides`` (F, N, 3) and the us per vertex and frame."""
    clearance = np.full(model.num_vertices, ds.CLEARANCE)
    state = dynamics.start(model, guides[0])
    frames = [state.positions]
    seconds = 0.0
    for frame in range(2, len(guides) + 1):
        started = time.process_time()
        state = stepper(state, guides[frame - 1], [(bodies[frame], clearance)], guide_time)
        seconds += time.process_time() - started
        frames.append(state.positions)
    return np.array(frames), seconds / (len(guides) - 1) / model.num_vertices * 1e6


def hem_swing(scene_: ds.Scene, frames: np.ndarray) -> np.ndarray:
    """The hem's centre relative to the body's axis (F, 2), m."""
    return frames[:, scene_.hem, :2].mean(axis=1) - scene_.matrices[: len(frames), :2, 3]


def trailing(ours: np.ndarray, theirs: np.ndarray, most: int = 8) -> int:
    """Frames (F, 2) ``ours`` trails ``theirs`` by: the shift of best cross-correlation."""
    inner = slice(most, len(theirs) - most)
    return max(range(-most, most + 1),
               key=lambda s: float(np.sum(ours[most + s: len(ours) - most + s] * theirs[inner])))


def stretch(scene_: ds.Scene, frames: np.ndarray) -> float:
    edges = scene_.topology.edges
    rest = np.linalg.norm(scene_.skirt_rest[edges[:, 1]] - scene_.skirt_rest[edges[:, 0]], axis=1)
    lengths = np.linalg.norm(frames[:, edges[:, 1]] - frames[:, edges[:, 0]], axis=2)
    return float(np.abs(lengths / rest - 1).mean())


def jitter(frames: np.ndarray) -> float:
    height = ds.PROFILE_Z[-1] - ds.PROFILE_Z[0]
    return float(np.linalg.norm(frames[2:] - 2 * frames[1:-1] + frames[:-2], axis=2).mean() / height)


def measures(scene_: ds.Scene, ours: np.ndarray, blender: np.ndarray) -> dict:
    swing, reference = hem_swing(scene_, ours), hem_swing(scene_, blender)
    return {"distance_mm": 1e3 * float(np.linalg.norm(ours - blender, axis=2).mean()),
            "trails": trailing(swing, reference),
            "amplitude": float(np.sqrt((swing[10:] ** 2).sum(1).mean()
                                       / (reference[10:] ** 2).sum(1).mean())),
            "stretch": stretch(scene_, ours), "jitter": jitter(ours)}


def row(m: dict) -> str:
    return (f"{m['distance_mm']:8.1f} {m['trails']:6d} {m['amplitude']:5.2f} {m['stretch']:8.4f} "
            f"{m['jitter']:8.2e}")


def late_guide(scene_: ds.Scene, blender: np.ndarray, delay: int) -> np.ndarray:
    """Blender's skirt ``delay`` frames late, carried by the body from then to now (F, N, 3)."""
    out = []
    for frame in range(1, ds.FRAMES + 1):
        then = max(frame - delay, 1)
        change = scene_.matrices[frame - 1] @ np.linalg.inv(scene_.matrices[then - 1])
        out.append(ds.moved(blender[then - 1], change))
    return np.array(out)


def drop_check(drops: dict) -> list[str]:
    """Our free drop (Blender's default settings: Material's defaults) against Blender's at each
    frame rate: the largest difference of the mean height."""
    square, quads = drop_square()
    model = ClothModel.build(square, ds.quad_topology(len(square), quads), Material())
    lines = []
    for fps, theirs in drops.items():
        state = dynamics.start(model, square)
        heights = [square[:, 2].mean()]
        for _ in range(19):
            state = dynamics.step(model, state, square, [], 1.0 / fps)
            heights.append(state.positions[:, 2].mean())
        fall = theirs[-1, :, 2].mean() - theirs[0, :, 2].mean()
        worst = np.abs(np.array(heights) - theirs[:, :, 2].mean(axis=1)).max()
        lines.append(f"drop at {fps} fps: Blender falls {-fall * 1e3:.0f} mm in 19 frames, ours within "
                     f"{worst * 1e3:.2f} mm of it at every frame")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bake", action="store_true", help="bake Blender's cloth again")
    args = parser.parse_args()
    from bench import dynamics_vbd

    scene_ = ds.scene()
    results = blender_results(scene_, args.bake)
    blender, material = results["skirt"], results["material"]
    model = ClothModel.build(scene_.skirt_rest, scene_.topology, material, scene_.pinned)
    vertices = dynamics_vbd.Vertices(model)
    bodies = surfaces(scene_)
    pins = np.array([scene_.pins_at(f) for f in range(1, ds.FRAMES + 1)])
    for line in drop_check(results["drops"]):
        print(line)
    print(f"Blender: stretch {stretch(scene_, blender):.4f}, jitter {jitter(blender):.2e}")
    header = f"{'run':44} {'dist mm':>8} {'trails':>6} {'amp':>5} {'stretch':>8} {'jitter':>8} {'us/vf':>6}"
    print(header)

    def report(label: str, stepper, guides, guide_time) -> None:
        run(model, bodies, guides[:2], guide_time, stepper)  # compiled (or loaded) before it is timed
        ours, cost = run(model, bodies, guides, guide_time, stepper)
        m = measures(scene_, ours, blender)
        print(f"{label:44} {row(m)} {cost:6.2f}")

    def xpbd(substeps):
        def stepper(state, guide, obstacles, tau):
            return dynamics.step(model, state, guide, obstacles, 1 / ds.FPS, tau, substeps)
        return stepper

    def vbd(substeps, iterations):
        def stepper(state, guide, obstacles, tau):
            return dynamics_vbd.step(model, vertices, state, guide, obstacles, 1 / ds.FPS, tau, iterations,
                                     substeps)
        return stepper

    for factor in (2, 4, 8):
        report(f"free XPBD {factor * material.quality} steps", xpbd(factor * material.quality), pins, np.inf)
    report(f"free VBD {material.quality} steps x 4 sweeps", vbd(material.quality, 4), pins, np.inf)
    report("free VBD 20 steps x 1 sweep", vbd(20, 1), pins, np.inf)
    late = late_guide(scene_, blender, DELAY)
    print(f"{'the guide: Blender ' + str(DELAY) + ' frames late':44} {row(measures(scene_, late, blender))}")
    for tau in GUIDE_TIMES:
        report(f"guided XPBD (default steps), guide time {tau:g} s", xpbd(None), late, tau)
    resting = support(bodies[1].sample(scene_.skirt_rest)[2], *RESTING)
    report("guided XPBD, graded guide times (guide_times)", xpbd(None), late, dynamics.guide_times(resting))


if __name__ == "__main__":
    main()
