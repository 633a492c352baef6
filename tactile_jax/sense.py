"""Command line: simulate an exploration of one object and draw what the gripper felt.

    python -m tactile_jax.sense --object pitcher --profile ground --strategy cone --grasps 12 \
        --out outputs/sense

writes ``tactile_XX.png`` (the six pads' images of each grasp, like Fig. 12), ``fusion.png`` (the
cumulative contact cloud, the free-space cloud of eq. 4 and the true object) and ``grasps.csv``
(one line per grasp: tries, contact sensels, cloud size).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import viz
from .exploration import (cone_directions, cone_pad_grasp, random_pad_grasp, steer_until_contact)
from .objects.database import load_database
from .sensing import PAD_72, PAD_324, PROFILES, Gripper, build_true_geometry
from .sensing.fusion import free_space_cloud
from .sensing.measure import fuse, init_fused, measure


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m tactile_jax.sense", description=__doc__.split("\n")[0])
    p.add_argument("--objects", default="paper45", help="built-in subset holding the object")
    p.add_argument("--object", default="pitcher", help="object name (see `python -m tactile_jax.db info`)")
    p.add_argument("--profile", default="ground", choices=sorted(PROFILES))
    p.add_argument("--strategy", default="cone", choices=("cone", "random"))
    p.add_argument("--grasps", type=int, default=12)
    p.add_argument("--tries", type=int, default=3, help="retries until an active pad reports contact")
    p.add_argument("--highres", action="store_true", help="the 324-sensel pads")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("outputs/sense"))
    p.add_argument("--noiseless", action="store_true", help="switch every noise source off")
    p.add_argument("--cache", type=Path, default=None,
                   help="database cache folder (default: $TACTILE_JAX_CACHE or ~/.cache/tactile_jax)")
    return p


def explore(key, gripper, geom, profile, strategy: str, n_grasps: int, tries: int):
    """Scan ``n_grasps`` exploration steps on object 0 of ``geom`` at the identity pose.

    Returns the final :class:`~tactile_jax.Fused` state and the per-step signals, validity and tries.
    """
    dirs = cone_directions()
    T0 = jnp.eye(4)

    def step(fused, k):
        def plan(kp):
            if strategy == "cone":
                return cone_pad_grasp(kp, gripper, geom, 0, T0, fused.cloud, dirs, jnp.zeros(3),
                                      profile.lead_pad)
            return random_pad_grasp(kp, gripper, geom, 0, T0, profile.lead_pad)

        m, n = steer_until_contact(k, plan, lambda km, p: measure(km, gripper, geom, profile, 0, T0, p), tries)
        fused = fuse(fused, m, gripper)
        return fused, (m.signal, m.valid, n, fused.cloud.mask.sum())

    return jax.jit(lambda key: jax.lax.scan(step, init_fused(jnp.zeros(3)), jax.random.split(key, n_grasps)))(key)


def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    db = load_database(a.objects, out=a.cache, progress=False)
    if a.object not in db.names:
        print(f"--object: {a.object!r} is not in {a.objects!r}; choose one of {', '.join(db.names)}",
              file=sys.stderr)
        return 2
    if a.grasps < 1 or a.tries < 1:
        print("--grasps and --tries must be at least 1", file=sys.stderr)
        return 2
    i = db.names.index(a.object)
    pad = PAD_324 if a.highres else PAD_72
    gripper = Gripper(pad)
    geom = build_true_geometry([db.mesh(i)])
    profile = PROFILES[a.profile].noiseless() if a.noiseless else PROFILES[a.profile]
    print(f"exploring {a.object} ({a.profile}, {a.strategy}, {a.grasps} grasps) ...", flush=True)
    fused, (signal, valid, tries, cloud_n) = explore(jax.random.key(a.seed), gripper, geom, profile,
                                                     a.strategy, a.grasps, a.tries)
    a.out.mkdir(parents=True, exist_ok=True)
    signal, valid = np.asarray(signal), np.asarray(valid)
    vmax = profile.gain
    for s in range(a.grasps):
        viz.tactile_images(signal[s] / vmax, pad.rows, pad.cols, a.out / f"tactile_{s:02d}.png",
                           title=f"{a.object}, {a.profile}, grasp {s + 1}", vmax=1.0)
    free, fmask = free_space_cloud(fused.occ, fused.cloud)
    c = np.asarray(fused.cloud.points)[np.asarray(fused.cloud.mask)]
    f = np.asarray(free)[np.asarray(fmask)]
    viz.fusion_3d(c, f, db.mesh(i), a.out / "fusion.png",
                  title=f"{a.object}: {a.grasps} {a.strategy} grasps ({a.profile})")
    with open(a.out / "grasps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["grasp", "tries", "contact_sensels", "cloud_points"])
        for s in range(a.grasps):
            w.writerow([s + 1, int(tries[s]), int(valid[s].sum()), int(cloud_n[s])])
    print(f"contact in {int((valid.any(1)).sum())}/{a.grasps} grasps; {len(c)} cloud points, "
          f"{len(f)} free-space points; wrote {a.out}/tactile_*.png, fusion.png, grasps.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
