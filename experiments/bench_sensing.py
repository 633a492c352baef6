"""Benchmark of simulated grasps (approach + Close Fingers + sensor model + eq. 3), prints a table.

    python experiments/bench_sensing.py [--sizes 64,256,1024] [--chunk 1024] [--strategies pad,palm]
                                        [--out results.md]

Each grasp on one of the 45 objects (ground profile): ``pad`` — a pad-first random grasp (256
candidate pre-grasps checked on the SDF, up to 3 tries until a pad reports contact, as the
experiments run it); ``palm`` — one palm-first random wrist pose. Then approach until contact,
Close Fingers (with the exact link sweep), tactile images of the six 72-sensel pads, contact
points in the world frame. Batches larger than ``--chunk`` run as a Python loop of jitted,
vmapped chunks (one compile per chunk size).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table
from tactile_jax import random_pad_grasp, random_wrist_pose, steer_until_contact
from tactile_jax import GROUND, Gripper, true_geometry_from_database
from tactile_jax import measure


def time_grasps(grasp, n: int, c: int, compiled: set, n_objects: int):
    """(chunk, grasps/s, first-call seconds, contact rate) of n grasps in chunks of c."""
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(0), i))(jnp.arange(n))
    objs = jnp.arange(n) % n_objects
    t0 = time.perf_counter()
    if c not in compiled:
        jax.block_until_ready(grasp(keys[:c], objs[:c]))
        compiled.add(c)
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    hits = 0
    for s in range(0, n, c):
        _, v = grasp(keys[s:s + c], objs[s:s + c])
        hits += int(np.asarray(v).any(1).sum())
    dt = time.perf_counter() - t0
    return c, n / dt, t_compile, hits / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="64,256,1024")
    ap.add_argument("--chunk", type=int, default=1024)
    ap.add_argument("--strategies", default="pad,palm")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    db = tj.load_database("paper45", progress=False)
    geom = true_geometry_from_database(db)
    g = Gripper()

    def make(strategy):
        @jax.jit
        @jax.vmap
        def grasp(key, obj):
            meas = lambda k, plan: measure(k, g, geom, GROUND, obj, jnp.eye(4), plan)
            if strategy == "pad":
                m, _ = steer_until_contact(
                    key, lambda k: random_pad_grasp(k, g, geom, obj, jnp.eye(4), GROUND.lead_pad), meas, 3)
            else:
                k_pose, k_meas = jax.random.split(key)
                m = meas(k_meas, random_wrist_pose(k_pose, jnp.zeros(3)))
            return m.points, m.valid
        return grasp

    rows = []
    for strategy in a.strategies.split(","):
        grasp = make(strategy)
        compiled = set()
        for n in (int(x) for x in a.sizes.split(",")):
            rows.append((strategy, n) + time_grasps(grasp, n, min(n, a.chunk), compiled, db.n_objects))
    emit_table("sensing benchmark", ["strategy", "grasps", "chunk", "grasps/s",
                                     "first call incl. compile (s)", "with contact"],
               [[st, str(n), str(c), f"{r:.1f}", f"{t:.1f}", f"{h:.3f}"] for st, n, c, r, t, h in rows],
               a.out)

if __name__ == "__main__":
    main()
