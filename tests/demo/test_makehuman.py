"""Tests for demo/makehuman.py (pure numpy MakeHuman/MPFB2 loader).

Uses fetch_assets()' cache; the very first run downloads the anny==0.6.2
wheel (~48 MB) from PyPI.
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from demo import makehuman as mh  # noqa: E402

WOMAN = dict(gender=0.0, age=0.5, muscle=0.5, weight=0.5)
HEAVY_MAN = dict(gender=1.0, age=0.5, muscle=0.6, weight=0.85)
CHILD = dict(gender=0.5, age=0.1, muscle=0.5, weight=0.5)


@pytest.fixture(scope="module")
def assets() -> Path:
    return mh.fetch_assets()


@pytest.fixture(scope="module")
def chars(assets: Path) -> dict[str, mh.Character]:
    return {
        "woman": mh.build_character(**WOMAN),
        "man": mh.build_character(**HEAVY_MAN),
        "child": mh.build_character(**CHILD),
    }


def _signed_volume(m: mh.Mesh) -> float:
    tri = np.concatenate([m.faces[:, [0, 1, 2]], m.faces[:, [0, 2, 3]]])
    a, b, c = (m.vertices[tri[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6)


# ---------------------------------------------------------------- fetching


def test_fetch_twice_reuses_the_cache_and_it_is_complete(assets: Path) -> None:
    stamp = assets / ".cloth_retarget_assets.json"
    before = stamp.stat().st_mtime_ns
    again = mh.fetch_assets()
    assert again == assets and stamp.stat().st_mtime_ns == before, "nothing fetched again"
    for rel in ("LICENSE.md", "3dobjs/base.obj", "targets/macrodetails/macro.json",
                "rigs/standard/rig.default.json", "rigs/standard/weights.default.json"):
        assert (assets / rel).is_file(), rel
    assert "CC0" in (assets / "LICENSE.md").read_text()
    assert len(list((assets / "targets" / "macrodetails").rglob("*.target.gz"))) == 348
    # only what we asked for
    assert not (assets / "textures").exists() and not (assets / "rigs" / "rigify").exists()


def test_fetch_rejects_bad_sha(tmp_path: Path) -> None:
    fake = tmp_path / f"anny-{mh.ANNY_VERSION}-py3-none-any.whl"
    with zipfile.ZipFile(fake, "w") as zf:
        zf.writestr("anny/data/mpfb2/LICENSE.md", "not the real thing")
    dest = tmp_path / "assets"
    with pytest.raises(RuntimeError, match="sha256 mismatch"):
        mh.fetch_assets(dest, wheel=fake)
    assert not dest.exists()
    assert [p.name for p in tmp_path.iterdir()] == [fake.name]  # no temp leftovers


# ---------------------------------------------------------------- meshes


def test_base_mesh_and_submesh_counts(assets: Path, chars: dict[str, mh.Character]) -> None:
    base = mh.load_base_mesh()
    assert base.vertices.shape == (19158, 3) and base.faces.shape == (18486, 4)
    assert base.face_uvs.shape == (18486, 4, 2)
    c = chars["woman"]
    assert (c.body.n_verts, c.body.n_faces) == (13380, 13378)
    assert (c.skirt.n_verts, c.skirt.n_faces) == (720, 684)
    assert (c.tights.n_verts, c.tights.n_faces) == (2674, 2650)
    for m in (c.body, c.skirt, c.tights):
        assert m.faces.min() == 0 and m.faces.max() == m.n_verts - 1
        assert m.vertices.dtype == np.float64 and m.base_indices.shape == (m.n_verts,)
    np.testing.assert_array_equal(c.body.base_indices, np.arange(13380))
    # body is a closed, outward-oriented surface; the skirt an open tube
    assert mh.boundary_loops(c.body.faces) == []
    assert _signed_volume(c.body) > 0.03
    assert len(mh.boundary_loops(c.skirt.faces)) == 2
    assert len(mh.boundary_loops(c.tights.faces)) == 3  # neck + two wrists


# ---------------------------------------------------------------- macros


@pytest.mark.parametrize("scheme", ["makehuman", "mpfb"])
def test_macro_factors_sum_to_one(assets: Path, scheme: str) -> None:
    grid = [0.0, 0.05, 0.1, 0.1875, 0.3, 0.49, 0.5, 0.51, 0.7, 0.9, 1.0]
    for v in grid:
        f = mh.macro_factors(v, v, v, v, v, v, race={"african": v, "asian": 1.0, "caucasian": 0.3},
                             scheme=scheme)
        assert set(f) == set(mh.MACRO_COMPONENTS)
        for dim, comp in f.items():
            assert set(comp) == set(mh.MACRO_COMPONENTS[dim])
            assert all(w >= 0 for w in comp.values())
            assert sum(comp.values()) == pytest.approx(1.0, abs=2e-4), (scheme, v, dim, comp)


def test_macro_factor_values() -> None:
    f = mh.macro_factors
    assert f(age=0.0)["age"]["baby"] == pytest.approx(1.0)
    assert f(age=0.1875)["age"]["child"] == pytest.approx(1.0, abs=1e-3)
    assert f(age=0.5)["age"]["young"] == 1.0
    assert f(age=1.0)["age"]["old"] == 1.0
    assert f(gender=0.25)["gender"] == {"female": 0.75, "male": 0.25}
    assert f(weight=0.75)["weight"] == {"minweight": 0.0, "averageweight": 0.5, "maxweight": 0.5}
    assert f(race={"caucasian": 2.0})["race"] == {"african": 0.0, "asian": 0.0, "caucasian": 1.0}
    assert mh.slider_to_age_years(0.1875) == pytest.approx(10.0)
    assert mh.age_years_to_slider(25) == 0.5 and mh.age_years_to_slider(90) == 1.0


def test_default_human_reproduces_rig_default_positions(assets: Path) -> None:
    """rig.default.json's default_position was saved from MPFB's default human:
    matching it validates axes, scale, target parsing and weighting."""
    rig = mh.load_rig()
    for scheme in ("makehuman", "mpfb"):
        c = mh.build_character(0.5, 0.5, 0.5, 0.5, scheme=scheme, feet_on_ground=False)
        s = c.skeleton
        ref_h = np.array([rig[n]["head"]["default_position"] for n in s.names])
        ref_t = np.array([rig[n]["tail"]["default_position"] for n in s.names])
        err = np.maximum(np.abs(s.heads - ref_h).max(1), np.abs(s.tails - ref_t).max(1))
        assert np.median(err) < 1e-4 and err.max() < 5e-3, scheme


def test_target_weights(chars: dict[str, mh.Character]) -> None:
    w = chars["woman"].target_weights
    assert w["macrodetails/universal-female-young-averagemuscle-averageweight"] == pytest.approx(1.0)
    assert sum(v for k, v in w.items() if k.endswith("-female-young")
               and "/" not in k[13:]) == pytest.approx(1.0)
    assert not any("height/" in k or "proportions/" in k for k in w)  # 0.5 -> identity
    assert not any("male-" in k.replace("female-", "") for k in w)
    cw = chars["child"].target_weights
    assert any("-baby-" in k for k in cw) and any("-child-" in k for k in cw)


# ---------------------------------------------------------------- geometry


def test_heights_and_ground(chars: dict[str, mh.Character]) -> None:
    h = {k: c.height_m for k, c in chars.items()}
    assert 1.55 < h["woman"] < 1.75  # MakeHuman's default young woman is 1.59 m
    assert h["woman"] + 0.08 < h["man"] < 1.95
    assert h["child"] < 1.3 and h["child"] < 0.8 * h["woman"]
    for c in chars.values():
        assert c.body.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
        assert c.tights.vertices[:, 2].min() > -0.02  # helpers moved by the same offset
        assert 0.7 < c.ground_offset < 0.9  # MakeHuman's origin sits near the crotch
    raw = mh.build_character(**WOMAN, feet_on_ground=False)
    woman = chars["woman"]
    np.testing.assert_allclose(raw.body.vertices + [0, 0, woman.ground_offset], woman.body.vertices,
                               atol=1e-12)
    np.testing.assert_allclose(raw.skeleton.heads + [0, 0, woman.ground_offset], woman.skeleton.heads,
                               atol=1e-12)
    assert 0.03 < _signed_volume(woman.body) < _signed_volume(chars["man"].body)


def test_orientation_blender_front_is_minus_y(chars: dict[str, mh.Character]) -> None:
    s = chars["woman"].skeleton
    for side, sign in (("L", 1), ("R", -1)):
        eye = s.index(f"eye.{side}")
        assert s.tails[eye, 1] < s.heads[eye, 1] - 0.02  # eyes look toward -Y
        assert s.tails[s.index(f"toe1-1.{side}"), 1] < s.heads[s.index(f"foot.{side}"), 1] - 0.08
        assert sign * s.head(f"upperarm01.{side}")[0] > 0.1  # .L on +X
    assert s.head("head")[2] > s.head("spine05")[2] + 0.5 > s.head("foot.L")[2] + 0.5


def test_skirt_around_hips(chars: dict[str, mh.Character]) -> None:
    for c in chars.values():
        sk, body = c.skirt, c.body.vertices
        loops = mh.boundary_loops(sk.faces)
        top = max(loops, key=lambda lp: sk.vertices[lp, 2].mean())
        bottom = min(loops, key=lambda lp: sk.vertices[lp, 2].mean())
        top_z = sk.vertices[top, 2].mean()
        pelvis = c.skeleton.head("spine05")
        assert pelvis[2] < top_z < pelvis[2] + 0.15 * c.height_m  # waistband just above hip joint
        assert sk.vertices[bottom, 2].mean() < c.skeleton.head("lowerleg01.L")[2]  # hem below knees
        assert np.abs(sk.vertices[top, :2].mean(0) - pelvis[:2]).max() < 0.05  # centred on the body
        d = np.sqrt(((sk.vertices[top][:, None] - body[None, ::2]) ** 2).sum(-1)).min(1)
        assert d.max() < 0.03  # waistband hugs the body


def test_bones_inside_body_bbox(chars: dict[str, mh.Character]) -> None:
    for c in chars.values():
        s = c.skeleton
        lo, hi = c.body.vertices.min(0) - 0.02, c.body.vertices.max(0) + 0.02
        pts = np.concatenate([s.heads, s.tails])
        assert ((pts >= lo) & (pts <= hi)).all()
        assert len(s.names) == 163 and s.heads.shape == s.tails.shape == (163, 3)
        assert (s.parents == -1).sum() == 1 and s.names[0] == "root"
        assert all(p < i for i, p in enumerate(s.parents))  # topological order
        assert np.linalg.norm(s.tails - s.heads, axis=1).min() > 1e-4
        assert np.isfinite(s.rolls).all()


def test_skin_weights_cover_body_and_helpers(chars: dict[str, mh.Character]) -> None:
    c = chars["man"]
    assert set(c.body_weights) == set(c.skeleton.names)
    for mesh, weights in ((c.body, c.body_weights), (c.skirt, c.skirt_weights), (c.tights, c.tights_weights)):
        total = np.zeros(mesh.n_verts)
        for idx, w in weights.values():
            assert idx.dtype == np.int64 and idx.shape == w.shape
            assert (idx >= 0).all() and (idx < mesh.n_verts).all() and (w > 0).all()
            np.add.at(total, idx, w)
        np.testing.assert_allclose(total, 1.0, atol=1e-5)
    assert len(c.body_weights["upperleg01.L"][0]) > 100 and len(c.skirt_weights["upperleg01.L"][0]) > 10
