import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

import tactile_jax as tj
from tactile_jax.objects import database as dbmod


def test_paper45_summary_and_feature_index(db45):
    s = db45.summary()
    assert s["n_objects"] == 45 and s["names"] == list(tj.object_names("paper45"))
    assert s["n_feature_points"] == sum(s["coarse_points"].values())
    assert s["n_feature_points"] > 90_000                       # the paper: over 90,000
    assert s["field_resolution"] == 64 and s["build_seconds"] > 0
    for n in db45.names:
        assert s["fine_points"][n] > s["coarse_points"][n] > 100
    # the cumulative index rows are the per-object features
    k = np.random.default_rng(0).integers(0, s["n_feature_points"], 500)
    obj, pt = np.asarray(db45.feat_obj)[k], np.asarray(db45.feat_point)[k]
    np.testing.assert_array_equal(np.asarray(db45.feat_matrix)[k], np.asarray(db45.features)[obj, pt])
    assert np.asarray(db45.coarse_mask)[obj, pt].all()
    # normals are unit and outward-ish (on the scanned side), features finite
    n = np.asarray(db45.fine_normals)[np.asarray(db45.fine_mask)]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-4)
    assert np.isfinite(np.asarray(db45.feat_matrix)).all()
    # voxel filtering: no two coarse points share a coarse voxel
    c = db45.coarse_cloud(0)
    keys = np.floor(c / db45.params.coarse_res).astype(int)
    assert len(np.unique(keys, axis=0)) == len(c)


def test_normals_point_outward(db45):
    for name in ("sphere", "cuboid", "teapot"):
        i = db45.index(name)
        mesh = db45.mesh(i)
        p = db45.fine_cloud(i)
        n = np.asarray(db45.fine_normals[i])[np.asarray(db45.fine_mask[i])]
        outside = mesh.contains(p + 0.003 * n)
        assert outside.mean() < 0.03, name                    # stepping along n leaves the solid


def test_cache_hit_skips_the_build(cache_dir, db45, monkeypatch):
    monkeypatch.setattr(dbmod, "build_object", lambda *a, **k: pytest.fail("rebuilt"))
    again = tj.load_database("paper45", out=cache_dir, progress=False)
    assert again.names == db45.names
    np.testing.assert_array_equal(np.asarray(again.feat_matrix), np.asarray(db45.feat_matrix))
    np.testing.assert_array_equal(np.asarray(again.field.dist), np.asarray(db45.field.dist))
    cached = dict(again.info)["cache_file"]
    summary = json.loads(open(cached.replace(".npz", ".json")).read())
    assert summary["n_feature_points"] == db45.summary()["n_feature_points"]


