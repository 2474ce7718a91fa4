"""The live preview: the target cloth shows the retarget of the current frame, with its quality.

Turning it on does the rest frame's work once, as a run would (pipeline.Inputs at the rest frame,
the scene's binding or a new one kept in memory, the core's Retargeter), and releases the
evaluation. From then on every frame change (scrubbing, playback, a jump) reads the source body,
the source cloth and the target body from the user's own evaluated depsgraph (a frame-change
handler may not change the user's frame) and retargets that frame: no bake, no file.

What it shows is the add-on's own: a preview object with a mesh of the target cloth's topology
holding the result, its per-vertex measures (core/vertex_quality.py) as float attributes and the
chosen measure's colours as a colour attribute, with a material that shows it. While it is on, the
real target cloth is hidden in the viewport (the eye: it is still evaluated) and Solid viewports
colour by attribute. A timer follows the settings: another option makes a new Retargeter, another
measure or scale new colours, other objects, rest frame, pin group or binding options a new start.

Nothing of it reaches the user's file: before a save everything is put back as the user had it
and removed (pipeline.suspend_runs, as for runs), and set up again after; an undo, a redo or
loading a file turns it off first. The preview object carries a marker of what it changed, so the
leftovers an undo step or an autosaved file may bring back are removed and put right (:func:`sweep`).
"""

from __future__ import annotations

import json
import time
from typing import NamedTuple

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..core.checks import first_non_finite
from ..core.collision import BodySurface
from ..core.options import ROLE_NAMES, RetargetOptions, option_specs
from ..core.retarget import FrameResult, Retargeter
from ..core.topology import Topology
from ..core.vertex_quality import MEASURES, VertexQuality, colours, measure, rest_length_scale
from . import kernels, pipeline
from .mesh_io import MeshSample, evaluated_mesh, world_normals
from .pipeline import RetargetError

NAME = "Cloth Retarget Preview"
#: Custom property on the preview's object, mesh and material; on the object, what to put back.
MARKER = "cloth_retarget_preview"
COLOUR_ATTRIBUTE = "cloth_retarget_colour"
#: The float attribute of each measure, by measure name.
ATTRIBUTES = {item.name: f"cloth_retarget_{item.name.lower()}" for item in MEASURES}
#: Seconds between two looks at the settings.
TICK = 0.1
#: The Solid shading colour that shows colour attributes ("Attribute" in the viewport's menu).
ATTRIBUTE_SHADING = "VERTEX"
NEUTRAL = (0.5, 0.5, 0.5)  # linear grey, before any frame is computed


class SettingsKey(NamedTuple):
    """What the preview depends on, in three parts that each need less work when they change."""

    restart: tuple  #: objects, rest frame, pin group, binding and drape options: the rest frame again
    options: RetargetOptions  #: a new Retargeter
    display: tuple  #: measure and its scale: new colours


def settings_key(scene: bpy.types.Scene) -> SettingsKey:
    job = pipeline.job_from_scene(scene)  # checks the options' values
    settings = scene.cloth_retarget
    shown = measure(settings.preview_measure)
    drape = tuple(getattr(job.options, spec.name) for spec in option_specs() if spec.step == "drape")
    return SettingsKey((tuple(job.objects[role] for role in ROLE_NAMES), job.rest_frame, job.pin_group,
                        job.bind_options, drape), job.options,
                       (shown.name, shown.scale_in_values(getattr(settings, shown.setting))))


