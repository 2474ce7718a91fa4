"""What the live preview shows, and what it changes of the user's data to show it.

For each garment previewed, an object of the add-on's own: a mesh of the target cloth's topology
holding the result, its per-vertex measures (core/vertex_quality.py) as float attributes and the
chosen measure's colours as a colour attribute, with a material that shows it. While it is shown
the real target cloth is hidden in the viewport (the eye: it is still evaluated), Solid viewports
colour by attribute, and the source cloth's modifiers left out of what is read are switched off
in viewports (the preview reads the viewport's cloth, as a run reads it). Each object carries a
marker of what it changed, so that the leftovers an undo step or an autosaved file may bring
back are removed and put right (:func:`sweep`).
"""

from __future__ import annotations

import json

import bpy
import numpy as np

from ..core.topology import Topology
from ..core.vertex_quality import MEASURES, VertexQuality, colours
from . import modifier_stack
from .mesh_io import new_mesh

NAME = "Cloth Retarget Preview"
#: Custom property on the preview's objects, meshes and materials; on an object, what to put back.
MARKER = "cloth_retarget_preview"
COLOUR_ATTRIBUTE = "cloth_retarget_colour"
#: The float attribute of each measure, by measure name.
ATTRIBUTES = {item.name: f"cloth_retarget_{item.name.lower()}" for item in MEASURES}
#: The Solid shading colour that shows colour attributes ("Attribute" in the viewport's menu).
ATTRIBUTE_SHADING = "VERTEX"
NEUTRAL = (0.5, 0.5, 0.5)  # linear grey, before any frame is computed


class Display:
    """The preview object of one garment (``name``), its mesh and material, and what was changed
    of the user's to show it; :meth:`remove` puts it all back and removes them."""

    def __init__(self, scene: bpy.types.Scene, name: str, target: bpy.types.Object, topology: Topology,
                 source_cloth: bpy.types.Object, shading: bool):
        self.target = target
        self.object = self.mesh = self.material = None
        self.hidden: list[tuple[bpy.types.ViewLayer, bool]] = []
        self.shading: list[tuple[bpy.types.SpaceView3D, str]] = []
        self.muted: list[bpy.types.Modifier] = []
        try:
            for modifier in modifier_stack.left_out(source_cloth):
                modifier.show_viewport = False
                self.muted.append(modifier)
            self.mesh = _new_mesh(name, topology, target.data)
            self.material = _new_material(name)
            self.mesh.materials.append(self.material)
            self.object = bpy.data.objects.new(name, self.mesh)
            self.object.hide_select = self.object.hide_render = True  # never edited, never rendered
            scene.collection.objects.link(self.object)
            for layer in scene.view_layers:
                was = _hidden_in(target, layer)
                if was is not None:
                    self.hidden.append((layer, was))
                    target.hide_set(True, view_layer=layer)
            places = _viewport_places() if shading else []
            for space in _viewport_spaces(places):
                self.shading.append((space, space.shading.color_type))
                space.shading.color_type = ATTRIBUTE_SHADING
            self.object[MARKER] = json.dumps({
                "hidden": [[target.name, scene.name, layer.name, was] for layer, was in self.hidden],
                "shading": [[*place, was] for place, (_, was) in zip(places, self.shading)],
                "muted": [[modifier.id_data.name, modifier.name] for modifier in self.muted],
            })
        except BaseException:
            self.remove()
            raise

    def write(self, positions: np.ndarray, quality: VertexQuality | None, name: str, scale: float) -> None:
        """World positions (N, 3), the measures and the colours of measure ``name`` at ``scale``."""
        mesh = self.mesh
        mesh.attributes["position"].data.foreach_set("vector",
                                                     np.ascontiguousarray(positions, np.float32).ravel())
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
        for modifier in self.muted:
            try:
                modifier.show_viewport = True
            except ReferenceError:  # the user deleted it, or its object
                pass
        for block, collection in ((self.object, bpy.data.objects), (self.mesh, bpy.data.meshes),
                                  (self.material, bpy.data.materials)):
            if block is not None:
                collection.remove(block)


def _hidden_in(obj: bpy.types.Object, layer: bpy.types.ViewLayer) -> bool | None:
    """Whether ``obj`` is hidden (the eye) in ``layer``; None if it is not in that view layer."""
    hidden = obj.hide_get(view_layer=layer)  # also brings the layer's object list up to date
    return hidden if layer.objects.get(obj.name) == obj else None


def evaluated_in(obj: bpy.types.Object, layer: bpy.types.ViewLayer) -> bool:
    """Whether ``layer``'s depsgraph evaluates ``obj``: it is not disabled in viewports and a
    collection of the layer holds it with none above excluded or disabled in viewports (hidden with
    the eye, it is still evaluated). Otherwise the depsgraph may still hold it, referenced by the
    settings, but with its mesh as it is at rest."""
    def enabled(holder: bpy.types.LayerCollection) -> bool:
        if holder.exclude or holder.collection.hide_viewport:
            return False
        return holder.collection.objects.get(obj.name) == obj or any(enabled(child)
                                                                     for child in holder.children)
    return not obj.hide_viewport and enabled(layer.layer_collection)


def _viewport_places() -> list[tuple[str, int, int]]:
    """(screen name, area index, space index) of every 3D viewport, as the marker records them."""
    return [(screen.name, a, s) for screen in bpy.data.screens for a, area in enumerate(screen.areas)
            for s, space in enumerate(area.spaces) if space.type == "VIEW_3D"]


def _viewport_spaces(places: list[tuple[str, int, int]]) -> list[bpy.types.SpaceView3D]:
    return [bpy.data.screens[screen].areas[a].spaces[s] for screen, a, s in places]


def _new_mesh(name: str, topology: Topology, like: bpy.types.Mesh) -> bpy.types.Mesh:
    """A mesh of ``topology`` with the measures' float attributes and the colour attribute, and the
    flat faces of ``like`` (the target cloth's mesh) where it has the same faces."""
    mesh = new_mesh(name, topology)
    sizes = topology.polygon_sizes
    sharp = like.attributes.get("sharp_face")
    if sharp is not None and len(like.polygons) == len(sizes):
        flags = np.empty(len(sizes), dtype=bool)
        sharp.data.foreach_get("value", flags)
        mesh.attributes.new("sharp_face", "BOOLEAN", "FACE").data.foreach_set("value", flags)
    for attribute in ATTRIBUTES.values():
        mesh.attributes.new(attribute, "FLOAT", "POINT")
    mesh.color_attributes.active_color = mesh.color_attributes.new(COLOUR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    mesh[MARKER] = True
    return mesh


def _new_material(name: str) -> bpy.types.Material:
    """Shows the colour attribute in Material Preview and Rendered shading too."""
    material = bpy.data.materials.new(name)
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


def sweep() -> list[str]:
    """Remove what a preview left in the data (an undo step taken, or a file autosaved, while it
    was on) and put back what it changed, as its marker says; the names removed."""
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
        for name, modifier in record.get("muted", []):
            cloth = bpy.data.objects.get(name)
            if cloth is not None and modifier in cloth.modifiers:
                cloth.modifiers[modifier].show_viewport = True
        removed.append(obj.name)
        bpy.data.objects.remove(obj)
    for collection in (bpy.data.meshes, bpy.data.materials):
        for block in [block for block in collection if MARKER in block]:
            removed.append(block.name)
            collection.remove(block)
    return removed
