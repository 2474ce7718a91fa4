"""The dynamics pass's Material (core/dynamics_model.py) against Blender's Cloth settings."""

from __future__ import annotations

from dataclasses import fields

import bpy
import pytest

from cloth_retarget.core.dynamics_model import Material


def test_the_materials_settings_and_defaults_are_blenders():
    cloth = bpy.types.ClothSettings.bl_rna.properties
    material = Material()
    for field in fields(Material):
        if field.name == "gravity":
            continue
        assert getattr(material, field.name) == pytest.approx(cloth[field.name].default, rel=1e-6), field.name
    gravity = bpy.types.Scene.bl_rna.properties["gravity"].default_array
    assert material.gravity == pytest.approx(tuple(gravity), rel=1e-6)
