"""Benchmark of whole exploration runs (sensing + exploration + fusion + estimator) and of the
estimator step alone against the NumPy/SciPy reference; prints two tables.

    python experiments/bench_estimator.py [--runs 1,4] [--steps 10] [--estimators bricppf,batch_ransac]
                                          [--chunk 1000|auto] [--repeats 3] [--step-batch 1,100]
                                          [--reference-steps 2] [--param KEY=VALUE ...]
                                          [--out results.md]

Each run explores one of the 45 objects at a random pose (ground profile, random pad-first grasps)
for ``--steps`` steps with paper parameters (BRICPPF: n_p = 100, Ψ = 0.8, 3000 RANSAC samples per
step; Batch RANSAC: case a, N = 15, R = 200). Runs are vmapped in chunks of ``--chunk``; the
first call of a chunk size includes compilation, and one more chunk runs untimed after it. Each
chunk is then timed on its own, at least ``--repeats`` of them: the table gives the median
run-steps/s over the timed chunks, their range, and the rate over all the runs once. Peak memory is the device's peak bytes in use
(GPU) or the process's maximum resident set (CPU).

The second table times one estimator step on one fixed observation (a 10-grasp contact cloud of
the pitcher with its PC_free): the NumPy reference (:mod:`tactile_jax.estimation.reference`,
float64, cKDTree, one particle at a time) against the jitted JAX step vmapped over
``--step-batch`` independent runs, with the speed-up per run-step.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table, pitcher_observation, with_params, with_triplet_batch

ref_np = tj.estimation.reference
GROUND = tj.GROUND


def peak_bytes() -> float:
    dev = jax.devices()[0]
    stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
    if stats and "peak_bytes_in_use" in stats:
        return float(stats["peak_bytes_in_use"])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0


def random_poses(n: int, seed: int = 0) -> np.ndarray:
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


def auto_chunk(runs, n_objects: int, cap: int, probe: int = 8, use: float = 0.6) -> int:
    """Runs per chunk from the device's free memory: the program compiled for ``probe`` runs
    reports its buffers (XLA's memory analysis), which grow linearly with the runs of a chunk;
    ``use`` of the free bytes go to one chunk, rounded down to a multiple of 8 and at most
    ``cap`` (the 32-bit indexing bound). Falls back to ``probe`` where no analysis is given."""
    ids = jnp.arange(probe)
    lowered = runs.lower(ids, ids % n_objects, jnp.asarray(random_poses(probe)))
    mem = lowered.compile().memory_analysis()
    dev = jax.devices()[0]
    stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
    if mem is None or not stats or "bytes_limit" not in stats:
        print(f"--chunk auto: no memory analysis on {dev.platform}; {probe} runs per chunk", flush=True)
        return min(probe, cap)
    per_run = (mem.temp_size_in_bytes + mem.output_size_in_bytes + mem.argument_size_in_bytes) / probe
    free = stats["bytes_limit"] - stats.get("bytes_in_use", 0)
    c = max(8, int(use * free / max(per_run, 1.0)) // 8 * 8)
    print(f"--chunk auto: {per_run / 2**20:.0f} MiB per run, {free / 2**30:.1f} GiB free: "
          f"{min(c, cap)} runs per chunk" + (f" (capped at {cap} by 32-bit indexing)" if c > cap else ""), flush=True)
    return min(c, cap)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="1,4")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--estimators", default="bricppf,batch_ransac")
    ap.add_argument("--chunk", default="1000", help="runs per vmapped call, or auto: sized from "
                    "the device's free memory by the compiled program's own memory analysis")
    ap.add_argument("--repeats", type=int, default=3, help="timed chunks at least (the median is "
                    "reported; a chunk is repeated when the runs fill fewer)")
    ap.add_argument("--step-batch", default="1,4")
    ap.add_argument("--reference-steps", type=int, default=2)
    ap.add_argument("--triplet-batch", type=int, default=0)
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="a BRICPPF parameter of the whole runs (ransac.KEY for Batch RANSAC's; repeatable), "
                         "e.g. --param ransac.blocked_selection=true --param icp_contacts=128")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    db = tj.load_database("paper45", progress=False)
    geom = tj.true_geometry_from_database(db)
    g = tj.Gripper()
    rows = []
    for est in [e for e in a.estimators.split(",") if e]:      # --estimators "": the step table only
        cfg = with_triplet_batch(tj.RunConfig(n_steps=a.steps, estimator=est), a.triplet_batch)
        if a.param:
            cfg = dataclasses.replace(cfg, bricppf=with_params(cfg.bricppf, a.param))

        @jax.jit
        def runs(ids, objs, T):
            return jax.vmap(lambda i, o, t: tj.simulate_run(jax.random.fold_in(jax.random.key(0), i), db, geom,
                                                         g, GROUND, o, t, cfg))(ids, objs, T)

        # Batch RANSAC ranks triplet_batch × R × 3 × W candidate entries per run in one fused
        # kernel; past 2³¹ entries in a vmapped chunk, 32-bit indexing can overflow (the likely
        # cause of an illegal-address error on a GPU at 100 runs), so the chunk is capped.
        rp = cfg.bricppf.ransac
        entries = rp.candidate_entries
        cap = rp.max_runs_per_call
        if a.chunk == "auto":
            chunk = auto_chunk(runs, db.n_objects, cap)
        else:
            chunk = int(a.chunk)
            if chunk > cap:
                print(f"--chunk {chunk} capped at {cap} runs: {entries / 1e6:.0f} M candidate entries "
                      f"per run (use --triplet-batch for larger chunks)", flush=True)
            chunk = min(chunk, cap)
        compiled = set()
        for n in (int(x) for x in a.runs.split(",")):
            c = min(n, chunk)
            ids = jnp.arange(n)
            objs = ids % db.n_objects
            T = jnp.asarray(random_poses(n))
            t0 = time.perf_counter()
            if c not in compiled:
                jax.block_until_ready(runs(ids[:c], objs[:c], T[:c]))
                compiled.add(c)
            t_first = time.perf_counter() - t0
            print(f"{est}: {n} runs, chunk {c}: first call (compile included) {t_first:.1f} s", flush=True)
            # one untimed chunk after the compile: the first execution of a program also loads
            # its kernels and sizes its buffers, which a one-chunk timing would count as work
            jax.block_until_ready(runs(ids[:c], objs[:c], T[:c]))
            correct, dts = 0, []
            n_chunks = -(-n // c)
            for j in range(max(n_chunks, a.repeats)):
                s = (j % n_chunks) * c
                # a short last chunk is padded to the compiled size (a new shape would recompile)
                sel = np.minimum(np.arange(s, s + c), n - 1)
                t0 = time.perf_counter()
                r = jax.block_until_ready(runs(ids[sel], objs[sel], T[sel]))
                dts.append(time.perf_counter() - t0)
                if j < n_chunks:
                    m = min(c, n - s)
                    correct += int((np.asarray(r.obj)[:m, -1] == np.asarray(objs[s:s + m])).sum())
            rate = np.array([c * a.steps / d for d in dts])          # run-steps/s of each timed chunk
            rows.append((est, n, a.steps, c, len(dts), float(np.median(rate)), float(rate.min()), float(rate.max()),
                         n * a.steps / sum(dts[:n_chunks]), t_first, peak_bytes() / 2**30, correct / n))
            print(rows[-1], flush=True)
    if rows:
        emit_table("estimator benchmark" + (f", {' '.join(a.param)}" if a.param else ""), ["estimator", "runs", "steps", "chunk", "timed chunks",
                                           "run-steps/s (median of chunks)", "min / max", "all runs",
                                           "first call incl. compile (s)", "peak memory (GiB)",
                                           "top-1 at last step"],
                   [[e, str(n), str(s_), str(c), str(k), f"{r:.1f}", f"{lo:.1f} / {hi:.1f}", f"{al:.1f}",
                     f"{t:.1f}", f"{m:.2f}", f"{cr:.2f}"]
                    for e, n, s_, c, k, r, lo, hi, al, t, m, cr in rows], a.out)
    if a.reference_steps > 0:
        step_table(db, geom, g, a)


def step_table(db, geom, g, a) -> None:
    p = tj.BRICPPFParams()
    obs = pitcher_observation(db, geom, g)
    n_pts = int(obs.contact_mask.sum())
    n_int = int(tj.estimation.cloud_features(obs.contacts, obs.contact_mask, p.ransac).interior.sum())
    print(f"benchmark observation: {n_pts} contact points, {n_int} interior, "
          f"{int(obs.free_mask.sum())} free-space points", flush=True)
    if n_int < 3:
        raise SystemExit("the benchmark observation has no triplet of interior points: every "
                         "estimator would return at once, and the timing would mean nothing")
    state = jax.jit(lambda k, d, o: tj.bricppf_init(k, d, o, p))(jax.random.key(0), db, obs)
    ref = ref_np.ReferenceDB.from_database(db)
    ref.trees                                                     # built once, outside the timing
    # the reference takes the cloud and free space (eq. 9's clearance is the JAX side's addition)
    o_np = [np.asarray(x) for x in (obs.contacts, obs.contact_mask, obs.free, obs.free_mask)]
    rows = []
    # NumPy reference (the paper's triplet registration: it has no geometric registrations, so
    # against BRICPPF's default the speed-up compares slightly different searches)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(a.reference_steps):
        ref_np.bricppf_step_np(rng, np.asarray(state.obj), np.asarray(state.T_world_obj),
                               np.asarray(state.score), *o_np, ref, p)
    t_ref = (time.perf_counter() - t0) / a.reference_steps
    t0 = time.perf_counter()
    for _ in range(a.reference_steps):
        ref_np.batch_ransac_np(rng, ref, o_np[0], o_np[1], p.ransac)
    t_ref_r = (time.perf_counter() - t0) / a.reference_steps
    rows += [["bricppf", "numpy reference", "1", f"{1 / t_ref:.3f}", "1.0"],
             ["batch_ransac", "numpy reference", "1", f"{1 / t_ref_r:.3f}", "1.0"]]
    for est, t_base in (("bricppf", t_ref), ("batch_ransac", t_ref_r)):
        for b in (int(x) for x in a.step_batch.split(",")):
            # state, observation and database are arguments: closed over, they become constants
            if est == "bricppf":
                f = jax.jit(jax.vmap(lambda k, s, o, d: tj.bricppf_step(k, s, o, d, p)[1].obj,
                                     in_axes=(0, None, None, None)))
            else:
                f = jax.jit(jax.vmap(lambda k, s, o, d: tj.best_hypothesis(
                    tj.batch_ransac(k, d, o.contacts, o.contact_mask, p.ransac))[0], in_axes=(0, None, None, None)))
            keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(1), i))(jnp.arange(b))
            jax.block_until_ready(f(keys, state, obs, db))
            t0 = time.perf_counter()
            jax.block_until_ready(f(keys, state, obs, db))
            dt = (time.perf_counter() - t0) / b
            rows.append([est, "jax", str(b), f"{1 / dt:.3f}", f"{t_base / dt:.1f}"])
            print(rows[-1], flush=True)
    emit_table("estimator step on one observation, against the NumPy reference (numpy timed on this "
               "machine's CPU)", ["estimator", "implementation", "runs at once", "run-steps/s",
                                  "speed-up vs reference"], rows, a.out)


if __name__ == "__main__":
    main()
