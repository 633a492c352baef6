"""Issue 25, point 1: how far the simulated contacts lie from the true surface of open meshes.

    python experiments/open_mesh_contacts.py                 # pybullet's open meshes + two catalog controls
    python experiments/open_mesh_contacts.py --folder DIR --grasps 256

Pad-first random grasps (ground profile, noise off: the exact images, so any distance is the
simulator's, not the sensor model's) on every object of a folder of meshes, and the unsigned
distance of every contact point to the mesh (trimesh's closest point). Prints, per object,
whether the mesh is watertight, the contact rate and the median / 95th percentile / largest
distance in mm; ``--results FILE`` writes the table there too.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import trimesh  # noqa: E402

import tactile_jax as tj  # noqa: E402


def measure_contacts(db, geom, n_grasps: int, seed: int = 0):
    """Contacts (O·n, 6·n_sensels, 3), their validity, and per sensel the exact compression and
    whether its base lies inside the object (:func:`tactile_jax.sensing.sensels_inside`; both
    (O·n, 6·n_sensels)) of ``n_grasps`` pad-first grasps per object."""
    g = tj.Gripper()
    prof = tj.GROUND.noiseless()

    @jax.jit
    @jax.vmap
    def grasp(key, obj):
        m, _ = tj.steer_until_contact(
            key, lambda k: tj.random_pad_grasp(k, g, geom, obj, jnp.eye(4), prof.lead_pad),
            lambda k, plan: tj.measure(k, g, geom, prof, obj, jnp.eye(4), plan), 3)
        inside = tj.sensing.sensels_inside(g, geom, obj, jnp.eye(4), m.grasp.pad_R, m.grasp.pad_t)
        return m.points, m.valid, m.grasp.compression.reshape(-1), inside.reshape(-1)

    objs = np.repeat(np.arange(db.n_objects), n_grasps)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(seed), i))(jnp.arange(len(objs)))
    pts, valid, comp, inside = (np.asarray(a) for a in grasp(keys, jnp.asarray(objs)))
    return objs, pts, valid, comp, inside


def table(db, objs, pts, valid, comp, inside, peak: float, off_mm: float = 1.0) -> list[dict]:
    """Per object: the distance statistics, and the contacts more than ``off_mm`` off the mesh by
    what the sensel read: a base inside the object by the signed field (read as fully
    compressed), a compression beyond the signal peak (eq. 1 misreads it), or neither."""
    rows = []
    for o in range(db.n_objects):
        mesh = db.mesh(o)
        sel = objs == o
        v = valid[sel]
        P = pts[sel][v]
        row = {"object": db.names[o], "watertight": bool(mesh.is_watertight),
               "contact": float(v.reshape(sel.sum(), -1).any(1).mean()), "points": int(len(P))}
        if len(P):
            d = trimesh.proximity.closest_point(mesh, P)[1] * 1e3
            c, b = comp[sel][v], inside[sel][v]
            off = d > off_mm
            row.update(median=float(np.median(d)), p95=float(np.percentile(d, 95)), max=float(d.max()),
                       off=int(off.sum()), off_inside=int((off & b).sum()),
                       off_beyond_peak=int((off & ~b & (c > peak)).sum()),
                       off_other=int((off & ~b & (c <= peak)).sum()))
        rows.append(row)
    return rows


def markdown(rows, machine, n) -> str:
    L = [f"Contact points of {n} pad-first grasps per object (ground profile, noise off) against the true mesh "
         f"({machine}): unsigned distance in mm.", "",
         "| object | watertight | contact rate | points | median | 95th pct | max | > 1 mm off | base inside | beyond peak | other |",
         "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        L.append(f"| {r['object']} | {'yes' if r['watertight'] else 'no'} | {r['contact']:.2f} | {r['points']} | "
                 + (f"{r['median']:.2f} | {r['p95']:.2f} | {r['max']:.2f} | {r['off']} | {r['off_inside']} | "
                    f"{r['off_beyond_peak']} | {r['off_other']} |" if r["points"] else "— | — | — | — | — | — | — |"))
    L += ["", "The last four columns split the contacts more than 1 mm off the mesh by what their sensel read: its base "
          "inside the object by the signed field (read as fully compressed), a compression beyond the signal peak "
          "(eq. 1 misreads it), or neither."]
    return "\n".join(L) + "\n"


def main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--folder", type=Path, default=None, help="meshes (default: pybullet's open meshes)")
    p.add_argument("--grasps", type=int, default=128)
    p.add_argument("--controls", default="mug,cuboid", help="catalog objects beside them (watertight controls)")
    p.add_argument("--results", type=Path, default=None)
    a = p.parse_args(argv)
    folder = a.folder or tj.objects.fetch_pybullet_objects(tj.objects.default_cache_dir() / "pybullet" / "open", "open")
    t0 = time.perf_counter()
    if a.controls:      # watertight controls beside the folder's meshes: the catalog objects named
        import tempfile
        with tempfile.TemporaryDirectory() as tmp:
            for n in a.controls.split(","):
                tj.make_object(n).export(Path(tmp) / f"control_{n}.stl")
            for f in Path(folder).iterdir():
                if f.suffix.lower() in tj.objects.meshio.MESH_SUFFIXES:
                    os.symlink(f, Path(tmp) / f.name)
            db = tj.load_database(folder=tmp, use_cache=False)
    else:
        db = tj.load_database(folder=folder)
    geom = tj.true_geometry_from_database(db)
    objs, pts, valid, comp, inside = measure_contacts(db, geom, a.grasps)
    rows = table(db, objs, pts, valid, comp, inside, tj.GROUND.peak_frac * tj.Gripper().pad.foam)
    d = jax.devices()[0]
    md = markdown(rows, f"{d.platform}, {os.cpu_count()} CPU cores, {time.perf_counter() - t0:.0f} s", a.grasps)
    print(md)
    if a.results:
        a.results.write_text(md)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
