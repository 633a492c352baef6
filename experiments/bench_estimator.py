"""Benchmark of whole exploration runs (sensing + exploration + fusion + estimator) and of the
estimator step alone against the NumPy/SciPy reference; prints two tables.

    python experiments/bench_estimator.py [--runs 1,4] [--steps 10] [--estimators bricppf,batch_ransac]
                                          [--chunk 1000] [--step-batch 1,100] [--reference-steps 2]
                                          [--out results.md]

Each run explores one of the 45 objects at a random pose (ground profile, random pad-first grasps)
for ``--steps`` steps with paper parameters (BRICPPF: n_p = 100, Ψ = 0.8, 3000 RANSAC samples per
step; Batch RANSAC: case a, N = 15, R = 200). Runs are vmapped in chunks of ``--chunk``; the
first call of a chunk size includes compilation. Peak memory is the device's peak bytes in use
(GPU) or the process's maximum resident set (CPU).

The second table times one estimator step on one fixed observation (a 10-grasp contact cloud of
the pitcher with its PC_free): the NumPy reference (:mod:`tactile_jax.estimation.reference`,
float64, cKDTree, one particle at a time) against the jitted JAX step vmapped over
``--step-batch`` independent runs, with the speed-up per run-step.
"""

from __future__ import annotations

import argparse
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table, with_triplet_batch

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="1,4")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--estimators", default="bricppf,batch_ransac")
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--step-batch", default="1,4")
    ap.add_argument("--reference-steps", type=int, default=2)
    ap.add_argument("--triplet-batch", type=int, default=0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    db = tj.load_database("paper45", progress=False)
    geom = tj.true_geometry_from_database(db)
    g = tj.Gripper()
    rows = []
    for est in [e for e in a.estimators.split(",") if e]:      # --estimators "": the step table only
        cfg = with_triplet_batch(tj.RunConfig(n_steps=a.steps, estimator=est), a.triplet_batch)

        @jax.jit
        def runs(ids, objs, T):
            return jax.vmap(lambda i, o, t: tj.simulate_run(jax.random.fold_in(jax.random.key(0), i), db, geom,
                                                         g, GROUND, o, t, cfg))(ids, objs, T)

        # Batch RANSAC ranks triplet_batch × R × 3 × W candidate entries per run in one fused
        # kernel; past 2³¹ entries in a vmapped chunk, 32-bit indexing can overflow (the likely
        # cause of an illegal-address error on a GPU at 100 runs), so the chunk is capped.
        rp = cfg.bricppf.ransac
        entries = (rp.triplet_batch or rp.n_triplets) * rp.n_registrations * 3 * rp.w_prune
        cap = max(1, (2**31 - 1) // entries)
        if a.chunk > cap:
            print(f"--chunk {a.chunk} capped at {cap} runs: {entries / 1e6:.0f} M candidate entries "
                  f"per run (use --triplet-batch for larger chunks)", flush=True)
        chunk = min(a.chunk, cap)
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
            t0 = time.perf_counter()
            correct = 0
            for s in range(0, n, c):
                # a short last chunk is padded to the compiled size (a new shape would recompile)
                sel = np.minimum(np.arange(s, s + c), n - 1)
                r = runs(ids[sel], objs[sel], T[sel])
                m = min(c, n - s)
                correct += int((np.asarray(r.obj)[:m, -1] == np.asarray(objs[s:s + m])).sum())
            dt = time.perf_counter() - t0
            rows.append((est, n, a.steps, n * a.steps / dt, t_first, peak_bytes() / 2**30, correct / n))
            print(rows[-1], flush=True)
    if rows:
        emit_table("estimator benchmark", ["estimator", "runs", "steps", "run-steps/s",
                                           "first call incl. compile (s)", "peak memory (GiB)",
                                           "top-1 at last step"],
                   [[e, str(n), str(s), f"{r:.3f}", f"{t:.1f}", f"{m:.2f}", f"{c:.2f}"]
                    for e, n, s, r, t, m, c in rows], a.out)
    if a.reference_steps > 0:
        step_table(db, geom, g, a)


def _observation(db, geom, g, n_grasps=10):
    """The fused clouds of ``n_grasps`` random pad-first grasps of the pitcher at the origin."""
    cfg = tj.RunConfig(n_steps=n_grasps, estimator="batch_ransac")
    obj, T = jnp.int32(db.index("pitcher")), jnp.eye(4)

    @jax.jit
    def sense(fused, k):
        m, _ = tj.steer_until_contact(k, lambda kp: tj.random_pad_grasp(kp, g, geom, obj, T, GROUND.lead_pad),
                                   lambda km, pl: tj.measure(km, g, geom, GROUND, obj, T, pl, cfg.fusion), 3)
        return tj.fuse(fused, m, g, cfg.fusion)

    fused = tj.init_fused(jnp.zeros(3), cfg.fusion)
    for i in range(n_grasps):
        fused = sense(fused, jax.random.key(100 + i))
    free, fmask = tj.sensing.free_space_cloud(fused.occ, fused.cloud, cfg.s_obj_max, cfg.bricppf.res_free)
    return tj.Observation(fused.cloud.points, fused.cloud.mask, free, fmask)


def step_table(db, geom, g, a) -> None:
    p = tj.BRICPPFParams()
    obs = _observation(db, geom, g)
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