def test_cache_lock_refuses_a_worker_whose_parent_holds_it(tmp_path):
    """A child process that finds the cache lock held by its parent (a parallel build's worker
    running an unguarded script again) raises with the fix instead of waiting forever; the
    holder's process id is in the lock file, and the lock is free again afterwards."""
    import os
    import subprocess
    import sys
    path = tmp_path / "db-x.npz"
    child = ("import sys\nfrom tactile_jax.objects.database import cache_lock\n"
             "try:\n    cache_lock(sys.argv[1]).__enter__()\nexcept RuntimeError as e:\n"
             "    print(e); sys.exit(3)\n")
    with dbmod.cache_lock(path):
        assert path.with_suffix(".lock").read_text() == str(os.getpid())
        r = subprocess.run([sys.executable, "-c", child, str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 3, r.stderr
    assert "db-x.npz" in r.stdout and '__name__ == "__main__"' in r.stdout and "jobs=1" in r.stdout
    with dbmod.cache_lock(path):                 # released: taken again at once
        pass


def test_cache_key_depends_on_meshes_and_parameters():
    meshes = tj.make_subset("paper5")
    k = dbmod.database_key(meshes, tj.DatabaseParams())
    assert k == dbmod.database_key(tj.make_subset("paper5"), tj.DatabaseParams())
    assert k != dbmod.database_key(meshes, tj.DatabaseParams(coarse_res=0.006))
    moved = dict(meshes)
    moved["nut"] = meshes["nut"].copy()
    moved["nut"].apply_translation([0.001, 0, 0])
    assert k != dbmod.database_key(moved, tj.DatabaseParams())


def test_user_folder_database(tmp_path, db45):
    d = tmp_path / "my meshes"
    d.mkdir()
    trimesh.creation.box((60.0, 30.0, 20.0)).export(d / "block.stl")                  # millimetres
    tri = trimesh.creation.annulus(10.0, 30.0, 20.0)                                # mm too
    tri.update_faces(np.arange(len(tri.faces)) % 9 != 0)                             # open mesh
    tri.export(d / "ring.obj")
    (d / "broken.off").write_text("OFF\n3 1 0\n0 0 0\n0 0 0\n0 0 0\n3 0 1 2\n")
    with pytest.raises(tj.MeshLoadError, match="block.stl: too large.*looks like millimetres: scale=0.001"):
        tj.load_database(folder=d, out=tmp_path / "c", progress=False)              # no scale given
    with pytest.raises(tj.MeshLoadError, match="broken.off"):
        tj.load_database(folder=d, out=tmp_path / "c", progress=False, load_options=tj.LoadOptions(scale=0.001))
    db = tj.load_database(folder=d, out=tmp_path / "c", progress=False, skip_bad=True,
                          load_options=tj.LoadOptions(scale=0.001))
    assert db.names == ("block", "ring")
    np.testing.assert_allclose(np.asarray(db.extents[0]), [0.06, 0.03, 0.02], atol=1e-6)
    assert db.summary()["coarse_points"]["ring"] > 50
    assert "my meshes" in dict(db.info)["cache_file"]

    # one mixed database (issue 25): the catalog subset's objects, then the folder's, each object
    # the same as in a database of its own source (every object's scan is seeded by its name)
    mixed = tj.load_database("paper5", folder=d, out=tmp_path / "c", progress=False, skip_bad=True,
                             load_options=tj.LoadOptions(scale=0.001))
    assert mixed.names == tj.object_names("paper5") + ("block", "ring")
    assert "paper5+my meshes" in dict(mixed.info)["cache_file"]
    assert dict(mixed.info)["skipped"] == dict(db.info)["skipped"]
    for name in mixed.names:
        ref = db if name in db.names else db45
        for cloud in ("fine_cloud", "coarse_cloud"):
            np.testing.assert_array_equal(getattr(mixed, cloud)(mixed.index(name)),
                                          getattr(ref, cloud)(ref.index(name)), err_msg=f"{name} {cloud}")
    # a folder mesh named like a catalog object is refused before anything is built
    clash = tmp_path / "clash"
    clash.mkdir()
    trimesh.creation.box((0.03, 0.03, 0.03)).export(clash / "nut.stl")
    with pytest.raises(ValueError, match=r"'nut'.*also an object of the catalog subset 'paper5'.*rename the file"):
        tj.load_database("paper5", folder=clash, out=tmp_path / "c2", progress=False)
    assert not (tmp_path / "c2").exists() or not any((tmp_path / "c2").iterdir())


def test_database_is_a_pytree_usable_under_jit(db45):
    @jax.jit
    def n_valid(db, obj):
        return jnp.sum(db.coarse_mask[obj])

    assert int(n_valid(db45, 3)) == db45.summary()["coarse_points"][db45.names[3]]
    leaves = jax.tree_util.tree_leaves(db45)
    assert all(isinstance(x, jax.Array) for x in leaves)


def test_objects_marked_unknown_keep_their_arrays_and_the_program(db45):
    """db.without (the open-set protocol): the marked objects are unknown, the rest keep their
    mark, every array is the same object, and a jitted function of the database is not traced
    again (the mark is data). A name not in the database raises, naming it."""
    wo = db45.without("mug", "pitcher")
    k = np.asarray(wo.known)
    assert k.dtype == bool and k.shape == (db45.n_objects,) and np.asarray(db45.known).all()
    assert not k[db45.index("mug")] and not k[db45.index("pitcher")] and k.sum() == db45.n_objects - 2
    assert set(wo.known_names()) == set(db45.names) - {"mug", "pitcher"}
    assert not np.asarray(wo.without("cup").known)[[db45.index("mug"), db45.index("cup")]].any()
    assert wo.fine_points is db45.fine_points and wo.field is db45.field
    traces = []

    @jax.jit
    def n_known(db):
        traces.append(1)
        return jnp.sum(db.known)

    assert int(n_known(db45)) == db45.n_objects and int(n_known(wo)) == db45.n_objects - 2
    assert len(traces) == 1
    with pytest.raises(KeyError, match="'mugg' is not in this database"):
        db45.without("mugg")


def test_shape_distances_match_a_kdtree_and_rank_the_neighbours(db45):
    """:func:`shape_distances` against scipy: the mean nearest-neighbour distance from each of
    six objects' strided coarse points to every object's fine cloud plus the reverse, within
    1 mm where the points lie in the other's near grid (the field is trilinear there; a lower
    bound beyond it); ``with_neighbours`` orders by it, without the object itself."""
    from scipy.spatial import cKDTree
    from tactile_jax.objects.database import shape_distances
    n = 64
    d = shape_distances(db45, n)
    assert d.shape == (45, 45) and np.allclose(d, d.T)
    names = ["can_soda", "cylinder_r3_h12", "nut", "washer", "cube_6cm", "hex_prism"]
    ids = [db45.index(x) for x in names]

    def sample(o):
        c = db45.coarse_cloud(o)
        return c[np.floor(np.arange(n) / n * len(c)).astype(int)]
    trees = {o: cKDTree(db45.fine_cloud(o)) for o in ids}
    for a in ids:
        for b in ids:
            if a >= b:
                continue
            ref = trees[b].query(sample(a))[0].mean() + trees[a].query(sample(b))[0].mean()
            assert abs(d[a, b] - ref) < 1e-3, (db45.names[a], db45.names[b], d[a, b], ref)
    db3 = db45.with_neighbours(3, n)
    nb = np.asarray(db3.neighbours)
    for a in ids:
        off = np.where(np.arange(45) == a, np.inf, d[a])
        np.testing.assert_array_equal(nb[a], np.argsort(off, kind="stable")[:3])
    assert db3.with_neighbours(3) is db3 and db3.without("nut").neighbours is db3.neighbours
    with pytest.raises(ValueError, match="k is a count"):
        db45.with_neighbours(0)
