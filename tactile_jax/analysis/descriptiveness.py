"""Appendix A (Fig. A1): how well Spin Images, PFH and FPFH tell 19 basic shapes apart.

The ``features9`` objects (cubes of 5 and 10 cm; cylinders of radius 3, 5 and 10 cm and height
5 cm; spheres of radius 3, 5, 10 and 15 cm) hold 19 basic shapes: the face, edge and vertex of
each cube, the rim edge, curved side and flat cap of each cylinder, and each sphere's surface.
Each shape is represented by the database's fine (laser-scanned) cloud around one point of it,
with the paper's Appendix settings: normals from a 1 cm radius, features from 1.5 cm. For each
descriptor the 19 × 19 Euclidean distances between the shapes' descriptors are the heat map:
small (yellow) means the descriptor cannot tell the two shapes apart.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry.descriptors import pfh, spin_image
from ..geometry.fpfh import fpfh
from ..geometry.neighbors import radius_neighbors
from ..geometry.normals import estimate_normals, orient_normals

DESCRIPTORS = ("Spin Image", "PFH", "FPFH")


def a1_shapes() -> tuple[tuple[str, str, tuple[float, float, float]], ...]:
    """The 19 shapes: (label, features9 object, a point of the shape in the object frame, m).

    Objects are centred on their bounding box; cylinders stand on z.
    """
    out = []
    for s in (5, 10):
        h = s / 200
        out += [(f"cube {s} face", f"a1_cube_{s}cm", (0.0, 0.0, h)),
                (f"cube {s} edge", f"a1_cube_{s}cm", (0.0, h, h)),
                (f"cube {s} vertex", f"a1_cube_{s}cm", (h, h, h))]
    for r in (3, 5, 10):
        rr, hz = r / 100, 0.025
        out += [(f"cyl r{r} edge", f"a1_cylinder_r{r}", (rr, 0.0, hz)),
                (f"cyl r{r} curved", f"a1_cylinder_r{r}", (rr, 0.0, 0.0)),
                (f"cyl r{r} planar", f"a1_cylinder_r{r}", (0.0, 0.0, hz))]
    for r in (3, 5, 10, 15):
        out.append((f"sphere r{r}", f"a1_sphere_r{r}", (0.0, 0.0, r / 100)))
    return tuple(out)


class Descriptiveness(NamedTuple):
    """labels: the 19 shape names; descriptors: {name: (19, D)}; distances: {name: (19, 19)}."""

    labels: tuple[str, ...]
    descriptors: dict
    distances: dict


def _crop(points, mask, centre, capacity):
    """The ``capacity`` valid cloud points nearest ``centre`` (nearest first) and their mask."""
    d2 = jnp.where(mask, jnp.sum((points - centre) ** 2, -1), jnp.inf)
    neg, idx = jax.lax.top_k(-d2, capacity)
    return points[idx], jnp.isfinite(neg)


def shape_descriptors(points, mask, centre, normal_radius: float = 0.01, feature_radius: float = 0.015,
                      capacity: int = 2048, k_normal: int = 96, k_feature: int = 160):
    """(Spin Image (153,), PFH (125,), FPFH (33,)) at the cloud point nearest ``centre``.

    points, mask: (N, 3), (N,) one object's cloud (object frame; normals are turned away from
    the object's origin, which is inside these convex shapes).
    """
    p, m = _crop(points, mask, centre, capacity)
    n_idx, n_ok = radius_neighbors(p, m, normal_radius, k_normal)
    normals, _ = estimate_normals(p, n_idx, n_ok)
    normals = orient_normals(normals, p)
    f_idx, f_ok = radius_neighbors(p, m, feature_radius, k_feature)
    # the neighbourhood of the query (row 0 of the crop) with itself first, for PFH
    d2 = jnp.where(m, jnp.sum((p - p[0]) ** 2, -1), jnp.inf)
    neg, q_idx = jax.lax.top_k(-d2, k_feature)
    q_ok = jnp.isfinite(neg) & (-neg <= feature_radius ** 2)
    fp = fpfh(p, normals, f_idx, f_ok)[0]
    ph = pfh(p, normals, q_idx[None], q_ok[None])[0]
    si = spin_image(p, normals, jnp.zeros(1, jnp.int32), q_idx[None], q_ok[None], feature_radius)[0]
    return si, ph, fp


def descriptiveness(db, normal_radius: float = 0.01, feature_radius: float = 0.015) -> Descriptiveness:
    """The Fig. A1 study on a ``features9`` database (:func:`tactile_jax.load_database`)."""
    shapes = a1_shapes()
    for _, obj, _ in shapes:
        if obj not in db.names:
            raise ValueError(f"descriptiveness: the database lacks {obj!r}; load the 'features9' subset")
    f = jax.jit(lambda P, M, c: shape_descriptors(P, M, c, normal_radius, feature_radius))
    rows = {d: [] for d in DESCRIPTORS}
    for _, obj, c in shapes:
        i = db.index(obj)
        out = f(db.fine_points[i], db.fine_mask[i], jnp.asarray(c, jnp.float32))
        for d, v in zip(DESCRIPTORS, out):
            rows[d].append(np.asarray(v, np.float64))
    desc = {d: np.stack(v) for d, v in rows.items()}
    dist = {d: np.linalg.norm(v[:, None] - v[None], axis=-1) for d, v in desc.items()}
    return Descriptiveness(tuple(s[0] for s in shapes), desc, dist)


#: Groups of shapes the paper's Appendix A compares the descriptors on.
CLAIMS = (
    ("curved cylinder sides of radius 3, 5, 10 cm", ("cyl r3 curved", "cyl r5 curved", "cyl r10 curved"),
     "FPFH separates them much better than Spin Images"),
    ("cylinder rims of radius 3, 5, 10 cm", ("cyl r3 edge", "cyl r5 edge", "cyl r10 edge"),
     "FPFH separates them better than Spin Images"),
    ("spheres of radius 3, 5, 10, 15 cm", ("sphere r3", "sphere r5", "sphere r10", "sphere r15"),
     "FPFH separates them better than Spin Images"),
    ("a 15 cm sphere and a cube face", ("sphere r15", "cube 10 face"),
     "nearly alike for these radii (curvature comparable to a plane)"),
)


def group_separation(result: Descriptiveness, labels) -> dict:
    """Mean distance (scaled by each descriptor's largest) over the pairs of ``labels``."""
    ix = [result.labels.index(x) for x in labels]
    pairs = [(a, b) for i, a in enumerate(ix) for b in ix[i + 1:]]
    return {d: float(np.mean([m[a, b] for a, b in pairs]) / max(m.max(), 1e-12))
            for d, m in result.distances.items()}


def run_descriptiveness(db, out_dir, normal_radius: float = 0.01, feature_radius: float = 0.015,
                        paper: tuple[str, ...] = ()) -> Descriptiveness:
    """Fig. A1 into ``out_dir``: ``figure.png`` / ``.pdf``, ``summary.json`` (descriptors and
    distance matrices) and ``summary.md`` (the paper's observations next to ours)."""
    import json
    from pathlib import Path
    from ..viz import descriptiveness_figure
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = descriptiveness(db, normal_radius, feature_radius)
    descriptiveness_figure(r, out / "figure.png")
    descriptiveness_figure(r, out / "figure.pdf")
    sep = {name: group_separation(r, labels) for name, labels, _ in CLAIMS}
    corr = float(np.corrcoef(r.distances["PFH"].ravel(), r.distances["FPFH"].ravel())[0, 1])
    (out / "summary.json").write_text(json.dumps({
        "labels": list(r.labels), "normal_radius": normal_radius, "feature_radius": feature_radius,
        "distances": {k: v.tolist() for k, v in r.distances.items()},
        "descriptors": {k: v.tolist() for k, v in r.descriptors.items()},
        "group_separation": sep, "pfh_fpfh_correlation": corr}, indent=1))
    lines = ["# figA1: descriptiveness of Spin Image, PFH and FPFH over 19 basic shapes", "",
             f"features9 database (fine laser-scanned clouds), normals from {normal_radius * 100:g} cm, "
             f"descriptors from {feature_radius * 100:g} cm (the Appendix's settings).", "",
             "Mean pairwise distance within each group, scaled by each descriptor's largest "
             "distance (higher: better separated).", "",
             "| shapes | the paper | " + " | ".join(DESCRIPTORS) + " |",
             "|---|---|" + "---:|" * len(DESCRIPTORS)]
    for name, _, claim in CLAIMS:
        lines.append(f"| {name} | {claim} | " + " | ".join(f"{sep[name][d]:.2f}" for d in DESCRIPTORS) + " |")
    lines += ["", f"Correlation of the PFH and FPFH distance matrices: {corr:.2f} (the paper: PFH and "
              "FPFH perform very similarly).", ""]
    if paper:
        lines += ["## The paper reports", ""] + [f"- {p}" for p in paper]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return r