class _Display:
    """The preview object, its mesh and material, and what was changed of the user's to show it
    (the target cloth hidden in each view layer, Solid viewports colouring by attribute);
    :meth:`remove` puts it all back and removes them."""

    def __init__(self, scene: bpy.types.Scene, target: bpy.types.Object, topology: Topology):
        self.target = target
        self.object = self.mesh = self.material = None
        self.hidden: list[tuple[bpy.types.ViewLayer, bool]] = []
        self.shading: list[tuple[bpy.types.SpaceView3D, str]] = []
        try:
            self.mesh = _new_mesh(topology, target.data)
            self.material = _new_material()
            self.mesh.materials.append(self.material)
            self.object = bpy.data.objects.new(NAME, self.mesh)
            self.object.hide_select = self.object.hide_render = True  # never edited, never rendered
            scene.collection.objects.link(self.object)
            for layer in scene.view_layers:
                was = _hidden_in(target, layer)
                if was is not None:
                    self.hidden.append((layer, was))
                    target.hide_set(True, view_layer=layer)
            places = _viewport_places()
            for space in _viewport_spaces(places):
                self.shading.append((space, space.shading.color_type))
                space.shading.color_type = ATTRIBUTE_SHADING
            self.object[MARKER] = json.dumps({
                "hidden": [[target.name, scene.name, layer.name, was] for layer, was in self.hidden],
                "shading": [[*place, was] for place, (_, was) in zip(places, self.shading)],
            })
        except BaseException:
            self.remove()
            raise

    def write(self, positions: np.ndarray, quality: VertexQuality | None, name: str, scale: float) -> None:
        """World positions (N, 3), the measures and the colours of measure ``name`` at ``scale``."""
        mesh = self.mesh
        mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(positions, np.float32).ravel())
        if quality is None:
            rgba = np.tile(np.array([*NEUTRAL, 1.0], np.float32), (len(positions), 1))
        else:
            for measure_name, values in quality.values.items():
                mesh.attributes[ATTRIBUTES[measure_name]].data.foreach_set("value", values.astype(np.float32))
            rgba = colours(name, quality.values[name], scale)
        mesh.attributes[COLOUR_ATTRIBUTE].data.foreach_set("color", rgba.ravel())
        mesh.update()

    def remove(self) -> None:
        try:
            for layer, was in self.hidden:
                self.target.hide_set(was, view_layer=layer)
        except ReferenceError:  # the user deleted the target cloth or its view layer
            pass
        for space, was in self.shading:
            try:
                space.shading.color_type = was
            except ReferenceError:  # its workspace was deleted
                pass
        _remove(self.object, self.mesh, self.material)


def _hidden_in(obj: bpy.types.Object, layer: bpy.types.ViewLayer) -> bool | None:
    """Whether ``obj`` is hidden (the eye) in ``layer``; None if it is not in that view layer."""
    hidden = obj.hide_get(view_layer=layer)  # also brings the layer's object list up to date
    return hidden if layer.objects.get(obj.name) == obj else None


def _evaluated_in(obj: bpy.types.Object, layer: bpy.types.ViewLayer) -> bool:
    """Whether ``layer``'s depsgraph evaluates ``obj``: it is not disabled in viewports and a
    collection of the layer holds it with none above excluded or disabled in viewports (hidden with
    the eye, it is still evaluated). Otherwise the depsgraph may still hold it, referenced by the
    settings, but with its mesh as it is at rest."""
    def enabled(holder: bpy.types.LayerCollection) -> bool:
        if holder.exclude or holder.collection.hide_viewport:
            return False
        return holder.collection.objects.get(obj.name) == obj or any(enabled(child) for child in holder.children)
    return not obj.hide_viewport and enabled(layer.layer_collection)


def _viewport_places() -> list[tuple[str, int, int]]:
    """(screen name, area index, space index) of every 3D viewport, as the marker records them."""
    return [(screen.name, a, s) for screen in bpy.data.screens for a, area in enumerate(screen.areas)
            for s, space in enumerate(area.spaces) if space.type == "VIEW_3D"]


def _viewport_spaces(places: list[tuple[str, int, int]]) -> list[bpy.types.SpaceView3D]:
    return [bpy.data.screens[screen].areas[a].spaces[s] for screen, a, s in places]


