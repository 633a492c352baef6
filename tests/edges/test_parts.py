"""The part database (§5.2): scanned by edge following with cone jumps, parts around edges."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import jax
import jax.numpy as jnp

import tactile_jax as tj
from tactile_jax.edges.parts import PartScanParams, assemble_part_database, parts_from_scan, scan_object

NAMES = ("cube_6cm", "l_bracket")
PARAMS = PartScanParams(n_steps=40)


def _sharp_edge_points(mesh, angle=np.radians(30), step=0.001):
    """Points every millimetre along the mesh's sharp edges (dihedral angle above 30°)."""
    e = mesh.face_adjacency_edges[mesh.face_adjacency_angles > angle]
    out = []
    for a, b in mesh.vertices[e]:
        n = max(2, int(np.linalg.norm(b - a) / step))
        out.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    return np.concatenate(out)


@pytest.fixture(scope="module")
def scanned(db45, true45):
    ids = jnp.asarray([db45.index(n) for n in NAMES], jnp.int32)
    run = jax.jit(jax.vmap(lambda k, o: scan_object(k, true45, o, tj.GROUND, PARAMS)))
    st, info = run(jax.vmap(lambda i: jax.random.fold_in(jax.random.key(0), i))(ids), ids)
    return ids, st, info


def test_scan_edge_points_lie_on_sharp_edges(db45, scanned):
    ids, st, info = scanned
    for b, name in enumerate(NAMES):
        lab = np.asarray(st.edges.label[b])
        pts = np.asarray(st.edges.points[b])[lab >= 0]
        assert len(pts) > 100, (name, len(pts))
        d, _ = cKDTree(_sharp_edge_points(db45.mesh(int(ids[b])))).query(pts)
        # half a sensel pitch plus the arm's noise for most points; a tail comes from presses
        # that land tilted across an edge after a cone jump (cube: 95 % within 3.1 mm, max 4.1 mm)
        assert np.median(d) < 0.0015 and np.quantile(d, 0.9) < 0.0025 and d.max() < 0.005, (
            name, np.quantile(d, [0.5, 0.9, 1.0]))
        assert bool(info.contact[b].mean() > 0.9)
        assert int(st.n_jumps[b]) >= 1                   # the cone jumps happened
        assert np.isfinite(pts).all()


def test_parts_and_part_database(db45, scanned):
    ids, st, _ = scanned
    parts = []
    for b in range(len(NAMES)):
        o = int(ids[b])
        found = parts_from_scan(np.asarray(st.edges.points[b]), np.asarray(st.edges.label[b]),
                                db45.fine_cloud(o), db45.coarse_cloud(o), o, PARAMS)
        assert len(found) >= 1
        for q in found:
            # the part's surface points are the object's fine points near its edge (cKDTree oracle)
            d, _ = cKDTree(q.edge_points).query(db45.fine_cloud(o))
            np.testing.assert_array_equal(q.fine_idx, np.nonzero(d <= PARAMS.surface_radius)[0])
        parts += found
    pdb = assemble_part_database(db45, parts)
    assert pdb.n_parts == len(parts)
    assert sum(pdb.parts_per_object().values()) == len(parts)
    for k, q in enumerate(parts):
        # the stored cloud is the object's subset in the part frame: T_obj_part maps it back
        T = np.asarray(pdb.T_obj_part[k], float)
        fine_part = np.asarray(pdb.parts.fine_cloud(k))
        back = fine_part @ T[:3, :3].T + T[:3, 3]
        np.testing.assert_allclose(back, db45.fine_cloud(q.obj)[q.fine_idx], atol=1e-5)
        # the part frame sits at the part's centroid
        np.testing.assert_allclose(fine_part.mean(0), 0.0, atol=1e-5)
    assert int(pdb.parts.feat_matrix.shape[0]) == sum(len(q.coarse_idx) for q in parts)
