import numpy as np
import pytest
import trimesh

from tactile_jax.objects import LoadOptions, MeshLoadError, load_folder, load_mesh


def _write_obj(path, vertices, faces):
    lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a+1} {b+1} {c+1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def good_dir(tmp_path):
    d = tmp_path / "meshes"
    d.mkdir()
    trimesh.creation.box((40.0, 20.0, 10.0)).export(d / "box_mm.stl")            # millimetres
    trimesh.creation.icosphere(radius=0.03).export(d / "ball.ply")
    trimesh.creation.cylinder(0.02, 0.1).export(d / "rod.off")
    trimesh.creation.cone(0.03, 0.08).export(d / "cone.glb")
    open_mesh = trimesh.creation.box((0.05, 0.05, 0.05))
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) > 1)                  # not watertight
    open_mesh.export(d / "open_box.obj")
    (d / "notes.txt").write_text("not a mesh")
    return d


def test_folder_loads_all_formats_with_options(good_dir):
    meshes, report = load_folder(good_dir, LoadOptions(max_extent=0.12))
    assert sorted(meshes) == ["ball", "box_mm", "cone", "open_box", "rod"]
    assert not report.skipped and len(report.loaded) == 5
    for name, m in meshes.items():
        assert m.extents.max() == pytest.approx(0.12), name
        np.testing.assert_allclose(m.bounds.mean(0), 0, atol=1e-9)
    assert not meshes["open_box"].is_watertight                                    # accepted


def test_scale_and_no_centering(good_dir):
    m = load_mesh(good_dir / "box_mm.stl", LoadOptions(scale=0.001, center=False))
    np.testing.assert_allclose(m.extents, [0.04, 0.02, 0.01])
    m2 = load_mesh(good_dir / "box_mm.stl", LoadOptions(scale=0.001))
    np.testing.assert_allclose(m2.bounds.mean(0), 0, atol=1e-12)
    with pytest.raises(ValueError, match="scale"):
        LoadOptions(scale=-1.0)
    with pytest.raises(ValueError, match="max_extent"):
        LoadOptions(max_extent=0.0)


@pytest.fixture
def bad_files(tmp_path):
    d = tmp_path / "bad"
    d.mkdir()
    files = {}
    files["unreadable"] = d / "garbage.ply"
    files["unreadable"].write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nzzz\x00\x01")
    files["empty"] = d / "empty.stl"
    files["empty"].write_bytes(b"")
    files["no faces"] = d / "points_only.obj"
    files["no faces"].write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    files["nan"] = _write_obj(d / "nan.obj", [(0, 0, 0), (1, 0, 0), ("nan", 1, 0)], [(0, 1, 2)])
    files["inf"] = _write_obj(d / "inf.obj", [(0, 0, 0), (1, 0, 0), ("inf", 1, 0)], [(0, 1, 2)])
    files["zero extent"] = _write_obj(d / "point.obj", [(1, 1, 1)] * 3, [(0, 1, 2)])
    files["degenerate"] = _write_obj(d / "line.obj", [(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)],
                                     [(0, 1, 2), (1, 2, 3)])
    return d, files


@pytest.mark.parametrize("case,pattern", [
    ("unreadable", "unreadable"), ("empty", "empty"), ("no faces", "empty"),
    ("nan", "NaN or inf"), ("inf", "NaN or inf"), ("zero extent", "zero extent"),
    ("degenerate", "degenerate")])
def test_each_bad_file_names_file_and_reason(bad_files, case, pattern):
    _, files = bad_files
    with pytest.raises(MeshLoadError, match=pattern) as e:
        load_mesh(files[case])
    assert e.value.path == str(files[case]) and files[case].name in str(e.value)


def test_missing_file_and_size_limits(tmp_path, good_dir):
    with pytest.raises(MeshLoadError, match="unreadable: no such file"):
        load_mesh(tmp_path / "nope.obj")
    with pytest.raises(MeshLoadError, match="over the size limit.*bytes"):
        load_mesh(good_dir / "ball.ply", LoadOptions(max_file_bytes=100))
    with pytest.raises(MeshLoadError, match="over the size limit.*faces"):
        load_mesh(good_dir / "ball.ply", LoadOptions(max_faces=10))


def test_skip_bad_reports_and_keeps_the_good(bad_files, good_dir):
    d, files = bad_files
    for f in good_dir.glob("*.ply"):
        (d / f.name).write_bytes(f.read_bytes())
    with pytest.raises(MeshLoadError):
        load_folder(d)                                       # without skip: the first bad file stops
    meshes, report = load_folder(d, skip_bad=True)
    assert list(meshes) == ["ball"]
    skipped = {p.split("/")[-1]: r for p, r in report.skipped}
    assert set(skipped) == {f.name for f in files.values()}
    assert "skipped" in str(report) and "nan.obj" in str(report)


def test_folder_errors(tmp_path):
    with pytest.raises(MeshLoadError, match="not a folder"):
        load_folder(tmp_path / "missing")
    (tmp_path / "readme.md").write_text("x")
    with pytest.raises(MeshLoadError, match="no mesh files"):
        load_folder(tmp_path)
    # two files of one stem: refused before anything loads (no silent "mug_2"), naming both
    import trimesh
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    box.export(tmp_path / "mug.obj")
    box.export(tmp_path / "mug.stl")
    with pytest.raises(MeshLoadError, match=r"mug\.obj and mug\.stl would both be the object 'mug'.*rename"):
        load_folder(tmp_path, skip_bad=True)


def test_double_sided_and_misoriented_faces_load_as_one_outward_surface(tmp_path, caplog):
    """A double-sided export (every triangle once per side) and faces wound against their
    neighbours load as the single outward surface, each change named in the log; the geometry
    (vertices, the set of triangles) is what the file holds."""
    box = trimesh.creation.box((0.05, 0.04, 0.03))
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    flipped = f.copy()
    flipped[::3] = flipped[::3, ::-1]                                      # 4 faces wound the other way
    inward = f[:, ::-1]                                                    # every normal pointing in
    cases = {"double": np.concatenate([f, f[:, ::-1]]), "flipped": flipped, "inward": inward}
    for name, faces in cases.items():
        caplog.clear()
        with caplog.at_level("WARNING", logger="tactile_jax.objects.meshio"):
            m = load_mesh(_write_obj(tmp_path / f"{name}.obj", v, faces), LoadOptions(center=False))
        assert len(m.faces) == 12 and m.is_watertight and m.is_winding_consistent, name
        assert m.volume == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-9), name          # outward: positive
        # the same triangles (as vertex sets) as the box's
        key = lambda vv, ff: sorted(tuple(sorted(map(tuple, np.round(vv[t], 9)))) for t in ff)
        assert key(np.asarray(m.vertices), np.asarray(m.faces)) == key(v, f), name
        assert caplog.records and all(str(tmp_path / f"{name}.obj") in r.getMessage() for r in caplog.records), name
    # a clean mesh loads without any such message
    caplog.clear()
    with caplog.at_level("WARNING", logger="tactile_jax.objects.meshio"):
        load_mesh(_write_obj(tmp_path / "clean.obj", v, f))
    assert not caplog.records