def _new_mesh(topology: Topology, like: bpy.types.Mesh) -> bpy.types.Mesh:
    """A mesh of ``topology`` with the measures' float attributes and the colour attribute, and the
    flat faces of ``like`` (the target cloth's mesh) where it has the same faces."""
    mesh = bpy.data.meshes.new(NAME)
    sizes = topology.polygon_sizes
    mesh.vertices.add(topology.num_vertices)
    mesh.loops.add(len(topology.corner_vertices))
    mesh.polygons.add(len(sizes))
    mesh.loops.foreach_set("vertex_index", topology.corner_vertices.astype(np.int32))
    mesh.polygons.foreach_set("loop_start", (np.cumsum(sizes) - sizes).astype(np.int32))
    mesh.update(calc_edges=True)
    sharp = like.attributes.get("sharp_face")
    if sharp is not None and len(like.polygons) == len(sizes):
        flags = np.empty(len(sizes), dtype=bool)
        sharp.data.foreach_get("value", flags)
        mesh.attributes.new("sharp_face", "BOOLEAN", "FACE").data.foreach_set("value", flags)
    for name in ATTRIBUTES.values():
        mesh.attributes.new(name, "FLOAT", "POINT")
    mesh.color_attributes.active_color = mesh.color_attributes.new(COLOUR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    mesh[MARKER] = True
    return mesh


def _new_material() -> bpy.types.Material:
    """Shows the colour attribute in Material Preview and Rendered shading too."""
    material = bpy.data.materials.new(NAME)
    if bpy.app.version < (5, 0, 0):  # always true from 5.0 (and deprecated)
        material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    shader = next((node for node in nodes if node.type == "BSDF_PRINCIPLED"), None)
    if shader is None:
        shader = nodes.new("ShaderNodeBsdfPrincipled")
        output = next(node for node in nodes if node.type == "OUTPUT_MATERIAL")
        links.new(shader.outputs[0], output.inputs["Surface"])
    attribute = nodes.new("ShaderNodeVertexColor")
    attribute.layer_name = COLOUR_ATTRIBUTE
    links.new(attribute.outputs["Color"], shader.inputs["Base Color"])
    material[MARKER] = True
    return material


def _remove(obj: bpy.types.Object | None, mesh: bpy.types.Mesh | None, material: bpy.types.Material | None) -> None:
    for block, collection in ((obj, bpy.data.objects), (mesh, bpy.data.meshes), (material, bpy.data.materials)):
        if block is not None:
            collection.remove(block)


class Preview:
    """The preview of ``scene``'s settings; raises :class:`RetargetError` naming what is wrong.

    :meth:`update` retargets the frame a depsgraph has evaluated and shows it; :attr:`result`,
    :attr:`quality`, :attr:`frame` and :attr:`seconds` are the last frame's. :meth:`suspend` and
    :meth:`resume` take everything out of the user's data and put it back (around a save).
    """

    def __init__(self, scene: bpy.types.Scene):
        self.scene = scene
        self.key = settings_key(scene)
        self.job = pipeline.job_from_scene(scene)
        with pipeline.Inputs(self.job, writes_output=False) as inputs:
            (self._binding,), _ = pipeline.bindings_for(inputs, rebind=False)  # a new one is not stored
            self._target, self._pinned = inputs.targets[0], inputs.pinned
            self.retargeter: Retargeter = pipeline.make_retargeter(inputs, self._binding)
        rest = self._target.rest
        self._topology = self._target.topology["target_cloth"]
        self._length_scale = rest_length_scale(rest["source_cloth"].world, rest["target_cloth"].world,
                                               self._topology.edges)
        self.result: FrameResult | None = None
        self.quality: VertexQuality | None = None
        self.frame: int | None = None
        self.seconds = 0.0
        self.problem = ""
        self.suspended = False
        self._display: _Display | None = _Display(scene, self.job.objects["target_cloth"], self._topology)
        self._show()

    @property
    def object(self) -> bpy.types.Object | None:
        """The preview object (None while suspended)."""
        return None if self._display is None else self._display.object

    def update(self, depsgraph: bpy.types.Depsgraph) -> None:
        """Retarget the frame ``depsgraph`` has evaluated and show it; a problem with the inputs
        at that frame is kept in :attr:`problem` (the last good frame stays shown)."""
        started = time.perf_counter()
        frame = self.scene.frame_current
        try:
            source_body = self._sample("source_body", depsgraph, frame)
            source_cloth = self._sample("source_cloth", depsgraph, frame)
            body = self._sample("target_body", depsgraph, frame)
        except RetargetError as error:
            self.problem = str(error)
            return
        obj, topology = self.job.objects["target_body"], self._target.topology["target_body"]
        surface = BodySurface(body.world, topology.triangles,
                              kernels.nearest_query(obj, depsgraph, topology, body),
                              world_normals(evaluated_mesh(obj, depsgraph), body.matrix))
        self.result = self.retargeter.frame(source_body.world, source_cloth.world, surface)
        # The run's distances are exact only near the body (lower bounds further out, which is all
        # penetration needs): the colours need them all.
        distance = surface.sample(self.result.cloth, self.result.nearest_triangle)[2]
        self.quality = VertexQuality.of(self.result.cloth, distance, self.result.transferred,
                                        source_cloth.world, self._topology.edges, self._length_scale)
        self.frame, self.problem = frame, ""
        self._show()
        self.seconds = time.perf_counter() - started

    def _sample(self, role: str, depsgraph: bpy.types.Depsgraph, frame: int) -> MeshSample:
        obj = self.job.objects[role]
        if not _evaluated_in(obj, depsgraph.view_layer):
            raise RetargetError(f"{self.job.name(role)} is disabled in viewports, or not in view layer "
                                f"'{depsgraph.view_layer.name}': the preview reads what the viewport evaluates "
                                "(hidden with the eye is fine)")
        sample = MeshSample.read(obj, depsgraph)
        expected = len(self._target.rest[role].world)
        if len(sample.world) != expected:
            raise RetargetError(f"{self.job.name(role)} has {len(sample.world)} vertices at frame {frame} but "
                                f"had {expected} at the rest frame")
        bad = first_non_finite(sample.world)
        if bad is not None:
            raise RetargetError(f"{self.job.name(role)} has a coordinate that is not a finite number at "
                                f"frame {frame} (vertex {bad})")
        return sample

    def _show(self) -> None:
        if self._display is None:
            return
        positions = self._target.rest["target_cloth"].world if self.result is None else self.result.cloth
        name, scale = self.key.display
        self._display.write(positions, self.quality, name, scale)

    def refresh(self) -> None:
        """Follow the settings (the timer's work): new colours, a new Retargeter, or a new start."""
        self.resume()
        key = settings_key(self.scene)
        if key.restart != self.key.restart:
            start(self.scene)
        elif key.options != self.key.options:
            self.key = key
            self.retargeter = pipeline.make_retargeter(self._target, self._binding, key.options, pinned=self._pinned)
            if bpy.context.scene == self.scene:
                self.update(bpy.context.evaluated_depsgraph_get())
        elif key.display != self.key.display:
            self.key = key
            self._show()

    def inputs_updated(self, depsgraph: bpy.types.Depsgraph) -> bool:
        """Whether ``depsgraph``'s last update changed an input's shape or place."""
        inputs = [self.job.objects[role] for role in ("source_body", "source_cloth", "target_body")]
        return any(update.id.original in inputs and (update.is_updated_geometry or update.is_updated_transform)
                   for update in depsgraph.updates if isinstance(update.id, bpy.types.Object))

    def suspend(self) -> None:
        """Put the user's data back as the user had it (before a save)."""
        if self._display is not None:
            self._display.remove()
            self._display = None
        self.suspended = True

    def resume(self) -> None:
        if self.suspended:
            self.suspended = False
            self._display = _Display(self.scene, self.job.objects["target_cloth"], self._topology)
            self._show()


# --- the one preview of the session -----------------------------------------------------------

_preview: Preview | None = None
_problem = ""  # why the preview could not start or went off, for the panel


def active() -> Preview | None:
    return _preview


def problem() -> str:
    """What keeps the preview from showing the current frame (empty when nothing does)."""
    return _preview.problem if _preview is not None else _problem


def start(scene: bpy.types.Scene) -> Preview:
    """Turn the preview on for ``scene`` (off first, if it was on) and show the current frame."""
    global _preview, _problem
    _close()
    try:
        preview = Preview(scene)
    except RetargetError as error:
        _problem = str(error)
        raise
    _preview, _problem = preview, ""
    pipeline._ACTIVE.append(preview)  # a save suspends it as it does runs
    _add_handlers(WHILE_ON)
    if not bpy.app.timers.is_registered(_tick):
        bpy.app.timers.register(_tick, first_interval=TICK)
    if bpy.context.scene == scene:
        preview.update(bpy.context.evaluated_depsgraph_get())
    return preview


def stop(why: str = "") -> None:
    """Turn the preview off: the scene as it was before (``why``: the panel says why it went off)."""
    _close(why)
    if bpy.app.timers.is_registered(_tick):  # bpy 4.2 crashes at exit on a timer left registered
        bpy.app.timers.unregister(_tick)


def _close(why: str = "") -> None:
    global _preview, _problem
    preview, _preview, _problem = _preview, None, why
    _remove_handlers(WHILE_ON)
    if preview is not None:
        pipeline._ACTIVE.remove(preview)
        preview.suspend()


def _run_going_on() -> bool:
    return any(entry is not _preview for entry in pipeline._ACTIVE)


def _tick() -> float | None:
    """Every TICK seconds while the preview is on: follow the settings. (It goes off by returning
    None: a timer does not unregister itself.)"""
    if _preview is not None and not _run_going_on():
        try:
            _preview.refresh()
        except RetargetError as error:  # a new start failed: the panel says why
            _close(str(error))
        except ReferenceError:
            _close("an input object was deleted")
    return TICK if _preview is not None else None


@persistent
def _on_frame_change(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph | None = None) -> None:
    if _preview is None or scene != _preview.scene or _run_going_on() or bpy.app.is_job_running("RENDER"):
        return
    try:
        _preview.resume()
        _preview.update(depsgraph or bpy.context.evaluated_depsgraph_get())
    except ReferenceError:
        stop("an input object was deleted")


@persistent
def _on_depsgraph_update(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph) -> None:
    """An input edited without a frame change (a pose, a shape key) is previewed too."""
    if _preview is None or scene != _preview.scene or _preview.suspended or _run_going_on():
        return
    try:
        if _preview.inputs_updated(depsgraph):
            _preview.update(depsgraph)
    except ReferenceError:
        stop("an input object was deleted")


def _turn_off(why: str):
    @persistent
    def turn_off(*_args) -> None:
        if _preview is not None:
            stop(f"turned off by {why}")
    return turn_off


@persistent
def _sweep(*_args) -> None:
    sweep()


@persistent
def _loaded(*_args) -> None:
    global _problem
    _problem = ""  # another file: why the last one's preview went off is no news here
    sweep()


def sweep() -> list[str]:
    """Remove what a preview left in the data (an undo step taken, or a file autosaved, while it
    was on) and put back what it changed, as its marker says; the names removed. Nothing while
    a preview is on (its own blocks are not leftovers)."""
    if _preview is not None:
        return []
    removed = []
    for obj in [obj for obj in bpy.data.objects if MARKER in obj]:
        record = json.loads(obj[MARKER])
        for name, scene, layer, was in record["hidden"]:
            target, scene = bpy.data.objects.get(name), bpy.data.scenes.get(scene)
            layer = scene.view_layers.get(layer) if scene is not None else None
            if target is not None and layer is not None and _hidden_in(target, layer) is not None:
                target.hide_set(was, view_layer=layer)
        for screen, area, space, was in record["shading"]:
            try:
                shading = _viewport_spaces([(screen, area, space)])[0].shading
            except (KeyError, IndexError, AttributeError):  # another file's screens
                continue
            if shading.color_type == ATTRIBUTE_SHADING:  # as the preview left it
                shading.color_type = was
        removed.append(obj.name)
        bpy.data.objects.remove(obj)
    for collection in (bpy.data.meshes, bpy.data.materials):
        for block in [block for block in collection if MARKER in block]:
            removed.append(block.name)
            collection.remove(block)
    return removed


#: Handlers there only while the preview is on: a frame change costs nothing otherwise, and a
#: signal that arrives in a handler is lost to Blender's handler call (a headless run's SIGTERM).
WHILE_ON = {
    "frame_change_post": _on_frame_change,
    "depsgraph_update_post": _on_depsgraph_update,
}

#: Handlers there while the add-on is: the preview off before undo and loading, leftovers swept.
HANDLERS = {
    "undo_pre": _turn_off("undo"),
    "redo_pre": _turn_off("redo"),
    "load_pre": _turn_off("loading a file"),
    "undo_post": _sweep,
    "redo_post": _sweep,
    "load_post": _loaded,
}


def _add_handlers(handlers: dict) -> None:
    for name, handler in handlers.items():
        if handler not in getattr(bpy.app.handlers, name):
            getattr(bpy.app.handlers, name).append(handler)


def _remove_handlers(handlers: dict) -> None:
    for name, handler in handlers.items():
        if handler in getattr(bpy.app.handlers, name):
            getattr(bpy.app.handlers, name).remove(handler)


def register_handlers() -> None:
    _add_handlers(HANDLERS)


def unregister_handlers() -> None:
    stop()
    _remove_handlers(HANDLERS)
