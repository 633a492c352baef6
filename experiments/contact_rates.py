"""Contact rate and patch size of the exploration strategies per sensing profile (prints a table).

    python experiments/contact_rates.py [--objects paper45] [--grasps 8] [--strategies random,cone,...]
        [--max-tilt 0.5] [--candidates 32]

Strategies: ``random`` and ``cone`` steer the profile's lead pad onto the surface (pad first, as
the paper's operator and coarse exploration do); ``random_palm`` and ``cone_palm`` approach palm
first along the wrist axis. A grasp "makes contact" when at least one sensel of an active pad is
above the detection threshold. Pad-first grasps are retried up to ``--tries`` times until one does
(the operator of §6.1.1 watches the tactile image). A grasp's *patch* is its number of contact
sensels: Batch RANSAC's interior test needs about five sensels within 10 mm, so a grasp that
touches with a pad's edge (a line of 2-4 sensels) gives a cloud without triplets. ``--max-tilt``
and ``--candidates`` set the pad-first planner's (:func:`tactile_jax.plan_pad_grasp`).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from tactile_jax import (cone_directions, cone_pad_grasp, cone_wrist_pose,
                                     random_pad_grasp, random_wrist_pose, steer_until_contact)
from tactile_jax import PROFILES, Gripper, true_geometry_from_database
from tactile_jax import fuse, init_fused, measure


def plan_fn(strategy, g, geom, prof, dirs, **planner):
    T0 = jnp.eye(4)
    if strategy == "random":
        return lambda k, fused, obj: random_pad_grasp(k, g, geom, obj, T0, prof.lead_pad, **planner)
    if strategy == "cone":
        return lambda k, fused, obj: cone_pad_grasp(k, g, geom, obj, T0, fused.cloud, dirs,
                                                    jnp.zeros(3), prof.lead_pad, **planner)
    if strategy == "random_palm":
        return lambda k, fused, obj: random_wrist_pose(k, jnp.zeros(3))
    if strategy == "cone_palm":
        return lambda k, fused, obj: cone_wrist_pose(k, fused.cloud, dirs, jnp.zeros(3))
    raise SystemExit(f"--strategies: unknown strategy {strategy!r}")


def main(argv=None, geom=None) -> list[tuple]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="paper45")
    ap.add_argument("--grasps", type=int, default=8, help="grasps (exploration steps) per object")
    ap.add_argument("--strategies", default="random,cone")
    ap.add_argument("--profiles", default="ground,underwater")
    ap.add_argument("--tries", type=int, default=3,
                    help="pad-first grasps retried until an active pad reports contact (the operator)")
    ap.add_argument("--max-tilt", type=float, default=None, help="the planner's largest pad tilt (rad)")
    ap.add_argument("--candidates", type=int, default=None, help="the planner's pre-grasp candidates")
    a = ap.parse_args(argv)
    if a.candidates is not None and a.candidates < 1:
        ap.error(f"--candidates must be at least 1, got {a.candidates}")
    if a.max_tilt is not None and not 0.0 <= a.max_tilt < 1.5708:
        ap.error(f"--max-tilt must be in [0, π/2) rad, got {a.max_tilt}")
    planner = {k: v for k, v in (("max_tilt", a.max_tilt), ("n_candidates", a.candidates)) if v is not None}
    db = tj.load_database(a.objects, progress=False)
    if geom is None:
        t0 = time.perf_counter()
        geom = true_geometry_from_database(db)
        print(f"true geometry of {db.n_objects} objects in {time.perf_counter() - t0:.1f} s")
    g = Gripper()
    dirs = cone_directions()
    rows = []
    for pname in a.profiles.split(","):
        prof = PROFILES[pname]
        for strategy in a.strategies.split(","):
            plan = plan_fn(strategy, g, geom, prof, dirs, **planner)

            def run(key, obj):
                def step(fused, k):
                    tries = 1 if strategy.endswith("_palm") else a.tries
                    m, _ = steer_until_contact(
                        k, lambda kp: plan(kp, fused, obj),
                        lambda km, p: measure(km, g, geom, prof, obj, jnp.eye(4), p), tries)
                    return fuse(fused, m, g), m.valid.sum()

                return jax.lax.scan(step, init_fused(jnp.zeros(3)), jax.random.split(key, a.grasps))[1]

            f = jax.jit(jax.vmap(run))
            t0 = time.perf_counter()
            sensels = np.asarray(f(jax.random.split(jax.random.key(0), db.n_objects), jnp.arange(db.n_objects)))
            dt = time.perf_counter() - t0
            hits = sensels > 0
            per_obj = hits.mean(1)
            worst = int(np.argmin(per_obj))
            patch = np.array([np.median(s[s > 0]) if (s > 0).any() else 0.0 for s in sensels])
            small = int(np.argmin(patch))
            rows.append((pname, strategy, hits.mean(), db.names[worst], per_obj[worst],
                         np.median(sensels[hits]) if hits.any() else 0.0, np.mean(sensels[hits] <= 4) if hits.any() else 1.0,
                         db.names[small], patch[small], dt))
            print(rows[-1], flush=True)
    print("| profile | exploration | contact rate | worst object | its rate | sensels per touching grasp "
          "(median) | touching grasps with ≤ 4 | smallest patches | its median | seconds |")
    print("|---|---|---:|---|---:|---:|---:|---|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]} | {r[4]:.2f} | {r[5]:.1f} | {r[6]:.2f} | {r[7]} | {r[8]:.1f} | {r[9]:.0f} |")
    return rows


if __name__ == "__main__":
    main()
