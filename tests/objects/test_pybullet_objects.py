"""pybullet's public meshes (tactile_jax.objects.fetch_pybullet_objects), from a stand-in of its
data folder: no download in the suite. The scale comes from each object's URDF, the files form
a folder database loads, SOURCE.md says where each came from, and a second call writes nothing."""

import numpy as np
import pytest
import trimesh

import tactile_jax as tj
from tactile_jax.objects import pybullet_objects as pb

URDF = '<robot><link><visual><geometry><mesh filename="{i:03d}.obj" scale="0.015 0.015 0.015"/></geometry></visual></link></robot>'


@pytest.fixture
def data(tmp_path, monkeypatch):
    root = tmp_path / "site"
    for i in range(3):
        d = root / "pybullet_data" / "random_urdfs" / f"{i:03d}"
        d.mkdir(parents=True)
        trimesh.creation.icosphere(subdivisions=2, radius=2.0 + i).export(d / f"{i:03d}.obj")
        (d / f"{i:03d}.urdf").write_text(URDF.format(i=i))
    for member in pb.OPEN_MESHES.values():
        p = root / member
        p.parent.mkdir(parents=True, exist_ok=True)
        box = trimesh.creation.box((0.06, 0.08, 0.1))
        box.update_faces(np.arange(len(box.faces)) != 0)              # one face missing: open
        box.export(p)
    monkeypatch.setattr(pb, "_installed_data", lambda: root)
    return root


def test_random_objects_are_scaled_as_their_urdf_says_and_load_as_a_folder(data, tmp_path):
    dest = pb.fetch_pybullet_objects(tmp_path / "random", "random", count=2, start=1)
    assert sorted(p.name for p in dest.glob("*.stl")) == ["random_001.stl", "random_002.stl"]
    meshes, report = tj.objects.load_folder(dest)
    assert list(meshes) == ["random_001", "random_002"] and not report.skipped
    for i, name in ((1, "random_001"), (2, "random_002")):   # icospheres of radius 3, 4 units at 1.5 cm
        assert meshes[name].extents.max() == pytest.approx(2 * (2.0 + i) * 0.015, rel=0.02)
    note = (dest / "SOURCE.md").read_text()
    assert "random_urdfs/001/001.obj" in note and "scaled by 0.015" in note
    before = {p: p.stat().st_mtime_ns for p in dest.iterdir()}
    pb.fetch_pybullet_objects(dest, "random", count=2, start=1)      # already there: nothing rewritten
    assert {p: p.stat().st_mtime_ns for p in dest.iterdir()} == before


def test_open_meshes_are_copied_as_shipped(data, tmp_path):
    dest = pb.fetch_pybullet_objects(tmp_path / "open", "open")
    meshes, _ = tj.objects.load_folder(dest)
    assert set(meshes) == {n[:-4] for n in pb.OPEN_MESHES}
    assert all(not m.is_watertight for m in meshes.values())
    assert all(m.extents.max() == pytest.approx(0.1, rel=1e-6) for m in meshes.values())


def test_bad_requests_are_refused_before_any_fetch(tmp_path):
    with pytest.raises(ValueError, match="kind must be"):
        pb.fetch_pybullet_objects(tmp_path, "blobs")
    with pytest.raises(ValueError, match="random objects 0..999"):
        pb.fetch_pybullet_objects(tmp_path, "random", count=5, start=998)
