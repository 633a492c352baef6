"""Scaling of whole BRICPPF runs over several devices: the runs axis sharded with jax.sharding.

    python experiments/bench_scaling.py [--runs 10000,100000] [--steps 40] [--devices 1,2,4,8]
                                        [--per-device 64] [--triplet-batch 0] [--small] [--out results.md]

Each run explores one of the 45 objects (run i: object i mod 45) at a random pose, ground
profile, random pad-first grasps, BRICPPF with paper parameters (``--small``: a tiny estimator
for a smoke test on a CPU). For each device count k (up to the devices present) runs go in
chunks of ``--per-device`` × k, sharded along a ``runs`` mesh axis over the first k devices; the
chunk's first call (compilation) is timed apart. Prints run-steps/s, the scaling efficiency
(rate on k devices / (k × rate on one)), the peak memory per device, and whether the answers of
the first chunk equal the one-device run's (the key of run i is ``fold_in(key(0), i)`` wherever
it runs). On a CPU, ``XLA_FLAGS=--xla_force_host_platform_device_count=4`` gives 4 devices.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

import tactile_jax as tj
from bench_estimator import peak_bytes, random_poses
from benchlib import emit_table, with_triplet_batch


def _run_config(steps: int, small: bool, triplet_batch: int) -> "tj.RunConfig":
    cfg = tj.RunConfig(n_steps=steps, estimator="bricppf")
    p = cfg.bricppf
    if small:
        p = dataclasses.replace(p, n_particles=8, icp_iter=4, eval_contacts=128,
                                ransac=dataclasses.replace(p.ransac, n_triplets=4, n_registrations=32))
    return with_triplet_batch(dataclasses.replace(cfg, bricppf=p), triplet_batch)


def _peak_per_device(devs) -> float:
    """The largest peak bytes in use over ``devs`` (GPU), else the process's maximum RSS."""
    stats = [d.memory_stats() if hasattr(d, "memory_stats") else None for d in devs]
    peaks = [st.get("peak_bytes_in_use", 0) for st in stats if st]
    return float(max(peaks)) if peaks else peak_bytes()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="10000,100000")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--devices", default="1,2,4,8")
    ap.add_argument("--per-device", type=int, default=64)
    ap.add_argument("--triplet-batch", type=int, default=0)
    ap.add_argument("--small", action="store_true", help="a tiny estimator (smoke test)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    all_devs = jax.devices()
    counts = [k for k in (int(x) for x in a.devices.split(",")) if k <= len(all_devs)]
    if not counts:
        raise SystemExit(f"bench_scaling: --devices {a.devices}: only {len(all_devs)} device(s) here")
    db = tj.load_database("paper45", progress=False)
    geom = tj.true_geometry_from_database(db)
    g = tj.Gripper()
    cfg = _run_config(a.steps, a.small, a.triplet_batch)
    base = jax.random.key(0)

    def batched(db_, geom_, ids, objs, T):
        return jax.vmap(lambda i, o, t: tj.simulate_run(jax.random.fold_in(base, i), db_, geom_, g, tj.GROUND,
                                                         o, t, cfg).obj)(ids, objs, T)

    # run i's true pose is row i, drawn once for the largest run count (the same on every mesh)
    T_all = random_poses(max(max(int(x) for x in a.runs.split(",")), a.per_device * max(counts)))
    rows, reference, rate_one = [], None, {}
    for k in counts:
        devs = all_devs[:k]
        mesh = Mesh(np.array(devs), ("runs",))
        shard, repl = NamedSharding(mesh, P("runs")), NamedSharding(mesh, P())
        f = jax.jit(batched, out_shardings=shard)
        db_r, geom_r = jax.device_put(db, repl), jax.device_put(geom, repl)
        c = a.per_device * k

        def call(sel):
            args = [np.asarray(sel, np.int32), np.asarray(sel % db.n_objects, np.int32), T_all[sel]]
            return f(db_r, geom_r, *[jax.device_put(jnp.asarray(x), shard) for x in args])

        t0 = time.perf_counter()
        first = np.asarray(call(np.arange(c)))
        t_compile = time.perf_counter() - t0
        # the same runs on one device give the same answers, whatever the chunk and sharding
        c0 = min(c, a.per_device)
        if reference is None:
            reference = first[:c0]
        same = "—" if k == counts[0] else ("yes" if np.array_equal(first[:c0], reference) else "NO")
        for n in (int(x) for x in a.runs.split(",")):
            t0 = time.perf_counter()
            for s in range(0, n, c):
                sel = np.minimum(np.arange(s, s + c), n - 1)      # the last chunk padded: no recompile
                out = call(sel)
            jax.block_until_ready(out)
            dt = time.perf_counter() - t0
            rate = n * a.steps / dt
            rate_one.setdefault(n, rate if k == 1 else None)
            eff = rate / (k * rate_one[n]) if rate_one.get(n) else float("nan")
            rows.append([str(k), str(n), str(a.steps), str(c), f"{rate:.1f}", f"{eff:.2f}", f"{t_compile:.1f}",
                         f"{_peak_per_device(devs) / 2**30:.2f}", same])
            print(rows[-1], flush=True)
    emit_table("BRICPPF scaling over devices" + (" (--small estimator)" if a.small else ""),
               ["devices", "runs", "steps", "chunk", "run-steps/s", "efficiency", "first chunk incl. compile (s)",
                "peak memory per device (GiB)", f"first chunk = {counts[0]} device(s)"], rows, a.out)


if __name__ == "__main__":
    main()
