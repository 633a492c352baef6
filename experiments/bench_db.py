"""Benchmark of the database build and cache load (prints a table).

    python experiments/bench_db.py [--objects paper45] [--out results.md]

Builds the database into a fresh temporary cache (so nothing is reused), then loads it from the
cache a few times, and times a batch of distance-field lookups and FPFH on one coarse cloud.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="paper45")
    ap.add_argument("--lookups", type=int, default=1_000_000)
    ap.add_argument("--out", default=None, help="append the table to this markdown file")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        db = tj.load_database(a.objects, out=tmp, progress=True)
        rows.append(("build " + a.objects, time.perf_counter() - t0, "s"))
        loads = []
        for _ in range(3):
            t0 = time.perf_counter()
            db = tj.load_database(a.objects, out=tmp, progress=False)
            jax.block_until_ready(db.feat_matrix)
            loads.append(time.perf_counter() - t0)
        rows.append(("load from cache (best of 3)", min(loads), "s"))
        size = sum(os.path.getsize(os.path.join(tmp, f)) for f in os.listdir(tmp))
        rows.append(("cache size", size / 2**20, "MiB"))

    rng = np.random.default_rng(0)
    p = jnp.asarray(rng.uniform(-0.15, 0.15, (a.lookups, 3)), jnp.float32)
    ids = jnp.asarray(rng.integers(0, db.n_objects, a.lookups), jnp.int32)

    @jax.jit
    def lookups(fields, ids, p):
        return jax.vmap(lambda i, x: tj.geometry.field_distance(fields, x, obj=i))(ids, p)

    lookups(db.field, ids, p).block_until_ready()
    t0 = time.perf_counter()
    lookups(db.field, ids, p).block_until_ready()
    rows.append(("field_distance lookups", a.lookups / (time.perf_counter() - t0) / 1e6, "M/s"))
    s = db.summary()
    rows.append(("feature points", s["n_feature_points"], ""))
    rows.append(("fine points (all objects)", sum(s["fine_points"].values()), ""))

    emit_table("database benchmark", ["quantity", "value", "unit"],
               [[k, f"{v:.3f}" if isinstance(v, float) else str(v), u] for k, v, u in rows],
               a.out, align="lrl")

if __name__ == "__main__":
    main()
