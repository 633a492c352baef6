"""Contact rate of random and cone exploration per sensing profile over a database (prints a table).

    python experiments/contact_rates.py [--objects paper45] [--grasps 16]

A grasp "makes contact" when at least one active sensel is above the detection threshold.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from tactile_jax.exploration import cone_directions, cone_wrist_pose, random_wrist_pose
from tactile_jax.sensing import PROFILES, Gripper, true_geometry_from_database
from tactile_jax.sensing.measure import fuse, init_fused, measure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="paper45")
    ap.add_argument("--grasps", type=int, default=16, help="grasps (exploration steps) per object")
    a = ap.parse_args()
    db = tj.load_database(a.objects)
    t0 = time.perf_counter()
    geom = true_geometry_from_database(db)
    print(f"true geometry of {db.n_objects} objects in {time.perf_counter() - t0:.1f} s")
    g = Gripper()
    dirs = cone_directions()
    rows = []
    for pname, prof in PROFILES.items():
        for strategy in ("random", "cone"):
            def run(key, obj):
                fused = init_fused(jnp.zeros(3))

                def step(fused, k):
                    k_pose, k_meas = jax.random.split(k)
                    T = (random_wrist_pose(k_pose, jnp.zeros(3)) if strategy == "random"
                         else cone_wrist_pose(k_pose, fused.cloud, dirs, jnp.zeros(3)))
                    m = measure(k_meas, g, geom, prof, obj, jnp.eye(4), T)
                    return fuse(fused, m, g), m.valid.any()

                return jax.lax.scan(step, fused, jax.random.split(key, a.grasps))[1]

            f = jax.jit(jax.vmap(run))
            t0 = time.perf_counter()
            hits = np.asarray(f(jax.random.split(jax.random.key(0), db.n_objects), jnp.arange(db.n_objects)))
            dt = time.perf_counter() - t0
            per_obj = hits.mean(1)
            worst = int(np.argmin(per_obj))
            rows.append((pname, strategy, hits.mean(), db.names[worst], per_obj[worst], dt))
    print(f"| profile | exploration | contact rate | worst object | its rate | seconds |")
    print("|---|---|---:|---|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]} | {r[4]:.2f} | {r[5]:.0f} |")


if __name__ == "__main__":
    main()
