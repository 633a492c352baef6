"""Issue 25, point 3: how much of the answer's fit is the database's own field error, per object.

    python experiments/open_set_floor.py --runs RUNS.csv [--held-out RUNS.csv ...] [--out DIR]

The open-set decision reads the answer's fit (``fit_mm``: the RMS distance of the contacts to
the answer's surface, through the answer's distance field; ``tj.estimation.answer_fit``) against
one threshold for all objects. Points *on* an object's true surface are not at distance 0 in its
field: the field interpolates unsigned distances to its stored surface points between grid
nodes, so each object has a floor set by its point spacing and its node spacing (its size). Where two objects' floors
differ by half a millimetre, one threshold calls the object with the higher floor unknown
first (the pitcher, issue 25).

1. For every object of paper45: 2,048 points sampled uniformly on its true mesh (the mesh the
   database was built from, ``db.mesh``; trimesh, a fixed seed per object), each point's field distance at the identity pose (the same
   ``answer_fit`` on one point, capped at d_outlier), and their RMS over the nearest 90 %
   (``floor_mm``: the trimmed RMS, since regions the scanner never saw, such as the inside of
   the pitcher's handle, have no stored points and would dominate a plain RMS), with the plain
   RMS and the median beside it.
2. For the runs of ``--runs`` (an ``experiment=open_set`` runs.csv: known, ``· left out`` and
   ``random_*`` never-in runs), at each step: the AUROC of the raw fit and of the *excess* fit
   (fit − floor of the answer's object), the threshold chosen on the known runs (at most
   ``--max-false`` called unknown; ``tj.metrics.threshold_at_rate``) and the rates at it, and
   the same cross-validated over two halves of the catalog objects.
3. For each ``--held-out`` runs.csv (known runs only, e.g. a paper-scale figure), the share of
   its runs at ``--at`` that each threshold calls unknown.

Writes ``<out>/floor.json`` (the per-object floors) and ``<out>/floor.md`` (the tables).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import trimesh
from scipy.spatial import cKDTree
from tqdm.auto import tqdm

import tactile_jax as tj


def object_floors(db, n_points: int = 2048, d_outlier: float = 0.2) -> dict[str, dict[str, float]]:
    """Per object of ``db`` (catalog objects, by name): the field distances (mm) of points on its
    true surface, summarised as the trimmed RMS (nearest 90 %), the RMS and the median; beside
    them, for where the floor comes from, the trimmed RMS of the exact distance to the nearest
    stored fine point (SciPy's cKDTree) and of the point-to-plane distance at that point (its
    stored normal), and the near grid's node spacing h. The field interpolates unsigned node
    distances trilinearly, which overestimates near the surface (the distance has a kink
    there), on top of the stored points' spacing."""
    one = jax.jit(jax.vmap(lambda o, q: tj.estimation.answer_fit(db, o, jnp.eye(4), q[None],
                                                                 jnp.ones(1, bool), d_outlier)[0],
                           (None, 0)))
    def trim(x):                                       # mm: the RMS of the nearest 90 %
        return float(np.sqrt((np.sort(x)[: int(0.9 * len(x))] ** 2).mean()) * 1e3)

    out = {}
    for i, name in enumerate(tqdm(db.names, desc="field floors", unit="obj")):
        pts, _ = trimesh.sample.sample_surface(db.mesh(i), n_points, seed=i)
        d = np.asarray(one(jnp.int32(i), jnp.asarray(pts, jnp.float32)))
        m = np.asarray(db.fine_mask[i])
        fp, fn = np.asarray(db.fine_points[i])[m], np.asarray(db.fine_normals[i])[m]
        near, j = cKDTree(fp).query(pts)
        plane = np.abs(((pts - fp[j]) * fn[j]).sum(1))
        out[name] = dict(floor_mm=trim(d), rms_mm=float(np.sqrt((d ** 2).mean()) * 1e3),
                         median_mm=float(np.median(d) * 1e3), nearest_point_mm=trim(near),
                         point_to_plane_mm=trim(plane), cell_mm=float(np.asarray(db.field.cell)[i] * 1e3))
    return out


def kind(row) -> str:
    if "left out" in row["variant"]:
        return "left out"
    return "never" if row["object"].startswith("random_") else "known"


def read_runs(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f)]


