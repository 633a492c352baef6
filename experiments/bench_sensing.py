"""Benchmark of simulated grasps (approach + Close Fingers + sensor model + eq. 3), prints a table.

    python experiments/bench_sensing.py [--sizes 64,256,1024] [--chunk 1024] [--out results.md]

Each grasp: a random wrist pose around one of the 45 objects, approach until contact, close the
fingers, tactile images of the six 72-sensel pads, contact points in the world frame. Batches
larger than ``--chunk`` run as a Python loop of jitted, vmapped chunks (one compile).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from tactile_jax.exploration import random_wrist_pose
from tactile_jax.sensing import GROUND, Gripper, true_geometry_from_database
from tactile_jax.sensing.measure import measure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="64,256,1024")
    ap.add_argument("--chunk", type=int, default=1024)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    db = tj.load_database("paper45", progress=False)
    geom = true_geometry_from_database(db)
    g = Gripper()

    @jax.jit
    @jax.vmap
    def grasp(key, obj):
        k_pose, k_meas = jax.random.split(key)
        m = measure(k_meas, g, geom, GROUND, obj, jnp.eye(4), random_wrist_pose(k_pose, jnp.zeros(3)))
        return m.points, m.valid

    dev = jax.devices()[0]
    machine = f"{dev.platform}:{getattr(dev, 'device_kind', '')} ({os.cpu_count()} CPU cores, {platform.node()})"
    rows = []
    compiled = set()
    for n in (int(x) for x in a.sizes.split(",")):
        c = min(n, a.chunk)
        keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(0), i))(jnp.arange(n))
        objs = jnp.arange(n) % db.n_objects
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
        rows.append((n, c, n / dt, t_compile, hits / n))
    lines = [f"### sensing benchmark — {machine}, jax {jax.__version__}", "",
             "| grasps | chunk | grasps/s | first call incl. compile (s) | with contact |",
             "|---:|---:|---:|---:|---:|"]
    lines += [f"| {n} | {c} | {r:.1f} | {t:.1f} | {h:.3f} |" for n, c, r, t, h in rows]
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "a") as f:
            f.write(text + "\n\n")


if __name__ == "__main__":
    main()
