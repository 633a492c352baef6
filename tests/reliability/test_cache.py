"""The database cache (issue 22, case 7): an unusable cache folder is refused before the build
starts, a damaged cache file is set aside by name and rebuilt, ``--rebuild`` replaces the entry,
and the temporary file of a write killed mid-way is removed by the next write.

A one-box database at a coarse field resolution keeps the real builds here to seconds."""

import logging
import subprocess
import sys

import jax
import numpy as np
import pytest
import trimesh

import tactile_jax as tj
from tactile_jax import db as db_cli
from tactile_jax.files import write_json_atomic
from tactile_jax.objects import database

PARAMS = tj.DatabaseParams(field_resolution=16)
MESHES = {"box": trimesh.creation.box((0.06, 0.04, 0.03))}


@pytest.fixture
def no_build(monkeypatch):
    """A build that starts is a failure of the test: the error must come before it."""
    def fail(*a, **k):
        raise AssertionError("the build started")
    monkeypatch.setattr(database, "build_object", fail)


def test_a_cache_path_that_is_a_file_is_refused_before_the_build(tmp_path, no_build):
    f = tmp_path / "cache"
    f.write_text("not a folder")
    with pytest.raises(NotADirectoryError, match=r"database cache folder .*cache is a file, not a folder"):
        tj.build_database(MESHES, PARAMS, out=f)
    assert f.read_text() == "not a folder"                                   # nothing lost


def _refuse_the_write_test(monkeypatch, tmp_path):
    """The file system refuses the cache folder's write test (the suite runs as root, whom chmod
    does not stop, so the refusal is simulated)."""
    real = type(tmp_path).write_bytes

    def refuse(self, data):
        if self.name.startswith(".write-test"):
            raise PermissionError(13, "Permission denied", str(self))
        return real(self, data)
    monkeypatch.setattr(type(tmp_path), "write_bytes", refuse)


def test_an_unwritable_cache_folder_is_refused_before_the_build(tmp_path, no_build, monkeypatch):
    _refuse_the_write_test(monkeypatch, tmp_path)
    with pytest.raises(PermissionError, match=r"cannot be written \(Permission denied\): make it writable"):
        tj.build_database(MESHES, PARAMS, out=tmp_path / "ro")


def test_a_read_only_cache_that_holds_the_entry_still_loads(tmp_path, monkeypatch):
    """The write check guards a build, not a load: a shared read-only cache with the entry works."""
    db = tj.build_database(MESHES, PARAMS, out=tmp_path, progress=False)
    _refuse_the_write_test(monkeypatch, tmp_path)
    monkeypatch.setattr(database, "build_object", lambda *a, **k: (_ for _ in ()).throw(AssertionError("built")))
    again = tj.build_database(MESHES, PARAMS, out=tmp_path, progress=False)
    np.testing.assert_array_equal(np.asarray(again.features), np.asarray(db.features))


