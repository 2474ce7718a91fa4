"""Fit Target Cloth keeps a garment's proportions and squashes none of its edges, on bodies where
it did not: the demo's woman's skirt on its man (0.88 of its length relative to his height),
and bench/looks_simulated's straight inner skirt on its wide man (an edge at 0.19 of the
garment's scale, which build.py had to dress by hand). Heights from the bodies' vertices,
lengths and edges from the meshes (bench/fit_proportions.py), not from what the fit says."""

import bpy
import numpy as np
import pytest

from bench.fit_proportions import KEPT_WITHIN, SHORTEST, fit_and_measure


@pytest.fixture
def wide_man(addon):
    """bench/looks_simulated's layers_wide_man at its rest frame, without its simulations: the
    woman in its inner skirt (pinned at the top), the wide-hipped man."""
    from bench.looks_simulated import build
    from bench.looks_simulated.scenes import CASES

    case = next(case for case in CASES if case.name == "layers_wide_man")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, case.frames
    made = {character.name: build._character(case, character, index * build.SPACING, None, lambda _: None)
            for index, character in enumerate((case.source, *case.targets))}
    rig, body = made[case.source.name]
    layer = case.layers[0]
    garment = build._garments(case, rig, body)[0][0]  # (garments, their parts): the inner skirt
    cloth = build._garment_object(f"Woman {layer.name}", garment, layer, rig, body.users_collection[0])
    return body, cloth, made[case.targets[0].name][1]


def test_the_wide_mans_inner_skirt_keeps_its_proportions_and_squashes_no_edge(wide_man):
    source_body, cloth, target_body = wide_man
    measures, _, report = fit_and_measure(source_body, cloth, target_body)
    assert measures["kept"] == pytest.approx(1.0, abs=KEPT_WITHIN)
    assert measures["shortest"] > SHORTEST, f"an edge at {measures['shortest']:.2f} of the garment's scale"
    assert report.facts["shortest_edge"] == pytest.approx(measures["shortest"], rel=1e-3)
    assert not report.warnings
    pinned = np.flatnonzero([any(g.group == cloth.vertex_groups["pin"].index and g.weight > 0.5
                                 for g in v.groups) for v in cloth.data.vertices])
    assert report.facts["pinned"] == len(pinned)
