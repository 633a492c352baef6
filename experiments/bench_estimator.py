"""Benchmark of whole exploration runs (sensing + exploration + fusion + estimator), prints a table.

    python experiments/bench_estimator.py [--runs 1,4] [--steps 10] [--estimators bricppf,batch_ransac]
                                          [--chunk 1000] [--out results.md]

Each run explores one of the 45 objects at a random pose (ground profile, random pad-first grasps)
for ``--steps`` steps with paper parameters (BRICPPF: n_p = 100, Ψ = 0.8, 3000 RANSAC samples per
step; Batch RANSAC: case a, N = 15, R = 200). Runs are vmapped in chunks of ``--chunk``; the
first call of a chunk size includes compilation. Peak memory is the device's peak bytes in use
(GPU) or the process's maximum resident set (CPU).
"""

from __future__ import annotations

import argparse
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table
from tactile_jax.runs import RunConfig, simulate_run
from tactile_jax.sensing import GROUND, Gripper, true_geometry_from_database


def _peak_bytes() -> float:
    dev = jax.devices()[0]
    stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
    if stats and "peak_bytes_in_use" in stats:
        return float(stats["peak_bytes_in_use"])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0


def _poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                  2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                  2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], 1).reshape(n, 3, 3)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = rng.normal(size=(n, 3)) * 0.05
    return T.astype(np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="1,4")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--estimators", default="bricppf,batch_ransac")
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    db = tj.load_database("paper45", progress=False)
    geom = true_geometry_from_database(db)
    g = Gripper()
    rows = []
    for est in a.estimators.split(","):
        cfg = RunConfig(n_steps=a.steps, estimator=est)

        @jax.jit
        def runs(ids, objs, T):
            return jax.vmap(lambda i, o, t: simulate_run(jax.random.fold_in(jax.random.key(0), i), db, geom,
                                                         g, GROUND, o, t, cfg))(ids, objs, T)

        compiled = set()
        for n in (int(x) for x in a.runs.split(",")):
            c = min(n, a.chunk)
            ids = jnp.arange(n)
            objs = ids % db.n_objects
            T = jnp.asarray(_poses(n))
            t0 = time.perf_counter()
            if c not in compiled:
                jax.block_until_ready(runs(ids[:c], objs[:c], T[:c]))
                compiled.add(c)
            t_first = time.perf_counter() - t0
            t0 = time.perf_counter()
            correct = 0
            for s in range(0, n, c):
                r = runs(ids[s:s + c], objs[s:s + c], T[s:s + c])
                correct += int((np.asarray(r.obj)[:, -1] == np.asarray(objs[s:s + c])).sum())
            dt = time.perf_counter() - t0
            rows.append((est, n, a.steps, n * a.steps / dt, t_first, _peak_bytes() / 2**30, correct / n))
            print(rows[-1], flush=True)
    emit_table("estimator benchmark", ["estimator", "runs", "steps", "run-steps/s",
                                       "first call incl. compile (s)", "peak memory (GiB)",
                                       "top-1 at last step"],
               [[e, str(n), str(s), f"{r:.3f}", f"{t:.1f}", f"{m:.2f}", f"{c:.2f}"]
                for e, n, s, r, t, m, c in rows], a.out)

if __name__ == "__main__":
    main()