def test_the_cli_names_an_unusable_cache_folder(tmp_path, capsys):
    f = tmp_path / "cache"
    f.write_text("")
    mesh = tmp_path / "meshes"
    mesh.mkdir()
    MESHES["box"].export(mesh / "box.stl")
    assert db_cli.main(["build", "--folder", str(mesh), "--out", str(f), "-q"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_a_damaged_cache_file_is_set_aside_and_rebuilt(tmp_path, caplog):
    db = tj.build_database(MESHES, PARAMS, out=tmp_path, progress=False)
    npz = tmp_path / dict(db.info)["cache_file"].split("/")[-1]
    good = npz.read_bytes()
    npz.write_bytes(good[:1000])                                        # a truncated entry
    with caplog.at_level(logging.WARNING):
        again = tj.build_database(MESHES, PARAMS, out=tmp_path, progress=False)
    assert "not a readable tactile_jax database cache" in caplog.text and ".damaged" in caplog.text
    assert (tmp_path / (npz.name + ".damaged")).read_bytes() == good[:1000]   # set aside, not deleted
    np.testing.assert_array_equal(np.asarray(again.features), np.asarray(db.features))
    tj.objects.load_cached(npz)                                                  # the new entry reads


def test_rebuild_replaces_the_cache_entry(tmp_path, capsys):
    mesh = tmp_path / "meshes"
    mesh.mkdir()
    MESHES["box"].export(mesh / "box.stl")
    args = ["build", "--folder", str(mesh), "--out", str(tmp_path / "c"), "-q"]
    assert db_cli.main(args) == 0
    entry = next((tmp_path / "c").glob("db-*.npz"))
    entry.write_bytes(b"damaged")
    assert db_cli.main(args + ["--rebuild"]) == 0
    out = capsys.readouterr().out
    assert out.strip().endswith(str(entry)) and "None" not in out      # was: "database ready in 8.8 s: None"
    tj.objects.load_cached(entry)


def test_a_killed_write_leaves_no_temporary_file_behind(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    orphan = tmp_path / f".x.json.{dead}.tmp"                         # what a SIGKILL mid-write leaves
    live = tmp_path / f".x.json.{1}.tmp"                              # pid 1 is alive: its write may go on
    orphan.write_text("half")
    live.write_text("in progress")
    write_json_atomic(tmp_path / "x.json", {"a": 1})
    assert not orphan.exists() and live.exists()
    assert (tmp_path / "x.json").read_text().strip().startswith("{")


TWO = {"box": MESHES["box"], "slab": trimesh.creation.box((0.08, 0.05, 0.01))}


def _cut_at(monkeypatch, module, name: str, n_ok: int, calls: list):
    """``module.name`` fails after ``n_ok`` calls (a build cut short); every call is counted."""
    real = getattr(module, name)

    def f(*a, **k):
        calls.append(1)
        if len(calls) > n_ok:
            raise RuntimeError("the call's time limit")
        return real(*a, **k)
    monkeypatch.setattr(module, name, f)


def test_a_database_build_cut_short_goes_on_from_the_objects_it_had_finished(tmp_path, monkeypatch):
    """Each object is kept beside the cache entry as it ends (``<entry>.parts``): the build after
    a cut one builds only the objects left, gives the same arrays as a build in one go, and
    removes the kept objects once the entry is written."""
    calls: list = []
    with monkeypatch.context() as m:
        _cut_at(m, database, "build_object", 1, calls)
        with pytest.raises(RuntimeError, match="object 'slab' failed: the call's time limit"):
            tj.build_database(TWO, PARAMS, out=tmp_path, progress=False)
    parts = list(tmp_path.glob("db-*.parts"))
    assert len(parts) == 1 and [p.name for p in parts[0].iterdir()] == ["00000.npz"]
    calls.clear()
    with monkeypatch.context() as m:
        _cut_at(m, database, "build_object", 9, calls)
        db = tj.build_database(TWO, PARAMS, out=tmp_path, progress=False)
    assert len(calls) == 1 and not parts[0].exists()             # the slab alone; the parts removed
    fresh = tj.build_database(TWO, PARAMS, use_cache=False, progress=False)
    same = jax.tree.map(lambda a, b: bool(np.array_equal(np.asarray(a), np.asarray(b))),
                        (db.features, db.field, db.fine_points, db.feat_matrix),
                        (fresh.features, fresh.field, fresh.fine_points, fresh.feat_matrix))
    assert jax.tree.all(same)


def test_a_true_geometry_build_cut_short_goes_on_from_the_meshes_it_had_finished(tmp_path, monkeypatch):
    from tactile_jax.sensing import build_true_geometry, true_geometry_from_database, world
    monkeypatch.setenv("TACTILE_JAX_CACHE", str(tmp_path))
    db = tj.build_database(TWO, PARAMS, out=tmp_path, progress=False)
    args = dict(resolution=16, n_surface=256)
    calls: list = []
    with monkeypatch.context() as m:
        _cut_at(m, world, "signed_distance_grid", 1, calls)
        with pytest.raises(RuntimeError, match="true geometry: object 'slab' failed"):
            true_geometry_from_database(db, **args)
    parts = list((tmp_path / "world").glob("world-*.parts"))
    assert len(parts) == 1 and [p.name for p in parts[0].iterdir()] == ["00000.npz"]
    calls.clear()
    with monkeypatch.context() as m:
        _cut_at(m, world, "signed_distance_grid", 9, calls)
        g = true_geometry_from_database(db, **args)
    assert len(calls) == 1 and not parts[0].exists()
    fresh = build_true_geometry([db.mesh(i) for i in range(db.n_objects)], **args)
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(np.array_equal(np.asarray(a), np.asarray(b))), g, fresh))
