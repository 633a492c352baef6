"""What the GPU's TensorFloat32 matmuls do to the pipeline: the same kernels under JAX's GPU
default (``tensorfloat32``: 10-bit mantissas in every float32 dot) and under full float32
(``highest``, tactile-jax's default since this check, :mod:`tactile_jax`).

    python experiments/precision_check.py [--objects cube_8cm,pitcher] [--steps 300] [--out FILE]

Three measurements per precision, each against a float64 NumPy/SciPy reference where it has one:

1. **Poses**: ``transform`` of object-frame points by random world poses 0.3-0.6 m out (the
   simulated world's scale): the largest error against float64 (mm).
2. **Feature pruning**: the W = 3,000 nearest rows of edges20's feature index to 60 of its own
   rows (stage 3 of Batch RANSAC, ``prune``, which ranks |F|² − 2 F·f): the share of the
   float64 top-W it keeps.
3. **The part-database scan** (edges20, the ground profile, ``--steps`` edge-following steps per
   object, the scan of ``load_part_database``): cone jumps, cumulative edge points, the share of
   the mesh's sharp edges (dihedral > 30°) within 2.5 mm of an edge point, and parts.

On a CPU both precisions are full float32 and the rows agree; the check is for a GPU.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

import tactile_jax as tj
from benchlib import emit_table
from tactile_jax.estimation.batch_ransac import prune
from tactile_jax.exploration import PartScanParams, scan_by_edges
from tactile_jax.geometry import transform
from tactile_jax.objects import parts_from_scan
from tactile_jax.sensing import split_at_corners


def sharp_edge_points(mesh, angle=np.radians(30.0), step=0.001) -> np.ndarray:
    """Points every millimetre along the mesh's edges of dihedral angle above ``angle``."""
    e = mesh.face_adjacency_edges[mesh.face_adjacency_angles > angle]
    out = [a + np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / step)))[:, None] * (b - a)
           for a, b in mesh.vertices[e]]
    return np.concatenate(out) if out else np.zeros((0, 3))


def pose_error(seed: int = 0) -> float:
    """Largest error (mm) of jitted ``transform`` against float64, 64 poses × 2,000 points."""
    rng = np.random.default_rng(seed)
    R = np.linalg.qr(rng.normal(size=(64, 3, 3)))[0]
    t = rng.normal(size=(64, 3))
    t *= rng.uniform(0.3, 0.6, (64, 1)) / np.linalg.norm(t, axis=1, keepdims=True)
    T = np.tile(np.eye(4), (64, 1, 1))
    T[:, :3, :3], T[:, :3, 3] = R, t
    p = rng.uniform(-0.1, 0.1, (2000, 3))
    got = np.asarray(jax.jit(jax.vmap(transform, (0, None)))(jnp.asarray(T, jnp.float32), jnp.asarray(p, jnp.float32)))
    want = np.einsum("nij,pj->npi", R, p) + t[:, None]
    return float(np.max(np.abs(got - want)) * 1e3)


def pruning_recall(db, w: int = 3000, n: int = 60, seed: int = 0) -> float:
    """Mean share of the float64 top-``w`` rows that jitted ``prune`` keeps, for ``n`` query rows."""
    rng = np.random.default_rng(seed)
    F = np.asarray(db.feat_matrix, np.float64)
    q = F[rng.choice(len(F), n, replace=False)]
    got = np.asarray(jax.jit(jax.vmap(lambda f: prune(db.feat_matrix, f, w)))(jnp.asarray(q, jnp.float32)))
    d2 = ((F[None] - q[:, None]) ** 2).sum(-1)
    want = np.argpartition(d2, w - 1, axis=1)[:, :w]
    return float(np.mean([len(np.intersect1d(a, b)) / w for a, b in zip(got, want)]))


def scan_rows(db, geom, names, steps: int) -> list[list[str]]:
    """One row per object of the edge-following scan (as ``build_part_database`` keys it)."""
    params = PartScanParams(n_steps=steps)
    ids = jnp.asarray([db.names.index(n) for n in names], jnp.int32)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(0), i))(ids)
    run = jax.jit(jax.vmap(lambda k, o: scan_by_edges(k, geom, o, tj.GROUND, params)))
    st, _ = run(keys, ids)
    segs = jax.jit(jax.vmap(lambda p, l: split_at_corners(p, l, params.split)))(st.edges.points, st.edges.label)
    rows = []
    for b, name in enumerate(names):
        o = int(ids[b])
        pts, lab = np.asarray(st.edges.points[b]), np.asarray(st.edges.label[b])
        sharp = sharp_edge_points(db.mesh(o))
        cover = (float(np.mean(cKDTree(pts[lab >= 0]).query(sharp)[0] < 0.0025))
                 if len(sharp) and (lab >= 0).any() else float("nan"))
        parts = parts_from_scan(pts, np.asarray(segs[b]), db.fine_cloud(o), db.coarse_cloud(o), o, params)
        rows.append([name, str(int(st.n_jumps[b])), str(int((lab >= 0).sum())), f"{cover:.2f}", str(len(parts))])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", default="cube_8cm,cube_6cm,pitcher,martini_glass")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--precisions", default="tensorfloat32,highest")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    names = a.objects.split(",")
    db = tj.load_database("edges20", progress=False)
    geom = tj.true_geometry_from_database(db)
    basic, scans = [], []
    for prec in a.precisions.split(","):
        # the precision is read when a function is traced: each block traces its programs anew
        with jax.default_matmul_precision(prec):
            basic.append([prec, f"{pose_error():.3f}", f"{pruning_recall(db):.3f}"])
            scans += [[prec] + r for r in scan_rows(db, geom, names, a.steps)]
    emit_table("Matmul precision: poses and feature pruning against float64", 
               ["precision", "pose error, max (mm)", "top-3000 pruning recall"], basic, a.out)
    emit_table(f"Matmul precision: the part-database scan (edges20, ground, {a.steps} steps per object)",
               ["precision", "object", "cone jumps", "edge points", "sharp edges covered (2.5 mm)", "parts"],
               scans, a.out, align="llrrrr")


if __name__ == "__main__":
    main()