def scores(rows, floors, step: int, excess: bool):
    """(kind, object, score) of the rows at ``step``: the fit (mm; inf without an answer) or the
    fit less the answer's floor."""
    out = []
    for r in rows:
        if int(r["step"]) != step:
            continue
        fit = float(r["fit_mm"]) if r["fit_mm"] not in ("", None) else np.inf
        if excess and np.isfinite(fit):
            if r["answer"] not in floors:
                raise SystemExit(f"{r['answer']!r} (an answer of the runs) has no floor: the floors are of "
                                 f"paper45's objects; a run whose answer is a user mesh needs its mesh")
            fit -= floors[r["answer"]]["floor_mm"]
        out.append((kind(r), r["object"], fit))
    return out


def rates(s, t):
    by = {k: np.array([x for kk, _, x in s if kk == k]) for k in ("known", "left out", "never")}
    return {k: (float(np.mean(v > t)) if v.size else float("nan")) for k, v in by.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=Path, required=True, help="runs.csv of an experiment=open_set folder")
    ap.add_argument("--held-out", type=Path, action="append", default=[], help="runs.csv of known runs only")
    ap.add_argument("--at", type=int, default=10)
    ap.add_argument("--max-false", type=float, default=0.05)
    ap.add_argument("--out", type=Path, default=Path("outputs/open_set_floor"))
    a = ap.parse_args()
    for p in [a.runs, *a.held_out]:
        if not p.is_file():
            raise SystemExit(f"{p}: no such runs.csv (give an experiment folder's runs.csv)")
    db = tj.load_database("paper45", progress=False)
    floors = object_floors(db)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "floor.json").write_text(json.dumps(floors, indent=1))
    rows = read_runs(a.runs)
    held_rows = [read_runs(p) for p in a.held_out]
    steps = sorted({int(r["step"]) for r in rows})
    lines = ["| score | " + " | ".join(f"AUROC step {s}" for s in steps) + " |",
             "|---|" + "---:|" * len(steps)]
    for excess in (False, True):
        au = []
        for s in steps:
            sc = scores(rows, floors, s, excess)
            neg = [x for k, _, x in sc if k == "known"]
            pos = [x for k, _, x in sc if k != "known"]
            au.append(f"{tj.auroc(neg, pos):.3f}")
        lines.append(f"| {'fit − floor (excess)' if excess else 'fit (RMS)'} | " + " | ".join(au) + " |")
    lines += ["", f"At step {a.at}, the threshold chosen on the known runs (at most {a.max_false:.0%} called "
              "unknown), and the rates at it; then cross-validated (chosen on half of the catalog objects, "
              "rates on the other half); then the held-out known runs:", "",
              "| score | chosen on | threshold (mm) | known called unknown | left out | never | "
              + " | ".join(f"held out: {p.stem}" for p in a.held_out) + " |",
              "|---|---|---:|---:|---:|---:|" + "---:|" * len(a.held_out)]
    for excess in (False, True):
        sc = scores(rows, floors, a.at, excess)
        objs = sorted({o for k, o, _ in sc if k == "known"})
        name = "fit − floor (excess)" if excess else "fit (RMS)"
        for label, chosen in (("all known", objs), ("half A", objs[::2]), ("half B", objs[1::2])):
            t = tj.threshold_at_rate([x for k, o, x in sc if k == "known" and o in chosen], a.max_false)
            rest = sc if label == "all known" else [(k, o, x) for k, o, x in sc
                                                    if k == "never" or o not in chosen]
            r = rates(rest, t)
            held = [float(np.mean(np.array([x for _, _, x in scores(h, floors, a.at, excess)]) > t))
                    for h in held_rows]
            lines.append(f"| {name} | {label} | {t:.3f} | {r['known']:.2f} | {r['left out']:.2f} | "
                         f"{r['never']:.2f} | " + " | ".join(f"{h:.3f}" for h in held) + " |")
    top = sorted(floors.items(), key=lambda kv: -kv[1]["floor_mm"])
    median = {k: np.median([v[k] for v in floors.values()]) for k in next(iter(floors.values()))}
    lines += ["", "Floors (mm; trimmed RMS / RMS / median of the field distances of true-surface points), "
              "highest first: " + ", ".join(f"{n} {v['floor_mm']:.2f} / {v['rms_mm']:.2f} / {v['median_mm']:.2f}"
                                            for n, v in top[:8])
              + f"; lowest {top[-1][0]} {top[-1][1]['floor_mm']:.2f}; median over the objects "
              f"{median['floor_mm']:.2f}.", "",
              "Where the floor comes from (trimmed RMS, mm, median over the objects): the field "
              f"{median['floor_mm']:.2f}, the exact distance to the nearest stored point "
              f"{median['nearest_point_mm']:.2f}, the point-to-plane distance at that point "
              f"{median['point_to_plane_mm']:.2f}; node spacing h {median['cell_mm']:.2f}."]
    md = "\n".join(lines) + "\n"
    (a.out / "floor.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
