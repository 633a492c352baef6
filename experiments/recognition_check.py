"""End-to-end recognition check: BRICPPF against Batch RANSAC alone on whole simulated runs.

    python experiments/recognition_check.py [--objects pitcher,cuboid,sphere,nut] [--runs 20]
                                            [--steps 10] [--profile ground] [--strategy random]
                                            [--chunk 20] [--out DIR (default: experiments/results/recognition_check)]

Each run explores one object at a random true pose with random pad-first grasps and runs the
estimator after every grasp (BRICPPF with paper parameters: n_p = 100, Ψ = 0.8, 3000 RANSAC
samples per step; Batch RANSAC alone: case a, N = 15, R = 200). A run is recognised at a step when
the maximum-weight hypothesis is the true object. Runs are vmapped in chunks; every finished
chunk is appended to ``OUT/runs.csv`` and skipped when the script is started again, so a killed
sweep resumes. Prints the recognition rate per object and step and writes ``OUT/recognition.png``.
"""

from __future__ import annotations

import argparse
import csv
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import tactile_jax as tj
from benchlib import emit_table, machine_label


def _random_poses(n: int, seed: int) -> np.ndarray:
    """n random rotations (uniform) with the object at the origin ± 5 cm: (n, 4, 4) float32."""
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    T[:, :3, 3] = rng.uniform(-0.05, 0.05, (n, 3))
    return T.astype(np.float32)


def _done(path: str) -> set:
    if not os.path.exists(path):
        return set()
    with open(path) as f:
        return {(r["estimator"], r["object"], int(r["run"])) for r in csv.DictReader(f)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="pitcher,cuboid,sphere,nut")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--profile", default="ground", choices=sorted(tj.PROFILES))
    ap.add_argument("--strategy", default="random", choices=tj.STRATEGIES)
    ap.add_argument("--estimators", default="bricppf,batch_ransac")
    ap.add_argument("--chunk", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results",
                                                  "recognition_check"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    csv_path = os.path.join(a.out, "runs.csv")
    db = tj.load_database("paper45", progress=False)
    names = a.objects.split(",")
    for n in names:
        if n not in db.names:
            raise SystemExit(f"--objects: {n!r} is not in the paper45 database")
    world = tj.true_geometry_from_database(db)
    gripper, profile = tj.Gripper(), tj.PROFILES[a.profile]
    done = _done(csv_path)
    base = jax.random.key(a.seed)
    for est in a.estimators.split(","):
        cfg = tj.RunConfig(n_steps=a.steps, strategy=a.strategy, estimator=est)

        @jax.jit
        def runs(ids, objs, T):
            return jax.vmap(lambda i, o, t: tj.simulate_run(jax.random.fold_in(base, i), db, world, gripper,
                                                            profile, o, t, cfg))(ids, objs, T)

        for name in names:
            o = db.index(name)
            T_all = _random_poses(a.runs, a.seed * 1000 + o)
            todo = [r for r in range(a.runs) if (est, name, r) not in done]
            for s in range(0, len(todo), a.chunk):
                part = todo[s:s + a.chunk]
                pad = part + [part[-1]] * (a.chunk - len(part))         # one compiled chunk size
                ids = jnp.asarray([o * 100000 + r for r in pad])
                t0 = time.perf_counter()
                res = runs(ids, jnp.full(len(pad), o, jnp.int32), jnp.asarray(T_all[pad]))
                got = np.asarray(res.obj)[:len(part)]
                dt = time.perf_counter() - t0
                new = not os.path.exists(csv_path)
                with open(csv_path, "a", newline="") as f:
                    w = csv.writer(f)
                    if new:
                        w.writerow(["estimator", "object", "run", "steps_recognised", "cloud_size_last",
                                    "answers"])
                    for r, g_obj, cs in zip(part, got, np.asarray(res.cloud_size)[:len(part), -1]):
                        # answers: the recognised object per step (−1: no hypothesis yet)
                        w.writerow([est, name, r, "".join("1" if x == o else "0" for x in g_obj), int(cs),
                                    " ".join(db.names[x] if x >= 0 else "-1" for x in g_obj)])
                print(f"{est} {name}: runs {part[0]}..{part[-1]} in {dt:.1f} s", flush=True)
    summarise(csv_path, names, a)


def summarise(csv_path: str, names: list, a) -> None:
    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    ests = a.estimators.split(",")
    table, curves = [], {}
    fmt = lambda ci, s: f"{ci.value[s]:.2f} [{ci.lo[s]:.2f}, {ci.hi[s]:.2f}]"
    for est in ests:
        groups = [(name, [r for r in rows if r["estimator"] == est and r["object"] == name]) for name in names]
        groups.append(("**all**", [r for r in rows if r["estimator"] == est and r["object"] in names]))
        for name, sel in groups:
            if not sel:
                continue
            hits = np.array([[c == "1" for c in r["steps_recognised"]] for r in sel])
            ci = tj.rate_ci(hits, axis=0)                       # Wilson 95 % per step
            if name != "**all**":
                curves[(est, name)] = ci
            last = hits.shape[1] - 1
            table.append([est, name, str(len(hits)), fmt(ci, 0), fmt(ci, min(4, last)), fmt(ci, last)])
    emit_table(f"recognition, {a.profile} profile, {a.strategy} grasps (rate [95 % Wilson interval])",
               ["estimator", "object", "runs", "step 1", "step 5", f"step {a.steps}"], table,
               os.path.join(a.out, "recognition.md"))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3), sharey=True)
    for ax, name in zip(np.atleast_1d(axes), names):
        for est in ests:
            if (est, name) in curves:
                ci = curves[(est, name)]
                x = np.arange(1, len(ci.value) + 1)
                ax.plot(x, ci.value, marker="o", ms=3, label=est)
                ax.fill_between(x, ci.lo, ci.hi, alpha=0.15)
        ax.set_title(tj.display_name(name))
        ax.set_xlabel("exploration step")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("recognition rate")
    np.atleast_1d(axes)[0].legend()
    fig.suptitle(f"{a.profile}, {a.strategy} grasps — {machine_label()}", fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "recognition.png"), dpi=120)


if __name__ == "__main__":
    main()
