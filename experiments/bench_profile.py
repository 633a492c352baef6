"""Where a run-step's time goes: each stage of one BRICPPF step, and one step of sensing, timed
vmapped over ``--batch`` independent runs; prints one table (ms per run-step and share).

    python experiments/bench_profile.py [--batch 64] [--repeats 5] [--param KEY=VALUE ...]
                                        [--selection-only] [--out results.md]

Every stage runs on the same fixed observation (:func:`benchlib.pitcher_observation`: ten
pad-first grasps of the pitcher, ground profile) with paper parameters and this package's
defaults, one key per run. The stages nest, so each row's own time is the difference of two
timed programs:

- *cloud features*: normals and FPFH of ``cloud_points`` contacts (stage 1 of Batch RANSAC);
- *triplets and pruning*: the rest of stages 1-3 (``tactile_jax.estimation.propose_triplets``
  minus the features): N triplets sampled, each point's W nearest feature rows;
- *registration and scoring*: Batch RANSAC without its ICP polish (``refine_top`` = 0) minus
  stages 1-3: N × R registrations, screening, eq. 6 on the kept ones;
- *ICP polish of the best*: Batch RANSAC minus the same without the polish;
- *particles*: a BRICPPF step with the paper's draw (``rescore_top`` = 0) minus Batch RANSAC:
  motion, ICP of every particle, eq. 7 and eq. 10, resampling;
- *rescoring*: the step with its default ``rescore_top`` minus the step with 0;
- *sensing*: one exploration step's grasp (pad-first random plan, up to 3 tries, the sensor
  model, eq. 3) and its fusion into the clouds and the occupancy grid.

A second table (:func:`selection_table`; alone with ``--selection-only``) times stage 3's
per-object selection by itself, with ``top_k`` and two alternatives, and says how often each
picks ``top_k``'s rows. Each program is compiled and run once untimed, then timed ``--repeats`` times; the median is
reported. The rows sum to one run-step of ``experiments/bench_estimator.py`` less what a whole
run adds (the scan over steps, the answer, the record).
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table, pad_grasp_and_fuse, pitcher_observation, timed, with_params
from tactile_jax.estimation.batch_ransac import (feature_sq_distances, first_rows, per_object_quota,
                                                 prune_per_object)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="a BRICPPFParams field to set, ransac.* for Batch RANSAC's (repeatable): "
                         "ransac.prune_per_object=false, ransac.object_shortlist=10, icp_iter=5")
    ap.add_argument("--selection-only", action="store_true", help="only the table of stage 3's "
                    "selection methods (minutes on a CPU)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    db = tj.load_database("paper45", progress=False)
    geom = tj.true_geometry_from_database(db)
    g = tj.Gripper()
    obs = pitcher_observation(db, geom, g)
    p = with_params(tj.BRICPPFParams(), a.param)
    r = p.ransac
    if a.selection_only:
        selection_table(db, r, a)
        return
    p0 = dataclasses.replace(p, rescore_top=0)
    r0 = dataclasses.replace(r, refine_top=0)
    state = jax.jit(lambda k, d, o: tj.bricppf_init(k, d, o, p))(jax.random.key(0), db, obs)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(1), i))(jnp.arange(a.batch))
    # the features' input as Batch RANSAC sees it: cloud_points of the valid contacts, in front
    order = np.argsort(~np.asarray(obs.contact_mask), kind="stable")[:r.cloud_points]
    pts, msk = obs.contacts[order], obs.contact_mask[order]
    print(f"observation: {int(obs.contact_mask.sum())} contact points, {int(obs.free_mask.sum())} free-space "
          f"points; {a.batch} runs at once", flush=True)

    # state, observation and database are arguments: closed over, they would become constants
    def per_run(fn):
        return jax.jit(jax.vmap(fn, in_axes=(0, None, None, None)))

    programs = {
        "features": per_run(lambda k, s, o, d: tj.estimation.cloud_features(pts + k_scalar(k), msk, r).features),
        "stages 1-3": per_run(lambda k, s, o, d: tj.estimation.propose_triplets(k, d, o.contacts, o.contact_mask, r).rows),
        "ransac, no polish": per_run(lambda k, s, o, d: tj.estimation.batch_ransac(k, d, o.contacts, o.contact_mask, r0).log_w),
        "ransac": per_run(lambda k, s, o, d: tj.estimation.batch_ransac(k, d, o.contacts, o.contact_mask, r).log_w),
        "step, rescore 0": per_run(lambda k, s, o, d: tj.bricppf_step(k, s, o, d, p0)[0].score),
        "step": per_run(lambda k, s, o, d: tj.bricppf_step(k, s, o, d, p)[0].score),
    }
    t = {}
    for name, f in programs.items():
        t[name] = timed(f, keys, state, obs, db, repeats=a.repeats) / a.batch
        print(f"{name}: {1e3 * t[name]:.3f} ms per run", flush=True)

    cfg = tj.RunConfig(n_steps=1)
    fused0 = tj.init_fused(jnp.zeros(3), cfg.fusion)
    obj, T = jnp.int32(db.index("pitcher")), jnp.eye(4)

    def sense(k, fused, gm, d):
        return pad_grasp_and_fuse(k, fused, g, gm, obj, T, cfg.fusion).cloud.points
    t["sensing"] = timed(per_run(sense), keys, fused0, geom, db, repeats=a.repeats) / a.batch
    print(f"sensing: {1e3 * t['sensing']:.3f} ms per run", flush=True)

    own = [("cloud features (stage 1)", t["features"]),
           ("triplets and pruning (stages 1-3 less the features)", t["stages 1-3"] - t["features"]),
           ("registration, screening, eq. 6", t["ransac, no polish"] - t["stages 1-3"]),
           ("ICP polish of the best hypotheses", t["ransac"] - t["ransac, no polish"]),
           ("particles: motion, ICP, eq. 7, eq. 10, resampling", t["step, rescore 0"] - t["ransac"]),
           ("rescoring the best hypotheses (rescore_top)", t["step"] - t["step, rescore 0"]),
           ("sensing and fusion of one grasp", t["sensing"])]
    total = sum(x for _, x in own)
    rows = [[name, f"{1e3 * x:.3f}", f"{100 * x / total:.0f} %"] for name, x in own]
    rows.append(["sum (one run-step)", f"{1e3 * total:.3f}", f"{1 / total:.0f} run-steps/s"])
    emit_table(f"where a run-step goes: {a.batch} runs at once, paper parameters, paper45"
               + (f", {' '.join(a.param)}" if a.param else ""),
               ["stage", "ms per run-step", "share"], rows, a.out)
    selection_table(db, r, a)


def _ordered_bits(x: jax.Array) -> jax.Array:
    """uint32 keys whose unsigned order is the order of the float32 values x."""
    b = jax.lax.bitcast_convert_type(x.astype(jnp.float32), jnp.uint32)
    return jnp.where((b >> 31) == 1, ~b, b | jnp.uint32(0x80000000))


def selection_table(db, r, a) -> None:
    """Stage 3's selection alone, by several methods: for each of a run's N × 3 features, the
    k = W // O nearest of each object's Nc rows (distances included), ms per run-step, and the
    share of the (feature, object) selections whose set of rows equals ``top_k``'s.

    - ``top_k`` per object over its Nc padded slots (``prune_per_object``, what Batch RANSAC runs
      by default; the reference of the last column);
    - ``blocked_selection``: ``top_k`` within the database's object-aligned blocks of 512 real
      rows, then over each object's blocks' candidates (exact: the same rows up to float32
      ties, shorter sorts over the rows that exist);
    - ``sort of packed keys``: each distance's order-preserving bits with its row index in the
      low bits, one single-operand ``lax.sort`` per object (a key sort, which a GPU backend may
      run as a radix sort), the first k kept; the index bits replace the lowest mantissa bits,
      so rows nearer than that resolution may swap at the k-th place;
    - ``approx_min_k``: ``jax.lax.approx_min_k`` at recall 0.95.
    """
    O, Nc = db.coarse_mask.shape
    k = per_object_quota(r.w_prune, O, Nc)
    bits = max(1, int(Nc - 1).bit_length())
    low = jnp.uint32((1 << bits) - 1)
    feats = jax.random.normal(jax.random.key(2), (a.batch, 3 * r.n_triplets, 33)) + db.features[0, :1]
    ok = db.coarse_mask & db.known[:, None]

    def dist(f):
        return jnp.where(ok, feature_sq_distances(db.features, f), jnp.inf)

    offset = first_rows(db)[:, None]

    def library(f, blocked=False):
        # Batch RANSAC's own stage 3, its rows turned back into indices within each object
        return prune_per_object(db, f, r.w_prune, blocked)[0].reshape(O, k) - offset

    def packed(f):
        key = (_ordered_bits(dist(f)) & ~low) | jnp.arange(Nc, dtype=jnp.uint32)
        return (jax.lax.sort(key, dimension=-1)[..., :k] & low).astype(jnp.int32)

    methods = {
        "top_k per object over its padded slots (prune_per_object)": library,
        f"top_k per block of {db.feat_blocks.shape[1]} real rows, then per object (blocked_selection)":
            lambda f: library(f, True),
        "sort of packed keys": packed,
        "approx_min_k (recall 0.95)": lambda f: jax.lax.approx_min_k(dist(f), k, recall_target=0.95)[1],
    }
    rows, ref = [], None
    for name, one in methods.items():
        f = jax.jit(lambda F, one=one: jax.vmap(jax.vmap(one))(F))
        idx = np.sort(np.asarray(f(feats)), -1)
        ref = idx if ref is None else ref
        same = float(np.mean(np.all(idx == ref, -1)))
        t = timed(f, feats, repeats=a.repeats) / a.batch
        rows.append([name, f"{1e3 * t:.3f}", f"{same:.4f}"])
        print(rows[-1], flush=True)
    emit_table(f"stage 3's selection: k = {k} of {Nc} rows for each of {O} objects and {3 * r.n_triplets} "
               f"features per run, {a.batch} runs at once", ["method", "ms per run-step",
                                                            "selections equal to top_k's"], rows, a.out)


def k_scalar(k: jax.Array) -> jax.Array:
    """A zero that depends on the key, so that the vmapped features are computed per run and not
    hoisted out of the batch as a constant."""
    return jax.random.uniform(k, ()) * 0.0


if __name__ == "__main__":
    main()
