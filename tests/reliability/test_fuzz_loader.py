"""Fuzzing the mesh loader (issue 22): random valid-but-odd meshes (open, planar, tiny, large
within the limits, several bodies, duplicated and degenerate faces) written in every supported
format, and random bytes. Every outcome is a database that passes the build's checks, or a
:class:`~tactile_jax.MeshLoadError` naming the file; no other exception escapes.

Derandomised (the same examples on every run, so the suite's time does not wander) and kept to a
few dozen examples: the building is real, at a coarse field resolution."""

import numpy as np
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tactile_jax as tj

FORMATS = ["obj", "stl", "ply", "off", "glb"]
# coarse voxels and fields, few scans: the build's every stage runs, in about a second per object
PARAMS = tj.DatabaseParams(fine_res=0.01, coarse_res=0.02, normal_radius=0.03, feature_radius=0.04,
                           field_resolution=16,
                           scanner=tj.ScannerConfig(min_scans=4, max_scans=8, n_directions=200))


def _box(size):
    return trimesh.creation.box(size)


def _odd_mesh(kind: str, size: float, seed: int) -> trimesh.Trimesh:
    rng = np.random.default_rng(seed)
    if kind == "box":
        return _box(size * rng.uniform(0.3, 1.0, 3))
    if kind == "open":                               # a box with faces taken away
        m = _box((size, 0.7 * size, 0.5 * size))
        keep = np.ones(len(m.faces), bool)
        keep[rng.choice(len(m.faces), rng.integers(1, 6), replace=False)] = False
        return trimesh.Trimesh(m.vertices, m.faces[keep], process=False)
    if kind == "planar":                             # a flat grid: no volume at all
        n = int(rng.integers(2, 6))
        g = np.linspace(0, size, n)
        v = np.stack(np.meshgrid(g, g, [0.0], indexing="ij"), -1).reshape(-1, 3)
        f = [[i * n + j, i * n + j + 1, (i + 1) * n + j] for i in range(n - 1) for j in range(n - 1)]
        return trimesh.Trimesh(v, np.asarray(f), process=False)
    if kind == "bodies":                             # two bodies apart
        a, b = _box(0.4 * size * np.ones(3)), trimesh.creation.icosphere(radius=0.2 * size)
        b.apply_translation([0.6 * size, 0.0, 0.0])
        return trimesh.util.concatenate([a, b])
    if kind == "degenerate":                         # a sphere plus zero-area and repeated faces
        m = trimesh.creation.icosphere(subdivisions=1, radius=size / 2)
        f = np.concatenate([m.faces, m.faces[:5], [[0, 0, 1], [2, 2, 2]]])
        return trimesh.Trimesh(m.vertices, f, process=False)
    raise AssertionError(kind)


@settings(max_examples=24, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(kind=st.sampled_from(["box", "open", "planar", "bodies", "degenerate"]),
       # from under min_size (1 cm) to max_size (1 m): tiny and large
       size=st.floats(0.004, 0.9), fmt=st.sampled_from(FORMATS), seed=st.integers(0, 2**16))
def test_every_outcome_is_a_database_or_a_mesh_load_error(tmp_path_factory, kind, size, fmt, seed):
    path = tmp_path_factory.mktemp("fuzz") / f"obj.{fmt}"
    _odd_mesh(kind, size, seed).export(path)
    _check(path)


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(min_size=1, max_size=4096), fmt=st.sampled_from(FORMATS),
       head=st.sampled_from([b"", b"solid x\n", b"ply\nformat ascii 1.0\n", b"OFF\n3 1 0\n", b"v 0 0 0\n",
                             b"glTF\x02\x00\x00\x00"]))
def test_random_bytes_are_a_mesh_load_error_or_a_database(tmp_path_factory, data, fmt, head):
    """Random bytes, bare or behind a format's magic header (so the parser gets past its first
    line): a MeshLoadError naming the file, or (should the bytes happen to hold a usable mesh)
    a database that passes the checks."""
    path = tmp_path_factory.mktemp("bytes") / f"obj.{fmt}"
    path.write_bytes(head + data)
    _check(path)


def _check(path):
    try:
        mesh = tj.load_mesh(path)
    except tj.MeshLoadError as e:
        assert str(path) in str(e) and e.reason
        return
    try:
        db = tj.build_database({"obj": mesh}, PARAMS, use_cache=False, progress=False)
    except tj.MeshLoadError as e:
        assert str(path) in str(e)
        return
    s = db.summary()
    assert db.n_objects == 1 and s["n_feature_points"] > 0
    for a in (db.fine_points, db.features, db.field.dist):
        assert np.isfinite(np.asarray(a)).all()
