"""Batch RANSAC on noise-free partial clouds of all 45 objects (the estimator issue's acceptance).

    python experiments/ransac_check.py [--trials 2] [--case b] [--keep 0.4] [--out FILE]

Each trial takes one object's fine cloud, keeps the points beyond the (1 − keep) quantile along a
random direction (about ``keep`` of the surface), voxel-filters them at 3 mm (a contact cloud's
resolution) and puts them at a random pose. Batch RANSAC (the paper's case, with W = 3000 and
d_outlier = 20 cm) answers with its maximum-weight hypothesis. A hit is the right object with
ADD < 5 mm, or ADD-S < 5 mm for an object with a rotational symmetry (found geometrically by
``tactile_jax.metrics.symmetric_objects``). The rates with ADD-S for every object and with ADD for every
object are printed too. Prints the rates over all trials and the trials that missed.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=2, help="trials per object")
    ap.add_argument("--case", default="b", choices=sorted(tj.PAPER_CASES))
    ap.add_argument("--keep", type=float, default=0.4, help="fraction of the surface seen")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    db = tj.load_database("paper45", progress=False)
    N, R = tj.PAPER_CASES[a.case]
    params = dataclasses.replace(tj.RansacParams(), n_triplets=N, n_registrations=R)
    rng = np.random.default_rng(a.seed)
    M = 2048
    clouds, masks, T_true, objs = [], [], [], []
    for o in range(db.n_objects):
        for _ in range(a.trials):
            c, m, T, _, _ = tj.partial_view(db, o, rng, 1.0 - a.keep, M)
            clouds.append(c), masks.append(m), T_true.append(T), objs.append(o)
    run = jax.jit(lambda d, ks, cs, ms: jax.lax.map(
        lambda x: tj.best_hypothesis(tj.batch_ransac(x[0], d, x[1], x[2], params)), (ks, cs, ms)))
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(a.seed), i))(jnp.arange(len(objs)))
    t0 = time.perf_counter()
    o_est, T_est, _ = map(np.asarray, run(db, keys, jnp.asarray(np.stack(clouds)), jnp.asarray(np.stack(masks))))
    dt = time.perf_counter() - t0
    sym = tj.metrics.symmetric_objects(db)
    print("asymmetric objects (hits need ADD < 5 mm): "
          + ", ".join(n for n, k in zip(db.names, sym) if not k), flush=True)
    hit, hit_s, hit_a, missed = [], [], [], []
    for i, o in enumerate(objs):
        h = tj.pose_hit(db, o, T_true[i], int(o_est[i]), T_est[i], bool(sym[o]))
        hit_s.append(h.adds < 5e-3)                  # inf when the object is wrong
        hit_a.append(h.add < 5e-3)
        hit.append(h.hit)
        if not h.hit:
            why = "" if o_est[i] != o else (" (ADD ≥ 5 mm)" if hit_s[-1] else " (pose)")
            missed.append(f"{db.names[o]}→{db.names[o_est[i]] if o_est[i] >= 0 else 'none'}{why}")
    rows = [[f"{a.case} (N={N}, R={R})", str(len(objs)), f"{a.keep:.0%}", f"{np.mean(hit):.3f}",
             f"{np.mean(hit_s):.3f}", f"{np.mean(hit_a):.3f}", f"{dt:.0f}"]]
    emit_table("Batch RANSAC on noise-free partial clouds of the 45 objects",
               ["case", "trials", "surface seen", "hit (object; ADD, ADD-S if symmetric, < 5 mm)",
                "object and ADD-S < 5 mm", "object and ADD < 5 mm", "time incl. compile (s)"], rows, a.out)
    note = "missed: " + (", ".join(missed) if missed else "none")
    print(note)
    if a.out:
        with open(a.out, "a") as f:
            f.write(note + "\n\n")


if __name__ == "__main__":
    main()
